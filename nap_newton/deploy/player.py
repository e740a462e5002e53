"""Play an exported NaP controller (``chunk.onnx``, ``decoder.onnx``, ``controller.json``: export.py) in the Newton
humanoid scene with onnxruntime deciding every action: no rsl-rl, no training config, no checkpoint. The scene and
the far-goal task come from this package's simulator and task code, which know no rsl-rl; the loop is the one the
JSON states (per chunk the chunk graph, per frame the decoder graph, the history kept here).

  python scripts/play_exported.py --controller exported/goal --waypoints "3,0 3,3 0,3" --out walk.gif
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from nap_newton.cli.args import positive_float


class ExportedController:
    """The two ONNX graphs and the history they need, for ``num_envs`` characters."""

    def __init__(self, folder: str | Path, num_envs: int = 1, threads: int | None = None) -> None:
        import onnxruntime as ort

        folder = Path(folder)
        layout_path = folder / "controller.json"
        if not layout_path.is_file():
            raise FileNotFoundError(f"no controller.json in {folder} (made by scripts/export_controller.py)")
        self.layout = json.loads(layout_path.read_text())
        if self.layout.get("format") != "nap-newton controller 1":
            raise ValueError(f"{layout_path}: not a nap-newton controller layout")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        prov = ["CPUExecutionProvider"]
        self.chunk_graph = ort.InferenceSession(str(folder / "chunk.onnx"), opts, providers=prov)
        self.decoder_graph = ort.InferenceSession(str(folder / "decoder.onnx"), opts, providers=prov)
        self.k, self.h = int(self.layout["chunk"]), int(self.layout["history"])
        from nap_newton.deploy.export import FRAME_DIM

        self.history = np.zeros((num_envs, self.h, FRAME_DIM), np.float32)
        self.real = np.zeros(num_envs, np.int64)
        self.latents = np.zeros((num_envs, self.k, 32), np.float32)

    def reset(self, ids: np.ndarray) -> None:
        self.real[ids] = 0

    def begin_chunk(self, obs: np.ndarray) -> None:
        feed = {"obs": obs.astype(np.float32), "history": self.history, "real_frames": self.real}
        self.latents = self.chunk_graph.run(None, feed)[0]

    def targets(self, frame: int, proprio: np.ndarray) -> np.ndarray:
        feed = {"proprio": proprio.astype(np.float32), "z": self.latents[:, frame]}
        return self.decoder_graph.run(None, feed)[0]

    def observe(self, frame: int, state: np.ndarray) -> None:
        """The state after frame ``frame`` (N, 151: root position, rotation, velocities, hinge angles and rates)
        joins the history with the latent that made it."""
        new = np.concatenate((self.latents[:, frame], state), axis=-1)[:, None]
        self.history = np.concatenate((self.history[:, 1:], new), axis=1)
        self.real = np.minimum(self.real + 1, self.h)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controller", required=True, help="folder with chunk.onnx, decoder.onnx, controller.json")
    p.add_argument("--waypoints", default="3,0 3,3 0,3", help="'x,y x,y ...' (m, from the start)")
    p.add_argument("--seconds", type=positive_float, default=12.0)
    p.add_argument("--out", nargs="*", default=[], help=".gif and/or .mp4 of the walk")
    p.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: its own choice)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.out:
        import nap_newton.render  # noqa: F401  (chooses MuJoCo's offscreen backend before any scene exists)
    import torch

    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.tasks.goal import GoalCfg, GoalTask
    from nap_newton.eval.commands import WaypointCommander, parse_points
    from nap_newton.sim.scene import SceneCfg

    try:
        ctrl = ExportedController(args.controller, 1, args.threads)
        if ctrl.layout.get("task") != "goal":
            raise ValueError(f"this player walks far-goal controllers; {args.controller} is for {ctrl.layout['task']}")
        points = parse_points(args.waypoints)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    fe = FrameEnv(EnvCfg(scene=SceneCfg(num_envs=1, device="cpu"), episode_length_s=args.seconds + 1.0),
                  GoalTask, GoalCfg())  # fmt: skip
    WaypointCommander(fe, points)
    recorder = None
    if args.out:
        from nap_newton.render.record import TrajectoryRecorder

        recorder = TrajectoryRecorder(fe, world=0, max_frames=round(args.seconds / fe.frame_dt))
    s = fe.scene
    frames, decide_s, t0 = round(args.seconds / fe.frame_dt), 0.0, time.perf_counter()
    done = 0
    while done < frames:
        t = time.perf_counter()
        ctrl.begin_chunk(fe.observations()["policy"].numpy())
        decide_s += time.perf_counter() - t
        for i in range(ctrl.k):
            t = time.perf_counter()
            pd = ctrl.targets(i, fe.proprioception().numpy())
            decide_s += time.perf_counter() - t
            out = fe.step_frame(torch.from_numpy(pd))
            state = torch.cat((s.root_pos, s.root_rot, s.root_lin_vel, s.root_ang_vel, s.dof_pos, s.dof_vel), -1)
            ctrl.observe(i, state.numpy())
            done += 1
            if bool((out.terminated | out.truncated)[0]) or done >= frames:
                break
        if bool((out.terminated | out.truncated)[0]) and done < frames:
            ids = torch.tensor([0])
            fe.end_episodes(ids, out.terminated[ids], torch.zeros(1))
            ctrl.reset(np.array([0]))
    wall = time.perf_counter() - t0
    reached = int(fe.task.reached.sum())
    print(f"[play] {done} frames in {wall:.1f} s ({done / wall:.1f} frames/s with physics; the exported decision "
          f"path alone {done / max(decide_s, 1e-9):.1f} frames/s, onnxruntime on the CPU); waypoint "
          f"{int(fe.frame_hooks[0].index[0]) + 1} of {len(points)}, goal held this frame: {bool(reached)}")  # fmt: skip
    if recorder is not None:
        from nap_newton.render.renderer import TrajectoryRenderer, label, write_video

        traj = recorder.trajectory(label="exported NaP controller")
        renderer = TrajectoryRenderer([traj])
        images = [label(f, [traj.label]) for f in renderer.frames()]
        renderer.close()
        for path in args.out:
            write_video(images, path, fps=traj.fps)
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
