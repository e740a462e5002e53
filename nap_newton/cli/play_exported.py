"""Play an exported NaP controller (``chunk.onnx``, ``decoder.onnx``, ``controller.json``) in the Newton humanoid
scene with onnxruntime deciding every action: no rsl-rl, no training config, no checkpoint (deploy/player.py).
The task, its settings and the terrain come from controller.json; a far-goal controller walks waypoints, a
velocity controller follows timed commands, reach and sit play their task's own targets.

  python scripts/play_exported.py --controller exported/goal --waypoints "3,0 3,3 0,3" --out walk.gif
  python scripts/play_exported.py --controller exported/velocity --velocities "0:1,0 4:0,1.5" --seconds 8
  python scripts/play_exported.py --controller exported/goal_terrain --tile stairs_up:3 --out stairs.gif
"""

from __future__ import annotations

import argparse
import sys

from nap_newton.cli.args import positive_float
from nap_newton.cli.errors import command, error_exit

DEFAULT_WAYPOINTS = "3,0 3,3 0,3"  # a far-goal controller's walk when --waypoints is not given


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controller", required=True, help="folder with chunk.onnx, decoder.onnx, controller.json")
    p.add_argument(
        "--waypoints", default=None, help=f"far goal: 'x,y x,y ...' (m, from the start; default '{DEFAULT_WAYPOINTS}')"
    )
    p.add_argument("--velocities", default=None, help="velocity control: 't:vx,vy ...' (s: m/s) commands")
    p.add_argument(
        "--tile", default=None, help="terrain controllers: 'TYPE:LEVEL' tile to play on (default: the first level)"
    )
    p.add_argument("--seconds", type=positive_float, default=12.0)
    p.add_argument("--out", nargs="*", default=[], help=".gif and/or .mp4 of the play")
    p.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: its own choice)")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.out:
        import nap_newton.render  # noqa: F401  (chooses MuJoCo's offscreen backend before any scene exists)
    from nap_newton.deploy.player import ExportedController, play
    from nap_newton.eval.commands import parse_points, parse_tile, parse_velocities

    ctrl = ExportedController(args.controller, 1, args.threads)
    task = ctrl.layout.get("task")
    for flag, value, wants in (("--waypoints", args.waypoints, "goal"), ("--velocities", args.velocities, "velocity")):
        if value is not None and task != wants:
            return error_exit(f"{flag} steers a {wants} controller; this one is for {task}")
    points = parse_points(args.waypoints or DEFAULT_WAYPOINTS) if task == "goal" else None
    velocities = parse_velocities(args.velocities) if args.velocities else None
    tile = parse_tile(args.tile) if args.tile else None
    r = play(ctrl, args.seconds, points, velocities, record=bool(args.out), tile=tile)
    steered = f"; waypoint {r.waypoint} of {r.waypoints}" if r.waypoints else ""
    if tile:
        steered += f"; on {tile[0]} level {tile[1]}"
    metrics = ", ".join(f"{k} {v:.3g}" for k, v in r.metrics.items())
    print(f"[play] {task}: {r.frames} frames in {r.wall_s:.1f} s ({r.frames / r.wall_s:.1f} frames/s with physics; "
          f"the exported decision path alone {r.frames / max(r.decide_s, 1e-9):.1f} frames/s, onnxruntime on the "
          f"CPU); {r.restarts} early episode ends{steered}; last episode: {metrics}")  # fmt: skip
    if r.trajectory is not None:
        from nap_newton.render.renderer import TrajectoryRenderer, label, write_video

        renderer = TrajectoryRenderer([r.trajectory], terrain=r.terrain)
        images = [label(f, [r.trajectory.label]) for f in renderer.frames()]
        renderer.close()
        for path in args.out:
            write_video(images, path, fps=r.trajectory.fps)
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
