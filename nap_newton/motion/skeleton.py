"""A source skeleton motion (what a parser hands to retargeting) and the error every loader raises."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class MotionFormatError(ValueError):
    """A motion file is malformed; the message names the file and the line or field."""

    def __init__(self, path: str | Path, where: str, message: str) -> None:
        super().__init__(f"{path}: {where}: {message}")
        self.path = str(path)
        self.where = where


MAX_SPEED = 50.0  # m/s: no body part of a captured human moves faster; beyond it a file is corrupt, not "skating"


def check_speed(path: str | Path, positions: np.ndarray, fps: float, what: str) -> None:
    """Refuse a take in which a point of ``positions`` (T, ..., 3) moves faster than ``MAX_SPEED`` between two
    frames (a translation of 1e30, a unit mix-up): named, with the frame, before retargeting turns it into nonsense
    that the quality report would only call foot skating."""
    if len(positions) < 2:
        return
    step = np.linalg.norm(np.diff(np.asarray(positions, np.float64), axis=0), axis=-1).reshape(len(positions) - 1, -1)
    speed = step.max(axis=1) * fps
    bad = np.flatnonzero(~np.isfinite(speed) | (speed > MAX_SPEED))
    if len(bad):
        f = int(bad[0])
        why = f"over {MAX_SPEED:g} m/s: not human motion; a corrupt value or the wrong unit?"
        raise MotionFormatError(path, what, f"moves at {speed[f]:.3g} m/s from frame {f} to {f + 1} ({why})")


@dataclass
class SkeletonMotion:
    """Joint world positions of a source skeleton over time, in metres and in the project's frame (Z up,
    X forward, Y left). Retargeting needs nothing else: bone directions carry the pose, whatever the rig's
    rest pose or local axes are."""

    joint_names: list[str]
    positions: np.ndarray  # (T, J, 3) metres, Z up
    fps: float
    source: str
    description: str = ""
    meta: dict = field(default_factory=dict)

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise MotionFormatError(
                self.source,
                "bone map",
                f"joint '{name}' is not in the skeleton ({len(self.joint_names)} joints: "
                f"{', '.join(self.joint_names[:12])}{', ...' if len(self.joint_names) > 12 else ''})",
            ) from None


def euler_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices for angles (..., k) in degrees applied about the axes in ``order`` (e.g. "ZYX"),
    composed as R = R_order[0] @ R_order[1] @ ... (BVH channel order, intrinsic)."""
    angles = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    out = np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3)).copy()
    for k, axis in enumerate(order.upper()):
        c, s = np.cos(angles[..., k]), np.sin(angles[..., k])
        r = np.zeros((*angles.shape[:-1], 3, 3))
        i = "XYZ".index(axis)
        j, k2 = (i + 1) % 3, (i + 2) % 3
        r[..., i, i] = 1.0
        r[..., j, j] = c
        r[..., k2, k2] = c
        r[..., j, k2] = -s
        r[..., k2, j] = s
        out = out @ r
    return out


def up_axis_matrix(up: str, forward: str) -> np.ndarray:
    """Matrix taking source coordinates with the given up and forward axes ("+y", "-z", ...) to Z up, X forward."""

    def axis(spec: str) -> np.ndarray:
        sign = -1.0 if spec.startswith("-") else 1.0
        v = np.zeros(3)
        v["xyz".index(spec[-1].lower())] = sign
        return v

    u, f = axis(up), axis(forward)
    if abs(float(np.dot(u, f))) > 1e-6:
        raise ValueError(f"up axis {up} and forward axis {forward} must differ")
    left = np.cross(u, f)
    return np.stack((f, left, u))  # rows: target x (forward), y (left), z (up) in source coordinates


def orient_up(motion: SkeletonMotion, head: str, feet: list[str]) -> SkeletonMotion:
    """Rotate a motion whose up axis is unknown so that its head is above its feet (+z); the axis is the one
    along which head-minus-feet is largest on average, which holds for anything but lying takes."""
    d = motion.positions[:, motion.index(head)] - np.mean([motion.positions[:, motion.index(f)] for f in feet], 0)
    mean = d.mean(axis=0)
    axis = int(np.abs(mean).argmax())
    up = ("+" if mean[axis] > 0 else "-") + "xyz"[axis]
    conv = up_axis_matrix(up, "+" + "xyz"[(axis + 1) % 3])
    motion.positions = np.einsum("ij,tkj->tki", conv, motion.positions)
    motion.meta["detected_up"] = up
    return motion
