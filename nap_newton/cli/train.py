"""Train a task with rsl-rl's OnPolicyRunner; logs (tensorboard) and checkpoints go under runs/<task>/<time>/.

Several GPUs: `torchrun --nproc-per-node G scripts/train.py --task T --device cuda` runs one simulator and one
learner per rank on cuda:LOCAL_RANK with seed + rank; gradients are averaged by rsl-rl's multi-GPU mode and
rank 0 alone writes logs and checkpoints. With --device cpu the ranks use gloo (for tests)."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_float, positive_int
from nap_newton.cli.errors import command
from nap_newton.envs.registry import TASKS, get_task
from nap_newton.paths import RUNS_DIR, latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--task", required=True, help=f"one of: {', '.join(sorted(TASKS))}")
    p.add_argument("--config", default=None, help="training YAML (default rsl_configs/<task>.yaml)")
    p.add_argument(
        "--device",
        type=device_arg,
        default="cpu",
        help="cpu, cuda or cuda:N (under torchrun: cuda -> cuda:LOCAL_RANK)",
    )
    p.add_argument(
        "--overlay", action="append", default=[],
        help="YAML merged over the config, e.g. rsl_configs/nap_paper.yaml (the paper's PPO sizes); repeatable",
    )  # fmt: skip
    p.add_argument("--num-envs", type=positive_int, default=None, help="parallel worlds (default from the config)")
    p.add_argument(
        "--max-iterations", type=positive_int, default=None, help="PPO iterations to run (default from the config)"
    )
    p.add_argument("--resume", default=None, help="run directory or checkpoint to continue from")
    p.add_argument(
        "--max-minutes", type=positive_float, default=None, help="stop (after a checkpoint) before this wall time"
    )
    p.add_argument(
        "--stop-by", type=positive_float, default=None,
        help="also stop (after a checkpoint) by this Unix time: a deadline set before the scene is built",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--run-dir", default=None, help="where to write (default runs/<task>/<timestamp>)")
    p.add_argument("--teacher", default=None, help="an algorithm with a teacher (distill): the tracker checkpoint")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    get_task(args.task)  # an unknown task and a wrong --resume are refused before the simulator is imported
    resumed = latest_checkpoint(args.resume) if args.resume else None
    from nap_newton.compose import load_train_cfg
    from nap_newton.rl import runner as R
    from nap_newton.rl.rundir import RunLock, claim_run_dir

    cfg, task_cfg = load_train_cfg(args.task, args.config, args.overlay)
    if args.num_envs is not None:
        cfg.num_envs = args.num_envs
    if args.seed is not None:
        cfg.seed = args.seed
    iterations = args.max_iterations if args.max_iterations is not None else cfg.max_iterations
    if args.resume:
        run_dir = Path(args.run_dir) if args.run_dir else resumed.parent
    else:
        run_dir = Path(args.run_dir) if args.run_dir else RUNS_DIR / args.task / time.strftime("%Y-%m-%d_%H-%M-%S")
    rank, local_rank, world = R.distributed_rank()
    device = f"cuda:{local_rank}" if world > 1 and args.device.startswith("cuda") else args.device
    with contextlib.ExitStack() as stack:
        if rank == 0:  # rank 0 alone writes the folder
            claim_run_dir(run_dir, args.resume)
            stack.enter_context(RunLock(run_dir))
        return _session(args, cfg, task_cfg, iterations, run_dir, rank, world, device)


def _gradient_steps(runner) -> int | None:
    """Optimiser steps per iteration (mini-batches x epochs) of the runner's algorithm, as the ledger records it."""
    alg = runner.alg
    batches, epochs = getattr(alg, "num_mini_batches", None), getattr(alg, "num_learning_epochs", None)
    return batches * epochs if batches and epochs else None


def _runner(args: argparse.Namespace, cfg, task_cfg, run_dir: Path, device: str):
    """The env and the runner, resumed from ``--resume`` or, for an algorithm with a teacher, given it."""
    from nap_newton.compose import build_env
    from nap_newton.rl import checkpoints as C
    from nap_newton.rl import runner as R
    from nap_newton.rl.registry import get_algorithm

    vec = build_env(args.task, cfg, task_cfg, device)
    runner = R.make_runner(vec, cfg, run_dir, device)
    if args.resume:
        ckpt = R.resume(runner, args.resume)
        print(f"[train] resumed from {ckpt} at iteration {runner.current_learning_iteration}")
    elif (load_teacher := get_algorithm(cfg.algorithm.name).load_teacher) is not None:
        teacher = args.teacher or cfg.algorithm.teacher_checkpoint()
        if teacher is None:
            raise C.CheckpointError(f"algorithm {cfg.algorithm.name} needs a teacher: pass --teacher CHECKPOINT")
        teacher_file = latest_checkpoint(teacher)
        load_teacher(runner, teacher_file)
        print(f"[train] teacher: {teacher_file}")
    return vec, runner


def _session(args, cfg, task_cfg, iterations: int, run_dir: Path, rank: int, world: int, device: str) -> int:
    """Build, train and report, with the run folder claimed and locked."""
    import torch

    from nap_newton.rl import ledger as L
    from nap_newton.rl import runner as R

    torch.set_float32_matmul_precision(cfg.matmul_precision)  # TF32 on a GPU by default (rl/config.py)
    cfg.seed += rank  # different experience per rank, the same initial parameters (rank 0's, broadcast)
    R.seed_everything(cfg.seed)
    print(f"[train] task={args.task} device={device} envs={cfg.num_envs} iterations={iterations} (chunks of "
          f"{cfg.runner.save_interval}, a checkpoint after each"
          + (f", at most {args.max_minutes:g} min" if args.max_minutes else "") + f") dir={run_dir}"
          + (f" rank={rank}/{world}" if world > 1 else ""))  # fmt: skip
    vec, runner = _runner(args, cfg, task_cfg, run_dir, device)
    ledger = None
    if rank == 0:
        ledger = L.TrainingLedger(
            run_dir, device=device, num_envs=cfg.num_envs, steps_per_env=cfg.runner.num_steps_per_env,
            chunk=vec.unwrapped.chunk, world=world, gradient_steps=_gradient_steps(runner),
            overlays=[str(o) for o in args.overlay],
        )  # fmt: skip
        ledger.keep_until(runner.current_learning_iteration)  # only what a surviving checkpoint holds
    t0 = time.monotonic()
    minutes = args.max_minutes
    if args.stop_by is not None:  # what the scene build and kernel compilation took is off the training budget
        minutes = min(minutes if minutes is not None else float("inf"), max((args.stop_by - time.time()) / 60, 0.01))
    done = R.train(runner, iterations, cfg.runner.save_interval, minutes, run_dir, ledger)
    if world > 1:
        same = runner.parameters_in_sync()
        print(f"[train] rank {rank}: parameters identical across {world} ranks: {same}")
        R.shutdown_distributed()
        if not same:
            return 1
    if rank == 0:
        print(f"[train] {done} iterations in {time.monotonic() - t0:.1f} s; last checkpoint: "
              f"{latest_checkpoint(run_dir)}")  # fmt: skip
        total = L.load_ledger(run_dir)
        print(f"[train] run so far: {total['iterations']} iterations, {total['env_frames']:,} env frames, "
              f"{total['wall_s']:.0f} s on {', '.join(total['devices'])}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
