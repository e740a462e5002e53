"""Run a trained checkpoint for a number of episodes and print episode statistics (optionally as JSON)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nap_newton.config import ConfigError
from nap_newton.envs.registry import TASKS


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--task", required=True, help=f"one of: {', '.join(sorted(TASKS))}")
    p.add_argument("--checkpoint", required=True, help="model_N.pt or a run directory (latest checkpoint)")
    p.add_argument("--config", default=None, help="training YAML (default rsl_configs/<task>.yaml)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-envs", type=int, default=None, help="parallel worlds (default: min(episodes, config))")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=123)
    p.add_argument("--out", default=None, help="write the statistics to this JSON file")
    p.add_argument("--record", default=None, help="save world 0's body transforms to this trajectory file (.npz)")
    p.add_argument("--record-seconds", type=float, default=None, help="how much to record (default: one episode)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.eval.episodes import run_episodes
    from nap_newton.rl import runner as R

    try:
        cfg, task_cfg = R.load_train_cfg(args.task, args.config)
        ckpt = R.latest_checkpoint(args.checkpoint)
    except (ConfigError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg.num_envs = args.num_envs or min(args.episodes, max(cfg.num_envs, 1))
    R.seed_everything(args.seed)
    env = R.build_env(args.task, cfg, task_cfg, args.device)
    runner = R.make_runner(env, cfg, None, args.device)
    R.load_checkpoint(runner, ckpt)
    policy = runner.get_inference_policy(args.device)
    recorder = None
    if args.record:
        from nap_newton.render.record import TrajectoryRecorder

        frame_env = env.env.env
        seconds = args.record_seconds or cfg.env.episode_length_s
        recorder = TrajectoryRecorder(frame_env, world=0, max_frames=round(seconds / frame_env.frame_dt))
    stats = run_episodes(env, policy, args.episodes)
    if recorder is not None:
        recorder.trajectory(label=f"{args.task} {ckpt.name}").save(args.record)
        print(f"recorded {len(recorder.pos)} frames of world 0 to {args.record}")
    stats = {
        "task": args.task,
        "checkpoint": str(ckpt),
        "device": R.device_label(args.device),
        "num_envs": cfg.num_envs,
        "training": R.load_ledger(ckpt.parent),
        **stats,
    }
    print(json.dumps(stats, indent=2))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(stats, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
