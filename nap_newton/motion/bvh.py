"""BVH reader: hierarchy, channels and frames -> joint world positions (End Sites included as ``<joint>_end``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nap_newton.motion.skeleton import MotionFormatError, SkeletonMotion, euler_matrix, up_axis_matrix

_ROT = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    channel_start: int = 0


def _parse_hierarchy(lines: list[str], path: Path) -> tuple[list[_Joint], int]:
    joints: list[_Joint] = []
    stack: list[int] = []
    n_channels = 0
    i = 0
    pending: tuple[str, int] | None = None  # (name, parent) of a joint whose "{" is next
    while i < len(lines):
        raw = lines[i]
        tok = raw.split()
        lineno = i + 1
        i += 1
        if not tok:
            continue
        key = tok[0]
        if key == "HIERARCHY":
            continue
        if key == "MOTION":
            if stack:
                raise MotionFormatError(path, f"line {lineno}", "MOTION before the hierarchy's braces closed")
            return joints, i
        if key in ("ROOT", "JOINT", "End"):
            if key == "End":
                if not stack:
                    raise MotionFormatError(path, f"line {lineno}", "End Site outside a joint")
                name = f"{joints[stack[-1]].name}_end"
            else:
                if len(tok) < 2:
                    raise MotionFormatError(path, f"line {lineno}", f"{key} without a name")
                name = tok[1]
                if key == "ROOT" and joints:
                    raise MotionFormatError(path, f"line {lineno}", "a second ROOT (only one skeleton per file)")
            pending = (name, stack[-1] if stack else -1)
        elif key == "{":
            if pending is None:
                raise MotionFormatError(path, f"line {lineno}", "'{' without ROOT, JOINT or End Site")
            joints.append(_Joint(pending[0], pending[1], np.zeros(3)))
            stack.append(len(joints) - 1)
            pending = None
        elif key == "}":
            if not stack:
                raise MotionFormatError(path, f"line {lineno}", "unbalanced '}'")
            stack.pop()
        elif key == "OFFSET":
            if not stack or len(tok) != 4:
                raise MotionFormatError(path, f"line {lineno}", "OFFSET needs three numbers inside a joint")
            try:
                joints[stack[-1]].offset = np.array([float(v) for v in tok[1:]])
                if not np.isfinite(joints[stack[-1]].offset).all():
                    raise ValueError
            except ValueError:
                raise MotionFormatError(
                    path, f"line {lineno}", f"OFFSET values are not finite numbers: {raw.strip()}"
                ) from None
        elif key == "CHANNELS":
            if not stack:
                raise MotionFormatError(path, f"line {lineno}", "CHANNELS outside a joint")
            try:
                count = int(tok[1])
            except (IndexError, ValueError):
                raise MotionFormatError(path, f"line {lineno}", "CHANNELS needs a count") from None
            names = tok[2:]
            if len(names) != count:
                raise MotionFormatError(path, f"line {lineno}", f"CHANNELS says {count} but lists {len(names)}")
            for c in names:
                if c not in _ROT and c not in _POS:
                    raise MotionFormatError(
                        path, f"line {lineno}", f"unknown channel '{c}' (valid: {', '.join([*_POS, *_ROT])})"
                    )
            j = joints[stack[-1]]
            j.channels, j.channel_start = names, n_channels
            n_channels += count
        else:
            raise MotionFormatError(path, f"line {lineno}", f"unexpected '{key}' in HIERARCHY")
    raise MotionFormatError(path, "end of file", "no MOTION section (truncated file?)")


def load_bvh(
    path: str | Path, unit_scale: float = 0.01, up: str = "+z", forward: str = "-y", description: str = ""
) -> SkeletonMotion:
    """Read a BVH file. ``unit_scale`` converts its length unit to metres (cm -> 0.01); ``up``/``forward``
    name the file's up and forward axes so the result is Z up, X forward."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no BVH file at {path}")
    lines = path.read_text(errors="replace").splitlines()
    joints, i = _parse_hierarchy(lines, path)
    if not joints:
        raise MotionFormatError(path, "HIERARCHY", "no joints")

    def header(prefix: str) -> str:
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines) or not lines[i].strip().startswith(prefix):
            raise MotionFormatError(path, f"line {i + 1}", f"expected '{prefix}'")
        i += 1
        return lines[i - 1].split(":", 1)[1].strip()

    try:
        n_frames = int(header("Frames:"))
        frame_time = float(header("Frame Time:"))
    except ValueError as e:
        raise MotionFormatError(path, f"line {i}", f"bad frame header: {e}") from None
    if frame_time <= 0:
        raise MotionFormatError(path, f"line {i}", f"Frame Time must be positive, got {frame_time}")
    n_channels = sum(len(j.channels) for j in joints)
    data = np.empty((n_frames, n_channels))
    rows = [ln for ln in lines[i:] if ln.strip()]
    if len(rows) < n_frames:
        raise MotionFormatError(path, "MOTION", f"header says {n_frames} frames, file has {len(rows)} (truncated?)")
    for f in range(n_frames):
        vals = rows[f].split()
        if len(vals) != n_channels:
            raise MotionFormatError(
                path, f"line {i + f + 1}", f"frame {f} has {len(vals)} values, the hierarchy has {n_channels} channels"
            )
        try:
            data[f] = [float(v) for v in vals]
        except ValueError:
            raise MotionFormatError(path, f"line {i + f + 1}", "frame values are not all numbers") from None
        if not np.isfinite(data[f]).all():  # float() reads 'nan' and 'inf' without complaint
            bad = vals[int(np.flatnonzero(~np.isfinite(data[f]))[0])]
            raise MotionFormatError(path, f"line {i + f + 1}", f"frame {f} has a non-finite value ({bad})")

    T = n_frames
    rot = np.empty((T, len(joints), 3, 3))
    pos = np.empty((T, len(joints), 3))
    for k, j in enumerate(joints):
        ch = data[:, j.channel_start : j.channel_start + len(j.channels)]
        rnames = [c for c in j.channels if c in _ROT]
        local_r = (
            euler_matrix(ch[:, [j.channels.index(c) for c in rnames]], "".join(_ROT[c] for c in rnames))
            if rnames
            else np.broadcast_to(np.eye(3), (T, 3, 3))
        )
        local_t = np.broadcast_to(j.offset, (T, 3)).copy()
        for c in j.channels:
            if c in _POS:
                local_t[:, _POS[c]] = ch[:, j.channels.index(c)] + (0.0 if j.parent < 0 else j.offset[_POS[c]])
        if j.parent < 0:
            rot[:, k], pos[:, k] = local_r, local_t
        else:
            rot[:, k] = rot[:, j.parent] @ local_r
            pos[:, k] = pos[:, j.parent] + np.einsum("tij,tj->ti", rot[:, j.parent], local_t)
    conv = up_axis_matrix(up, forward)
    world = np.einsum("ij,tkj->tki", conv, pos) * unit_scale
    return SkeletonMotion(
        joint_names=[j.name for j in joints],
        positions=world,
        fps=1.0 / frame_time,
        source=str(path),
        description=description,
        meta={"format": "bvh", "frames": T},
    )
