"""Evaluate a trained checkpoint, or a scripted agent (zero / random / reference-pd actions, to check an MDP),
for a number of whole episodes of any task: the task's success rule, episode length, return, the task's metrics
and jerk, printed and optionally written as JSON."""

from __future__ import annotations

import argparse
import json
import sys

from nap_newton.cli.args import device_arg, positive_float, positive_int, world_counts, writable_file
from nap_newton.cli.errors import command
from nap_newton.envs.registry import TASKS
from nap_newton.paths import latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--task", required=True, help=f"one of: {', '.join(sorted(TASKS))}")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", help="model_N.pt or a run directory (latest checkpoint)")
    who.add_argument("--policy", choices=["zero", "random", "reference-pd"], help="a scripted agent instead")
    p.add_argument("--config", default=None, help="training YAML (default: the task's, rsl_configs/)")
    p.add_argument(
        "--overlay", action="append", default=[],
        help="YAML merged over the config, e.g. rsl_configs/eval_goal.yaml (the paper's evaluation); repeatable",
    )  # fmt: skip
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument(
        "--num-envs", type=positive_int, default=None, help="parallel worlds (default: min(episodes, config))"
    )
    p.add_argument("--episodes", type=positive_int, default=100)
    p.add_argument("--seed", type=int, default=123)
    p.add_argument("--out", type=writable_file, default=None, help="write the statistics to this JSON file")
    p.add_argument("--record", default=None, help="save world 0's body transforms to this trajectory file (.npz)")
    p.add_argument(
        "--record-seconds", type=positive_float, default=None,
        help="how much to record (default: one episode; more than an episode lengthens the episodes)",
    )  # fmt: skip
    p.add_argument(
        "--waypoints",
        default=None,
        help="far goal: walk through 'x,y x,y ...' (m, from each start) instead of random goals",
    )
    p.add_argument(
        "--velocities",
        default=None,
        help="velocity control: 't:vx,vy ...' (s: m/s) commands instead of one random target",
    )
    p.add_argument(
        "--tile", default=None,
        help="terrain policies: play every episode on one tile, 'TYPE:LEVEL' (e.g. stairs_up:3), not the curriculum's",
    )  # fmt: skip
    p.add_argument(
        "--fps-batches", type=world_counts, default=None,
        help="also time the whole loop (policy, action layer, physics) at these world counts, e.g. 1,4096",
    )  # fmt: skip
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.compose import load_policy, load_train_cfg
    from nap_newton.eval.episodes import loop_frames_per_s, run_episodes
    from nap_newton.eval.policies import SCRIPTED
    from nap_newton.eval.results import json_safe, write_json
    from nap_newton.rl import ledger as L
    from nap_newton.rl import runner as R

    cfg, task_cfg = load_train_cfg(args.task, args.config, args.overlay)
    ckpt = latest_checkpoint(args.checkpoint) if args.checkpoint else None
    cfg.num_envs = args.num_envs or min(args.episodes, max(cfg.num_envs, 1))
    if args.record and args.record_seconds and args.record_seconds > cfg.env.episode_length_s:
        # a recording stops when world 0's episode ends: lengthen the episodes rather than cut the recording short
        print(f"[play] episodes of {args.record_seconds:g} s for --record-seconds (the config's: "
              f"{cfg.env.episode_length_s:g} s)")  # fmt: skip
        cfg.env.episode_length_s = args.record_seconds
    R.seed_everything(args.seed)

    def build(num_envs: int):
        """The env at ``num_envs`` worlds and the policy acting in it (the checkpoint's, or a scripted one)."""
        cfg.num_envs = num_envs
        loaded = load_policy(args.task, cfg, task_cfg, args.device, ckpt, scripted=SCRIPTED.get(args.policy))
        return loaded.env, loaded.policy

    env, policy = build(cfg.num_envs)
    recorder = _steer_and_record(args, env, cfg.env.episode_length_s)
    stats = run_episodes(env, policy, args.episodes)
    label = ckpt.name if ckpt is not None else f"{args.policy} agent"
    if recorder is not None:
        recorder.trajectory(label=f"{args.task} {label}").save(args.record)
        print(f"recorded {len(recorder.pos)} frames of world 0 to {args.record}")
    speed = []
    for batch in args.fps_batches or []:
        fps = loop_frames_per_s(*build(batch))
        speed.append({"num_envs": batch, "frames_per_s": fps})
        print(f"[play] whole loop at {batch} worlds: {fps:,.0f} simulated frames/s on {L.device_label(args.device)}")
    stats = {
        "task": args.task, "checkpoint": str(ckpt) if ckpt is not None else None, "policy": args.policy,
        "config": str(args.config) if args.config else None, "overlays": [str(o) for o in args.overlay],
        "tile": args.tile,
        "action": cfg.action.get("name", "identity"),  # the method: nap, identity (raw PPO), latent, guidance
        "action_inputs": env.layer.identity(),  # chunk, and the prior and latent model by content
        "device": L.device_label(args.device), "num_envs": env.num_envs,
        "training": L.load_ledger(ckpt.parent) if ckpt is not None else None,
        **stats, **({"speed": speed} if speed else {}),
    }  # fmt: skip
    print(json.dumps(json_safe(stats), indent=2))
    if args.out:
        write_json(args.out, stats)
    return 0


def _steer_and_record(args: argparse.Namespace, env, episode_s: float):
    """The tile asked for, the waypoint and velocity commanders asked for, and the recorder of world 0 (None
    without --record)."""
    from nap_newton.eval.commands import (
        VelocityCommander,
        WaypointCommander,
        hold_tile,
        parse_points,
        parse_tile,
        parse_velocities,
    )

    if args.tile:
        hold_tile(env.frame_env, parse_tile(args.tile))
    if args.waypoints:
        WaypointCommander(env.frame_env, parse_points(args.waypoints))
    if args.velocities:
        VelocityCommander(env.frame_env, parse_velocities(args.velocities))
    if not args.record:
        return None
    from nap_newton.render.record import TrajectoryRecorder

    seconds = args.record_seconds or episode_s
    return TrajectoryRecorder(env.frame_env, world=0, max_frames=round(seconds / env.frame_env.frame_dt))


if __name__ == "__main__":
    sys.exit(main())
