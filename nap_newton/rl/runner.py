"""rsl-rl's OnPolicyRunner for this project: the config translated into its dict, checkpoints stamped and
checked, training in resumable chunks. What to train (config, environment) comes from the composition root
(``compose.py``); this module only trains and loads."""

from __future__ import annotations

import os
import random
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from nap_newton.config import to_dict
from nap_newton.paths import checkpoints
from nap_newton.rl import checkpoints as C
from nap_newton.rl.config import TrainCfg
from nap_newton.rl.ledger import TrainingLedger
from nap_newton.rl.registry import get_algorithm
from nap_newton.rl.vecenv import RslRlVecEnv


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def rsl_dict(cfg: TrainCfg) -> dict[str, Any]:
    """The dict OnPolicyRunner expects (rsl-rl 5.5 layout): the runner's keys, the seed, and the sections the
    config's algorithm writes (rl/registry.py)."""
    d = to_dict(cfg.runner)
    d.update(get_algorithm(cfg.algorithm.name).rsl_sections(cfg))
    d["seed"] = cfg.seed
    return d


class StopTraining(Exception):
    """Raised at an iteration boundary after SIGINT, so that the iteration just logged is saved cleanly."""


class Runner(OnPolicyRunner):
    """rsl-rl's OnPolicyRunner with what long runs need:

    - checkpoints written atomically and stamped with what they were made for (``infos["nap"]``);
    - one tensorboard writer per session (rsl-rl makes one per ``learn`` call), opened with ``purge_step`` when
      resuming, so iterations logged after the last checkpoint of a killed run are not shown twice;
    - the printed ETA over the whole session, not the current chunk;
    - SIGINT (Ctrl-C) stops after the iteration in progress (``StopTraining``); a second one interrupts at once;
    - a wall-clock ``deadline`` read after every iteration: once the next iteration would pass it, training stops
      there (``StopTraining``, saved), not at the next chunk's end, which may lie past a device command's limit;
    - under torchrun on the CPU, gloo where rsl-rl hard-codes NCCL (which needs CUDA), so the multi-process mode
      can be exercised and tested without GPUs. On CUDA that part is unchanged.
    """

    def __init__(self, env, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        self.purge_step: int | None = None  # set when resuming: tensorboard drops logged steps >= it
        self.session: tuple[int, int] | None = None  # (first iteration, end iteration) for the ETA
        self.stop_requested = False
        self.deadline: float | None = None  # time.monotonic() by which training must have stopped
        self.stop_reason = "SIGINT"
        logger = self.logger
        init_writer, log = logger.init_logging_writer, logger.log

        def init_writer_once() -> None:
            if logger.writer is not None:
                return
            init_writer()
            if self.purge_step is not None and type(logger.writer).__name__ == "SummaryWriter":
                from torch.utils.tensorboard import SummaryWriter

                logger.writer.close()
                logger.writer = SummaryWriter(log_dir=logger.log_dir, flush_secs=10, purge_step=self.purge_step)

        def log_session(**kw: Any) -> None:
            if self.session is not None:
                kw["start_it"], kw["total_it"] = self.session
            log(**kw)
            if self.stop_requested:
                raise StopTraining
            # the iteration's duration as rsl-rl timed it; one process only: ranks that disagree about the clock
            # would leave the others waiting in a collective
            per_iteration = kw["collect_time"] + kw["learn_time"]
            if (
                self.deadline is not None
                and not self.is_distributed
                and time.monotonic() + per_iteration > self.deadline
            ):
                self.stop_reason = "the time limit (the next iteration would pass it)"
                raise StopTraining

        logger.init_logging_writer = init_writer_once
        logger.log = log_session

    def meta(self) -> dict[str, Any]:
        """What this run's checkpoints are made for; a checkpoint that says otherwise is refused on load."""
        env_cfg = getattr(self.env, "cfg", {}) or {}
        train = env_cfg.get("train", {})
        obs = self.env.get_observations()
        meta = {
            "task": env_cfg.get("task"),
            "action": (train.get("action") or {}).get("name", "identity"),
            "obs": {k: int(v.shape[-1]) for k, v in obs.items()},
            "actions": int(self.env.num_actions),
            **self.env.unwrapped.layer.identity(),
        }
        for net in ("actor", "critic", "teacher"):
            if net in self.cfg:
                meta[net] = list(self.cfg[net].get("hidden_dims", []))
        if "student" in self.cfg:
            meta["latent_model"] = dict(self.cfg["student"]["model"])  # all a loader needs to rebuild it
        return meta

    def save(self, path: str, infos: dict | None = None) -> None:
        data = self.alg.save()
        data["iter"] = self.current_learning_iteration
        data["infos"] = {**(infos or {}), "nap": self.meta()}
        norm = getattr(self.env, "reward_normalizer", None)
        if norm is not None:  # the return statistics continue on resume
            data["reward_normalizer"] = {"count": norm.count, "mean": norm.mean, "m2": norm.m2}
        C.save(data, path)
        self.logger.save_model(path, self.current_learning_iteration)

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
        nets = [self.alg.get_policy()] + ([self.alg.critic] if hasattr(self.alg, "critic") else [])
        flat = torch.cat([p.detach().flatten() for net in nets for p in net.parameters()])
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


def inference_policy(runner: OnPolicyRunner, device: str, teacher: bool = False):
    """The runner's deterministic policy as ``policy(obs dict) -> actions`` (what evaluation takes): rsl-rl's
    models read a TensorDict of observation groups. ``teacher``: a distillation run's teacher instead."""
    from tensordict import TensorDict

    model = runner.get_inference_policy(device)
    if teacher:
        runner.alg.teacher.eval()
        model = runner.alg.teacher

    def policy(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        n = next(iter(obs.values())).shape[0]
        return model(TensorDict(dict(obs), batch_size=[n], device=device))

    return policy


def make_runner(env: RslRlVecEnv, cfg: TrainCfg, log_dir: str | Path | None, device: str) -> Runner:
    runner = Runner(env, rsl_dict(cfg), log_dir=None if log_dir is None else str(log_dir), device=device)
    if cfg.actor_output_init_scale is not None and get_algorithm(cfg.algorithm.name).reinforcement:
        last = [m for m in runner.alg.get_policy().modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(cfg.actor_output_init_scale)
            last.bias.mul_(cfg.actor_output_init_scale)
    return runner


def load_checkpoint(runner: Runner, path: str | Path) -> None:
    """Load a checkpoint for evaluation or to continue training (the iteration count goes on after it). A compact
    checkpoint (no optimizer state) restarts Adam's moments and keeps everything else. Errors name the file and,
    for a checkpoint of another task, layer or network, what it was made for against what this run expects."""
    path = Path(path)
    data = C.read(path, map_location=runner.device)
    C.load_state(runner.alg, path, data, runner.meta())
    norm = getattr(runner.env, "reward_normalizer", None)
    if norm is not None and "reward_normalizer" in data:
        st = data["reward_normalizer"]
        norm.count, norm.mean, norm.m2 = int(st["count"]), float(st["mean"]), float(st["m2"])
    runner.current_learning_iteration = data["iter"] + 1
    resume_at = getattr(runner.alg, "resume_at", None)  # an algorithm with schedules over iterations (distill)
    if resume_at is not None:
        resume_at(runner.current_learning_iteration)


def resume(runner: Runner, run: str | Path) -> Path:
    """Load the newest readable checkpoint of ``run`` (a folder or a file); an unreadable newest one (what a kill
    during a non-atomic save leaves) is named and skipped, the next older one is taken. Returns the one loaded;
    tensorboard will drop the steps logged after it."""
    candidates = checkpoints(run)
    last: C.UnreadableCheckpoint | None = None
    for i, path in enumerate(candidates):
        try:
            load_checkpoint(runner, path)
        except C.UnreadableCheckpoint as e:
            last = e
            nxt = candidates[i + 1].name if i + 1 < len(candidates) else None
            moved = ""
            if Path(run).is_dir():  # out of the way: the folder's newest checkpoint is a readable one again
                aside = path.with_name(path.name + ".unreadable")
                path.rename(aside)
                moved = f"moved it to {aside.name}; "
            print(f"[train] {e}; {moved}" + (f"falling back to {nxt}" if nxt else "no older checkpoint left"),
                  flush=True)  # fmt: skip
            continue
        runner.purge_step = runner.current_learning_iteration
        return path
    if len(candidates) == 1:  # the one file named: its own reason says more
        raise last  # type: ignore[misc]
    raise C.UnreadableCheckpoint(f"no readable checkpoint in {run}")


def _stopped(
    runner: Runner, start_iteration: int, start: float, log_dir: Path | None, ledger: TrainingLedger | None
) -> int:
    """Training stopped inside a chunk (SIGINT or the time limit): save the iteration just run, record it in the
    ledger, say how to resume; returns the iterations run in this session."""
    it = runner.current_learning_iteration
    if runner.logger.writer is not None and log_dir is not None:
        runner.save(str(Path(log_dir) / f"model_{it}.pt"))
    done, elapsed = it + 1 - start_iteration, time.monotonic() - start
    if ledger is not None:
        ledger.record(start_iteration, done, elapsed)
    print(
        f"[train] stopped by {runner.stop_reason} after iteration {it} (saved model_{it}.pt), "
        f"{elapsed / 60.0:.1f} min. Resume with --resume {log_dir}",
        flush=True,
    )
    runner.current_learning_iteration += 1
    return done


def _overflow_note(runner: Runner) -> str:
    """What the chunk's frames lost to the solver's overflows, for the progress line ("" when none): a flagged
    world's episode ends as diverged (every world's, when the pooled contact buffer overflows), which PPO would
    otherwise learn from silently."""
    frame_env = getattr(getattr(runner.env, "unwrapped", None), "frame_env", None)
    if frame_env is None:
        return ""
    o = frame_env.take_overflow_count()
    return f"; {frame_env.overflow_message(o)}" if o.any else ""


def _progress(first: int, done: int, iterations: int, elapsed: float, per_it: float, cap: float | None) -> str:
    """The progress line's text. When the time cap ends the run first (a window's command, whose iteration count
    is only a bound), it says how much is left of the cap rather than an ETA for iterations that will not run."""
    left = (iterations - done) * per_it
    if cap is not None and elapsed + left > cap:
        rest = max(cap - elapsed, 0.0)
        return (f"iteration {first + done}: {elapsed:.1f} min elapsed, {rest:.1f} min left of the {cap:g}-min cap "
                f"(about {int(rest / per_it) if per_it > 0 else 0} iterations more)")  # fmt: skip
    head = f"iteration {first + done}/{first + iterations}"
    return f"{head}: {elapsed:.1f} min elapsed, ETA {left:.1f} min for the whole run"


def train(
    runner: Runner,
    iterations: int,
    save_interval: int,
    max_minutes: float | None = None,
    log_dir: Path | None = None,
    ledger: TrainingLedger | None = None,
) -> int:
    """Run ``iterations`` PPO iterations in chunks of ``save_interval`` (each chunk ends with a checkpoint and an
    update of ``ledger``), stopping early, with a checkpoint, once the next iteration would pass ``max_minutes`` of
    wall-clock time (under torchrun: once the next chunk would), or after the iteration in progress on SIGINT
    (saved, with the command to resume). Returns the iterations run."""
    if iterations < 1 or save_interval < 1:
        raise ValueError(f"iterations and save_interval must be >= 1, got {iterations} and {save_interval}")
    # Every learn() call ends by saving its last iteration: that is the chunk's checkpoint. rsl-rl's periodic save
    # (it % save_interval == 0) would also fire on each chunk's first iteration and double the disk use (two
    # 8.5 MB `stand` checkpoints per chunk); it is left to fire at iteration 0 only.
    if getattr(runner.alg, "teacher_loaded", True) is False:
        raise ValueError("distillation needs a teacher: pass --teacher CHECKPOINT (or set algorithm.teacher)")
    runner.cfg["save_interval"] = sys.maxsize
    start = time.monotonic()
    runner.deadline = start + max_minutes * 60.0 if max_minutes is not None else None
    start_iteration = runner.current_learning_iteration
    runner.session = (start_iteration, start_iteration + iterations)
    done = 0
    first = True
    previous = signal.getsignal(signal.SIGINT)

    def request_stop(signum, frame) -> None:
        runner.stop_requested = True
        signal.signal(signal.SIGINT, previous)  # a second Ctrl-C interrupts at once
        print("\n[train] SIGINT: stopping after the iteration in progress (Ctrl-C again to abort)", flush=True)

    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        signal.signal(signal.SIGINT, request_stop)
    try:
        while done < iterations:
            n = min(save_interval, iterations - done)
            try:
                runner.learn(n, init_at_random_ep_len=first and runner.current_learning_iteration == 0)
            except StopTraining:
                return _stopped(runner, start_iteration, start, log_dir, ledger)
            first = False
            # rsl-rl leaves current_learning_iteration at the last iteration run; the next one is +1.
            runner.current_learning_iteration += 1
            done += n
            if ledger is not None:
                ledger.record(start_iteration, done, time.monotonic() - start)
            elapsed = (time.monotonic() - start) / 60.0
            per_chunk = elapsed / max(done / n, 1)
            print(f"[train] {_progress(start_iteration, done, iterations, elapsed, elapsed / done, max_minutes)}"
                  f"{_overflow_note(runner)}", flush=True)  # fmt: skip
            # one process stops by the iteration (the deadline above); under torchrun every rank stops here, together
            if (
                max_minutes is not None
                and done < iterations
                and runner.is_distributed
                and elapsed + per_chunk > max_minutes
            ):
                print(
                    f"[train] stopping after {done} iterations: {elapsed:.1f} of {max_minutes} minutes used "
                    f"(next chunk would take ~{per_chunk:.1f}). Resume with --resume {log_dir}",
                    flush=True,
                )
                break
    finally:
        if in_main:
            signal.signal(signal.SIGINT, previous)
    return done
