"""Render to MP4 and/or GIF, headless: a motion-library clip, a policy rollout, or recorded trajectory files
(two or more render side by side). See docs/rendering.md for the system package it needs (libosmesa6)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nap_newton.render  # noqa: F401  (chooses the GL backend before mujoco is imported)
from nap_newton.cli.args import positive_float, positive_int
from nap_newton.cli.errors import command, error_exit
from nap_newton.paths import latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--motion", nargs="+", help="motion library (.npz); pick the clip with --clip; several: that clip side by side"
    )
    src.add_argument("--trajectory", nargs="+", help="trajectory file(s) from play.py --record; several: side by side")
    src.add_argument("--checkpoint", help="policy checkpoint (or run folder) to roll out; needs --task")
    p.add_argument("--clip", default="0", help="clip index or a substring of its source file name (with --motion)")
    p.add_argument("--task", default=None, help="task of the checkpoint")
    p.add_argument(
        "--seconds", type=positive_float, default=None, help="length to render (default: clip / one episode)"
    )
    p.add_argument("--out", nargs="+", required=True, help="output file(s): .mp4 and/or .gif")
    p.add_argument("--width", type=positive_int, default=320)
    p.add_argument("--height", type=positive_int, default=240)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--terrain", default=None, help="terrain spec to draw (and, for a rollout, to run on)")
    p.add_argument("--terrain-seed", type=int, default=0)
    return p.parse_args(argv)


def _clip_trajectory(path: str, clip: str, seconds: float | None, name_library: bool = False):
    from nap_newton.motion.library import MotionLibrary
    from nap_newton.render.trajectory import Trajectory

    lib = MotionLibrary(path)
    if clip.isdigit():
        i = int(clip)
        if i >= lib.num_clips:
            raise SystemExit(f"error: clip {i} out of range (the library has {lib.num_clips})")
    else:
        hits = [k for k, s in enumerate(lib.sources) if clip in Path(s).name]
        if not hits:
            raise SystemExit(f"error: no clip whose file name contains '{clip}'")
        i = hits[0]
    c = lib.clip(i)
    n = len(c["body_pos"]) if seconds is None else min(len(c["body_pos"]), round(seconds * float(lib.clip_fps[i])))
    label = Path(lib.sources[i]).stem + (f" ({Path(path).stem})" if name_library else "")
    return Trajectory(c["body_pos"][:n].numpy(), c["body_rot"][:n].numpy(), float(lib.clip_fps[i]), label=label)


def _rollout_trajectory(
    task: str, checkpoint: str, seconds: float | None, seed: int, terrain: str | None, terrain_seed: int
):
    import torch

    from nap_newton.compose import load_policy, load_train_cfg
    from nap_newton.render.record import TrajectoryRecorder
    from nap_newton.rl import runner as R

    cfg, task_cfg = load_train_cfg(task)
    cfg.num_envs = 1
    if terrain:
        cfg.env.terrain, cfg.env.terrain_seed = terrain, terrain_seed
    R.seed_everything(seed)
    ckpt = latest_checkpoint(checkpoint)
    loaded = load_policy(task, cfg, task_cfg, "cpu", ckpt)
    env, policy = loaded.env, loaded.policy
    frames = round((seconds or cfg.env.episode_length_s) / env.frame_env.frame_dt)
    rec = TrajectoryRecorder(env.frame_env, max_frames=frames)
    obs = env.observations()
    with torch.inference_mode():
        while not rec.full:
            obs = env.step(policy(obs)).observations
    return rec.trajectory(label=f"{task} {ckpt.name}")


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.render.renderer import RenderBackendError, TrajectoryRenderer, label, write_video
    from nap_newton.render.trajectory import Trajectory

    for out in args.out:
        if Path(out).suffix.lower() not in (".mp4", ".gif"):
            return error_exit(f"{out}: output must end in .mp4 or .gif")
    try:
        if args.motion:
            trajs = [_clip_trajectory(m, args.clip, args.seconds, len(args.motion) > 1) for m in args.motion]
        elif args.trajectory:
            trajs = [Trajectory.load(p) for p in args.trajectory]
        else:
            if not args.task:
                return error_exit("--checkpoint needs --task")
            trajs = [
                _rollout_trajectory(
                    args.task, args.checkpoint, args.seconds, args.seed, args.terrain, args.terrain_seed
                )
            ]
        terrain = None
        if args.terrain:
            from nap_newton.terrain.generator import generate
            from nap_newton.terrain.spec import load_terrain_cfg

            terrain = generate(load_terrain_cfg(args.terrain), args.terrain_seed)
        renderer = TrajectoryRenderer(trajs, width=args.width, height=args.height, terrain=terrain)
    except RenderBackendError as e:  # no headless GL here: named, like a bad file
        return error_exit(e)
    frames = [label(f, [t.label for t in trajs]) for f in renderer.frames()]
    renderer.close()
    for out in args.out:
        write_video(frames, out, fps=trajs[0].fps)
        print(f"wrote {out}: {len(frames)} frames at {trajs[0].fps:g} fps, {Path(out).stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
