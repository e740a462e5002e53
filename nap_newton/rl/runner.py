"""Glue between configs, envs and rsl-rl's OnPolicyRunner: build, train in resumable chunks, load checkpoints."""

from __future__ import annotations

import dataclasses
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

from nap_newton.actions.identity import IdentityLayer
from nap_newton.config import ConfigError, load, to_dict
from nap_newton.envs.base import FrameEnv
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.envs.registry import get_task, task_config
from nap_newton.rl.config import TrainCfg
from nap_newton.rl.vecenv import RslRlVecEnv

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO_ROOT / "rsl_configs"
RUNS_DIR = REPO_ROOT / "runs"


def default_config_path(task: str) -> Path:
    get_task(task)
    return CONFIG_DIR / f"{task}.yaml"


def load_train_cfg(task: str, path: str | Path | None = None) -> tuple[TrainCfg, Any]:
    """The task's training config and its validated task config (both errors name the file and key)."""
    path = Path(path) if path else default_config_path(task)
    cfg = load(TrainCfg, path)
    try:
        tcfg = task_config(task, cfg.task)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
    return cfg, tcfg


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def build_env(task: str, cfg: TrainCfg, task_cfg: Any, device: str) -> RslRlVecEnv:
    """Scene on ``device`` with ``cfg.num_envs`` worlds, the task, the identity action layer and the bridge."""
    scene_cfg = dataclasses.replace(cfg.env.scene, num_envs=cfg.num_envs, device=device)
    env_cfg = dataclasses.replace(cfg.env, scene=scene_cfg)
    frame_env = FrameEnv(env_cfg, get_task(task).task_cls, task_cfg)
    layer = IdentityLayer(chunk=cfg.chunk, device=frame_env.device)
    chunked = ChunkedEnv(frame_env, layer, gamma=cfg.algorithm.gamma)
    return RslRlVecEnv(chunked, cfg={"task": task, "train": to_dict(cfg), "task_cfg": to_dict(task_cfg)})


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


def train(
    runner: OnPolicyRunner,
    iterations: int,
    save_interval: int,
    max_minutes: float | None = None,
    log_dir: Path | None = None,
) -> int:
    """Run ``iterations`` PPO iterations in chunks of ``save_interval`` (each chunk ends with a checkpoint),
    stopping early, after a checkpoint, once ``max_minutes`` of wall-clock time have passed.
    Returns the number of iterations run."""
    # Every learn() call ends by saving its last iteration: that is the chunk's checkpoint. rsl-rl's periodic save
    # (it % save_interval == 0) would also fire on each chunk's first iteration and double the disk use (two
    # 8.5 MB `stand` checkpoints per chunk); it is left to fire at iteration 0 only.
    runner.cfg["save_interval"] = sys.maxsize
    start = time.monotonic()
    done = 0
    first = True
    while done < iterations:
        n = min(save_interval, iterations - done)
        runner.learn(n, init_at_random_ep_len=first and runner.current_learning_iteration == 0)
        first = False
        # rsl-rl leaves current_learning_iteration at the last iteration run; the next one is +1.
        runner.current_learning_iteration += 1
        done += n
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


def load_checkpoint(runner: OnPolicyRunner, path: Path) -> None:
    runner.load(str(path), map_location=runner.device)
    runner.current_learning_iteration += 1
