"""Play an exported NaP controller (``chunk.onnx``, ``decoder.onnx``, ``controller.json``: export.py) in the Newton
humanoid scene with onnxruntime deciding every action: no rsl-rl, no training config, no checkpoint. The scene and
the task come from this package's simulator and task code, which know no rsl-rl, built as controller.json records
the training environment; the loop is the one the JSON states (per chunk the chunk graph, per frame the decoder
graph, the history kept here). The command is ``scripts/play_exported.py`` (cli/play_exported.py).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def session(path: str | Path, threads: int | None = None):
    """An onnxruntime CPU session for an exported graph. Its warnings are off: on every load onnxruntime warns
    that it cannot constant-fold the exporter's CastLike nodes (hundreds for the autoregressive sampler), which
    says nothing about the results; letting torch's exporter optimise them away runs no faster (27.5 ms a chunk
    against 25.3 unoptimised, small prior, k = 8) and makes exporting six times longer (690 vs 114 s). Errors still
    raise."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.log_severity_level = 3  # errors and fatal only
    if threads:
        opts.intra_op_num_threads = threads
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


class ExportedController:
    """The two ONNX graphs and the history they need, for ``num_envs`` characters."""

    def __init__(self, folder: str | Path, num_envs: int = 1, threads: int | None = None) -> None:
        folder = Path(folder)
        layout_path = folder / "controller.json"
        if not layout_path.is_file():
            raise FileNotFoundError(f"no controller.json in {folder} (made by scripts/export_controller.py)")
        self.layout = json.loads(layout_path.read_text())
        if self.layout.get("format") != "nap-newton controller 1":
            raise ValueError(f"{layout_path}: not a nap-newton controller layout")
        self.chunk_graph = session(folder / "chunk.onnx", threads)
        self.decoder_graph = session(folder / "decoder.onnx", threads)
        self.k, self.h = int(self.layout["chunk"]), int(self.layout["history"])
        self.groups: list[str] = list(self.layout.get("obs_groups", ["policy"]))
        from nap_newton.prior.tokens import FRAME_DIM

        self.history = np.zeros((num_envs, self.h, FRAME_DIM), np.float32)
        self.real = np.zeros(num_envs, np.int64)
        self.latents = np.zeros((num_envs, self.k, 32), np.float32)

    def policy_input(self, obs: dict) -> np.ndarray:
        """The chunk graph's ``obs``: the task's observation groups (arrays or CPU tensors) concatenated in the
        order the exported policy reads them (the layout's ``obs_groups``; proprioception and task inputs, then
        the height map on terrain)."""
        return np.concatenate([np.asarray(obs[g], dtype=np.float32) for g in self.groups], axis=-1)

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


@dataclass
class Play:
    """What one play did: frames played, wall time with physics, time in the exported decision path alone, the
    episodes that ended early (falls; each restarts the character and its history), the task's metrics for the
    last episode (``Task.metrics``), the waypoint reached (far goal with waypoints; else 0 of 0), and the
    recorded trajectory and terrain (when asked for)."""

    frames: int
    wall_s: float
    decide_s: float
    restarts: int
    metrics: dict[str, float]
    waypoint: int = 0
    waypoints: int = 0
    trajectory: object | None = None
    terrain: object | None = None  # the terrain played on (``TerrainData``), for the renderer; None: flat


def player_env(ctrl: ExportedController, seconds: float, tile: tuple[str, int] | None = None):
    """One world of the task the controller was trained for, as it was trained (the layout's ``env`` and
    ``task_cfg``: terrain, solver settings, the task's distributions), its episode as long as the play. A terrain
    controller starts on its curriculum's first level unless ``tile`` (terrain type, level) holds it elsewhere."""
    import dataclasses

    from nap_newton.config import from_dict
    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.registry import get_task, task_config
    from nap_newton.eval.commands import hold_tile

    task = str(ctrl.layout.get("task"))
    env_cfg = from_dict(EnvCfg, ctrl.layout.get("env", {}), "env")
    scene = dataclasses.replace(env_cfg.scene, num_envs=1, device="cpu")
    env_cfg = dataclasses.replace(env_cfg, scene=scene, episode_length_s=seconds + 1.0)
    fe = FrameEnv(env_cfg, get_task(task).task_cls, task_config(task, ctrl.layout.get("task_cfg", {})))
    missing = sorted(set(ctrl.groups) - set(fe.observations()))
    if missing:
        raise ValueError(f"the controller reads observation groups {missing} that the {task} task does not give")
    if tile is not None:
        hold_tile(fe, tile)
    return fe


def play(ctrl: ExportedController, seconds: float, points: list[tuple[float, float]] | None = None,
         velocities: list[tuple[float, float, float]] | None = None, record: bool = False,
         tile: tuple[str, int] | None = None) -> Play:  # fmt: skip
    """Step one Newton humanoid for ``seconds`` in the controller's task, every action from ``ctrl``: a far-goal
    controller through ``points`` (waypoints), a velocity controller by the timed ``velocities``, or the task's
    own targets. An episode that ends early (a fall) restarts the character and its history. A terrain
    controller plays on its terrain and reads the height map, on ``tile`` (terrain type, level) if given."""
    import torch

    from nap_newton.eval.commands import VelocityCommander, WaypointCommander
    from nap_newton.prior.tokens import state_record

    fe = player_env(ctrl, seconds, tile)
    waypoints = WaypointCommander(fe, points) if points else None
    if velocities:
        VelocityCommander(fe, velocities)
    recorder = None
    if record:
        from nap_newton.render.record import TrajectoryRecorder

        recorder = TrajectoryRecorder(fe, world=0, max_frames=round(seconds / fe.frame_dt))
    s, world = fe.scene, torch.tensor([0])
    frames, decide_s, t0 = round(seconds / fe.frame_dt), 0.0, time.perf_counter()
    done = restarts = 0
    while done < frames:
        t = time.perf_counter()
        ctrl.begin_chunk(ctrl.policy_input(fe.observations()))
        decide_s += time.perf_counter() - t
        for i in range(ctrl.k):
            t = time.perf_counter()
            pd = ctrl.targets(i, fe.proprioception().numpy())
            decide_s += time.perf_counter() - t
            out = fe.step_frame(torch.from_numpy(pd))
            state = torch.cat(list(state_record(s).values()), -1)
            ctrl.observe(i, state.numpy())
            done += 1
            ended = bool((out.terminated | out.truncated)[0])
            if ended or done >= frames:
                break
        if ended and done < frames:
            fe.end_episodes(world, out.terminated[world], torch.zeros(1))
            ctrl.reset(np.array([0]))
            restarts += 1
    metrics = {k: float(v[0]) for k, v in fe.task.metrics(world).items()}
    traj = recorder.trajectory(label="exported NaP controller") if recorder is not None else None
    reached = (int(waypoints.index[0]) + 1, len(points)) if waypoints is not None else (0, 0)
    return Play(done, time.perf_counter() - t0, decide_s, restarts, metrics, *reached, traj, fe.terrain)
