"""Glue between configs, envs and rsl-rl's OnPolicyRunner: build, train in resumable chunks, load checkpoints."""

from __future__ import annotations

import json
import os
import random
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from nap_newton.actions.registry import layer_config
from nap_newton.compose import make_env
from nap_newton.config import ConfigError, load, load_yaml, to_dict
from nap_newton.envs.registry import get_task, task_config
from nap_newton.paths import CONFIG_DIR, RUNS_DIR
from nap_newton.rl.config import TrainCfg
from nap_newton.rl.vecenv import RslRlVecEnv

# Set once, elsewhere: the world count at the top level (and --num-envs), the device by --device.
_SCENE_KEYS_SET_ELSEWHERE = {"num_envs": "the top-level 'num_envs' (or --num-envs)", "device": "--device"}


def default_config_path(task: str) -> Path:
    get_task(task)
    return CONFIG_DIR / f"{task}.yaml"


def load_train_cfg(task: str, path: str | Path | None = None) -> tuple[TrainCfg, Any]:
    """The task's training config and its validated task config; the action section is validated too. Errors
    name the file and key."""
    path = Path(path) if path else default_config_path(task)
    scene = (load_yaml(path).get("env") or {}).get("scene") or {}
    for key, where in _SCENE_KEYS_SET_ELSEWHERE.items():
        if key in scene:
            raise ConfigError(f"{path}: env.scene.{key} is not set here; it comes from {where}")
    cfg = load(TrainCfg, path)
    try:
        tcfg = task_config(task, cfg.task)
        layer_config(cfg.action)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
    return cfg, tcfg


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def build_env(task: str, cfg: TrainCfg, task_cfg: Any, device: str) -> RslRlVecEnv:
    """The composition root's environment (``compose.make_env``) wrapped for rsl-rl's runner."""
    return RslRlVecEnv(
        make_env(task, cfg, task_cfg, device),
        cfg={"task": task, "train": to_dict(cfg), "task_cfg": to_dict(task_cfg)},
    )


def rsl_dict(cfg: TrainCfg) -> dict[str, Any]:
    """The dict OnPolicyRunner expects (rsl-rl 5.5 layout)."""
    d = to_dict(cfg.runner)
    d["algorithm"] = to_dict(cfg.algorithm)
    d["actor"] = to_dict(cfg.actor)
    d["critic"] = to_dict(cfg.critic)
    if d["critic"].get("distribution_cfg") is None:
        d["critic"].pop("distribution_cfg", None)
    d["seed"] = cfg.seed
    return d


class Runner(OnPolicyRunner):
    """rsl-rl's OnPolicyRunner; under torchrun on the CPU it uses gloo where rsl-rl hard-codes NCCL (which
    needs CUDA), so the multi-process mode can be exercised and tested without GPUs. On CUDA it is unchanged."""

    def _configure_multi_gpu(self) -> None:
        world = int(os.getenv("WORLD_SIZE", "1"))
        if world <= 1 or str(self.device).startswith("cuda"):
            super()._configure_multi_gpu()
            return
        self.gpu_world_size, self.is_distributed = world, True
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.gpu_global_rank = int(os.getenv("RANK", "0"))
        self.cfg["multi_gpu"] = {
            "global_rank": self.gpu_global_rank,
            "local_rank": self.gpu_local_rank,
            "world_size": world,
        }
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank, world_size=world)

    def parameters_in_sync(self) -> bool:
        """True when every rank holds the same actor and critic parameters (a cheap all-reduce check)."""
        if not self.is_distributed:
            return True
        flat = torch.cat(
            [p.detach().flatten() for p in self.alg.get_policy().parameters()]
            + [p.detach().flatten() for p in self.alg.critic.parameters()]
        )
        lo, hi = flat.clone(), flat.clone()
        torch.distributed.all_reduce(lo, op=torch.distributed.ReduceOp.MIN)
        torch.distributed.all_reduce(hi, op=torch.distributed.ReduceOp.MAX)
        return bool(torch.equal(lo, hi))


def distributed_rank() -> tuple[int, int, int]:
    """(global rank, local rank, world size) from torchrun's environment; (0, 0, 1) without it."""
    return int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0")), int(os.getenv("WORLD_SIZE", "1"))


def shutdown_distributed() -> None:
    """Wait for every rank, then destroy the process group. Left to interpreter teardown, the gloo group's
    threads can be destructed while still joinable, and the process aborts ("terminate called without an active
    exception", SIGABRT) after training has finished, which torchrun reports as a failed run."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()


def inference_policy(runner: OnPolicyRunner, device: str):
    """The runner's deterministic policy as ``policy(obs dict) -> actions`` (what evaluation takes): rsl-rl's
    models read a TensorDict of observation groups."""
    from tensordict import TensorDict

    model = runner.get_inference_policy(device)

    def policy(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        n = next(iter(obs.values())).shape[0]
        return model(TensorDict(dict(obs), batch_size=[n], device=device))

    return policy


def make_runner(env: RslRlVecEnv, cfg: TrainCfg, log_dir: str | Path | None, device: str) -> Runner:
    runner = Runner(env, rsl_dict(cfg), log_dir=None if log_dir is None else str(log_dir), device=device)
    if cfg.actor_output_init_scale is not None:
        last = [m for m in runner.alg.get_policy().modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(cfg.actor_output_init_scale)
            last.bias.mul_(cfg.actor_output_init_scale)
    return runner


_CKPT = re.compile(r"model_(\d+)\.pt$")


def latest_checkpoint(run: str | Path) -> Path:
    """``run`` may be a checkpoint file or a run directory (the highest ``model_N.pt`` inside is taken)."""
    p = Path(run)
    if not p.exists() and not p.is_absolute():
        p = RUNS_DIR / run if (RUNS_DIR / run).exists() else p
    if p.is_file():
        return p
    if not p.is_dir():
        raise FileNotFoundError(f"no checkpoint or run directory at '{run}'")
    ckpts = sorted((int(m.group(1)), f) for f in p.glob("model_*.pt") if (m := _CKPT.search(f.name)))
    if not ckpts:
        raise FileNotFoundError(f"run directory '{p}' holds no model_N.pt checkpoint")
    return ckpts[-1][1]


class TrainingLedger:
    """``training.json`` in a run folder: one entry per training session (start iteration, iterations, env frames,
    wall-clock, device, worlds), rewritten atomically after every chunk, so that a run resumed across several
    machines still says how many samples and how much time its checkpoints cost (evaluations copy it)."""

    FILE = "training.json"

    def __init__(self, run_dir: Path, *, device: str, num_envs: int, steps_per_env: int, chunk: int, world: int):
        self.path = Path(run_dir) / self.FILE
        self.sessions = load_ledger(run_dir)["sessions"]
        self.frames_per_iteration = num_envs * steps_per_env * chunk * world
        self.entry: dict[str, Any] = {
            "device": device_label(device),
            "num_envs": num_envs,
            "world_size": world,
            "start_iteration": None,
            "iterations": 0,
            "env_frames": 0,
            "wall_s": 0.0,
        }

    def record(self, start_iteration: int, iterations: int, wall_s: float) -> None:
        self.entry.update(
            start_iteration=start_iteration,
            iterations=iterations,
            env_frames=iterations * self.frames_per_iteration,
            wall_s=round(wall_s, 1),
        )
        sessions = [*self.sessions, self.entry]
        data = {"sessions": sessions, **ledger_totals(sessions)}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        tmp.replace(self.path)


def ledger_totals(sessions: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "iterations": sum(s["iterations"] for s in sessions),
        "env_frames": sum(s["env_frames"] for s in sessions),
        "wall_s": round(sum(s["wall_s"] for s in sessions), 1),
        "devices": sorted({s["device"] for s in sessions}),
    }


def load_ledger(run_dir: str | Path) -> dict[str, Any]:
    """A run folder's training ledger (empty when the run predates it or has none)."""
    path = Path(run_dir) / TrainingLedger.FILE
    if not path.is_file():
        return {"sessions": [], **ledger_totals([])}
    return json.loads(path.read_text())


def device_label(device: str) -> str:
    """'cpu', or the GPU's name (e.g. 'NVIDIA H100 80GB HBM3'): every figure names the device it came from."""
    if str(device).startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return str(device)


def train(
    runner: OnPolicyRunner,
    iterations: int,
    save_interval: int,
    max_minutes: float | None = None,
    log_dir: Path | None = None,
    ledger: TrainingLedger | None = None,
) -> int:
    """Run ``iterations`` PPO iterations in chunks of ``save_interval`` (each chunk ends with a checkpoint and an
    update of ``ledger``), stopping early, after a checkpoint, once ``max_minutes`` of wall-clock time have passed.
    Returns the number of iterations run."""
    # Every learn() call ends by saving its last iteration: that is the chunk's checkpoint. rsl-rl's periodic save
    # (it % save_interval == 0) would also fire on each chunk's first iteration and double the disk use (two
    # 8.5 MB `stand` checkpoints per chunk); it is left to fire at iteration 0 only.
    runner.cfg["save_interval"] = sys.maxsize
    start = time.monotonic()
    start_iteration = runner.current_learning_iteration
    done = 0
    first = True
    while done < iterations:
        n = min(save_interval, iterations - done)
        runner.learn(n, init_at_random_ep_len=first and runner.current_learning_iteration == 0)
        first = False
        # rsl-rl leaves current_learning_iteration at the last iteration run; the next one is +1.
        runner.current_learning_iteration += 1
        done += n
        if ledger is not None:
            ledger.record(start_iteration, done, time.monotonic() - start)
        elapsed = (time.monotonic() - start) / 60.0
        if max_minutes is not None and done < iterations:
            per_chunk = elapsed / max(done / n, 1)
            if elapsed + per_chunk > max_minutes:
                print(
                    f"[train] stopping after {done} iterations: {elapsed:.1f} of {max_minutes} minutes used "
                    f"(next chunk would take ~{per_chunk:.1f}). Resume with --resume {log_dir}"
                )
                break
    return done


def load_checkpoint(runner: OnPolicyRunner, path: str | Path) -> None:
    """Load a checkpoint for evaluation or to continue training (the iteration count goes on after it). A compact
    checkpoint (``export_compact``: no optimizer state) restarts Adam's moments and keeps everything else."""
    data = torch.load(str(path), weights_only=False, map_location=runner.device)
    has_optimizer = "optimizer_state_dict" in data
    runner.alg.load(data, {"actor": True, "critic": True, "optimizer": has_optimizer, "iteration": True}, True)
    runner.current_learning_iteration = data["iter"] + 1


def export_compact(src: str | Path, dst: str | Path) -> Path:
    """A checkpoint small enough to commit and to carry between machines: actor and critic only (no optimizer
    state, about a third of the size), weight matrices in fp16 (half again); biases and observation-normaliser
    statistics stay fp32 (a normaliser's sample count passes fp16's 65 504 within one iteration)."""
    data = torch.load(str(src), weights_only=False, map_location="cpu")

    def shrink(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.half() if v.is_floating_point() and v.dim() >= 2 else v for k, v in state.items()}

    out = {
        "actor_state_dict": shrink(data["actor_state_dict"]),
        "critic_state_dict": shrink(data["critic_state_dict"]),
        "iter": data["iter"],
        "infos": {**(data.get("infos") or {}), "compact_from": Path(src).name},
    }
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    torch.save(out, dst)
    return dst
