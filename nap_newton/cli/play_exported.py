"""Play an exported NaP controller (``chunk.onnx``, ``decoder.onnx``, ``controller.json``) in the Newton humanoid
scene with onnxruntime deciding every action: no rsl-rl, no training config, no checkpoint (deploy/player.py).

  python scripts/play_exported.py --controller exported/goal --waypoints "3,0 3,3 0,3" --out walk.gif
"""

from __future__ import annotations

import argparse
import sys

from nap_newton.cli.args import positive_float
from nap_newton.cli.errors import command


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controller", required=True, help="folder with chunk.onnx, decoder.onnx, controller.json")
    p.add_argument("--waypoints", default="3,0 3,3 0,3", help="'x,y x,y ...' (m, from the start)")
    p.add_argument("--seconds", type=positive_float, default=12.0)
    p.add_argument("--out", nargs="*", default=[], help=".gif and/or .mp4 of the walk")
    p.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: its own choice)")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.out:
        import nap_newton.render  # noqa: F401  (chooses MuJoCo's offscreen backend before any scene exists)
    from nap_newton.deploy.player import ExportedController, walk
    from nap_newton.eval.commands import parse_points

    ctrl = ExportedController(args.controller, 1, args.threads)
    r = walk(ctrl, parse_points(args.waypoints), args.seconds, record=bool(args.out))
    print(f"[play] {r.frames} frames in {r.wall_s:.1f} s ({r.frames / r.wall_s:.1f} frames/s with physics; the "
          f"exported decision path alone {r.frames / max(r.decide_s, 1e-9):.1f} frames/s, onnxruntime on the CPU); "
          f"waypoint {r.waypoint} of {r.waypoints}, goal held this frame: {r.holding_goal}")  # fmt: skip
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
