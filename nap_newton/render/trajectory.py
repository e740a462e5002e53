"""Trajectory files: world transforms of the 24 bodies per frame (+ optional task markers), compact npz.

This is what a GPU run writes so that a CPU machine can render it later; nothing in it depends on the
simulator. Positions are float32 metres, rotations float16 unit quaternions (xyzw; renormalised on load).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nap_newton.humanoid import spec


@dataclass
class Marker:
    """A task marker drawn as a sphere: goal, hand target, seat..."""

    name: str
    positions: np.ndarray  # (T, 3)
    rgba: tuple[float, float, float, float] = (0.9, 0.2, 0.2, 0.9)
    radius: float = 0.08


@dataclass
class Trajectory:
    body_pos: np.ndarray  # (T, 24, 3)
    body_rot: np.ndarray  # (T, 24, 4) xyzw
    fps: float = 30.0
    markers: list[Marker] = field(default_factory=list)
    label: str = ""
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6), np.float32))  # static scenery: centre, half

    def __post_init__(self) -> None:
        t = len(self.body_pos)
        if self.body_pos.shape != (t, spec.NUM_BODIES, 3) or self.body_rot.shape != (t, spec.NUM_BODIES, 4):
            raise ValueError(
                f"trajectory arrays must be (T, {spec.NUM_BODIES}, 3) and (T, {spec.NUM_BODIES}, 4), got "
                f"{self.body_pos.shape} and {self.body_rot.shape}"
            )
        if self.boxes.ndim != 2 or self.boxes.shape[1] != 6:
            raise ValueError(f"scenery boxes must be (n, 6) (centre, half extents), got {self.boxes.shape}")
        for m in self.markers:
            if m.positions.shape != (t, 3):
                raise ValueError(f"marker '{m.name}' must be ({t}, 3), got {m.positions.shape}")

    @property
    def num_frames(self) -> int:
        return len(self.body_pos)

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {}
        for i, m in enumerate(self.markers):
            extra[f"marker{i}_pos"] = m.positions.astype(np.float32)
            extra[f"marker{i}_meta"] = np.array([m.name, *map(str, m.rgba), str(m.radius)])
        np.savez_compressed(
            path,
            body_pos=self.body_pos.astype(np.float32),
            body_rot=self.body_rot.astype(np.float16),
            fps=np.array(self.fps),
            label=np.array(self.label),
            num_markers=np.array(len(self.markers)),
            boxes=self.boxes.astype(np.float32),
            **extra,
        )

    @staticmethod
    def load(path: str | Path) -> Trajectory:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no trajectory file at {path}")
        with np.load(path, allow_pickle=False) as z:
            for key in ("body_pos", "body_rot", "fps"):
                if key not in z.files:
                    raise ValueError(f"{path}: not a trajectory file (no '{key}')")
            rot = z["body_rot"].astype(np.float32)
            rot /= np.linalg.norm(rot, axis=-1, keepdims=True).clip(min=1e-6)
            markers = []
            for i in range(int(z["num_markers"]) if "num_markers" in z.files else 0):
                meta = z[f"marker{i}_meta"]
                markers.append(
                    Marker(str(meta[0]), z[f"marker{i}_pos"], tuple(float(v) for v in meta[1:5]), float(meta[5]))
                )
            return Trajectory(
                z["body_pos"].astype(np.float32),
                rot,
                float(z["fps"]),
                markers,
                str(z["label"]) if "label" in z.files else "",
                z["boxes"].astype(np.float32) if "boxes" in z.files else np.zeros((0, 6), np.float32),
            )
