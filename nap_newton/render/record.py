"""Record one world's body transforms (and task markers) frame by frame from a running FrameEnv."""

from __future__ import annotations

import numpy as np

from nap_newton.envs.base import FrameEnv
from nap_newton.render.trajectory import Marker, Trajectory


class TrajectoryRecorder:
    """Attach to ``env.frame_hooks``; every simulated frame of world ``world`` is kept, up to ``max_frames``."""

    def __init__(self, env: FrameEnv, world: int = 0, max_frames: int | None = None) -> None:
        self.env = env
        self.world = world
        self.max_frames = max_frames
        self.pos: list[np.ndarray] = []
        self.rot: list[np.ndarray] = []
        self.markers: dict[str, list[np.ndarray]] = {}
        env.frame_hooks.append(self)

    def __call__(self, env: FrameEnv) -> None:
        if self.full:
            return
        s = env.scene
        self.pos.append(s.body_pos[self.world].detach().cpu().numpy().copy())
        self.rot.append(s.body_rot[self.world].detach().cpu().numpy().copy())
        for name, p in env.task.markers().items():
            self.markers.setdefault(name, []).append(p[self.world].detach().cpu().numpy().copy())

    @property
    def full(self) -> bool:
        return self.max_frames is not None and len(self.pos) >= self.max_frames

    def detach(self) -> None:
        if self in self.env.frame_hooks:
            self.env.frame_hooks.remove(self)

    def trajectory(self, label: str = "") -> Trajectory:
        if not self.pos:
            raise RuntimeError("nothing recorded yet")
        markers = [Marker(k, np.stack(v)) for k, v in self.markers.items()]
        boxes = np.array([(*c, *h) for c, h in self.env.task.scenery()], dtype=np.float32).reshape(-1, 6)
        return Trajectory(np.stack(self.pos), np.stack(self.rot), 1.0 / self.env.frame_dt, markers, label, boxes)
