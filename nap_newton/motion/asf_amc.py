"""Acclaim ASF (skeleton) + AMC (motion) reader, as the CMU database ships them.

In the result, ``root`` is the root position and every other name is the END point of that bone (where its
children attach): ``lfemur`` is the knee. Bone rotations follow the Acclaim convention
G_b = G_parent C_b M_b C_b^T with C_b the bone's ``axis`` frame and M_b its AMC rotation, both composed
Rz Ry Rx for axis order XYZ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nap_newton.motion.skeleton import MotionFormatError, SkeletonMotion, euler_matrix, up_axis_matrix

_DOF = ("rx", "ry", "rz", "tx", "ty", "tz", "l")


@dataclass
class _Bone:
    name: str
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis_order: str = "XYZ"
    dof: list[str] = field(default_factory=list)
    parent: str = ""


@dataclass
class AsfSkeleton:
    path: str
    length_to_m: float
    degrees: bool
    root_order: list[str]
    root_axis_order: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, _Bone]
    order: list[str]  # bones, parents first


def _floats(tok: list[str], path: Path, lineno: int, n: int, what: str) -> np.ndarray:
    try:
        vals = [float(v) for v in tok[:n]]
    except ValueError:
        raise MotionFormatError(path, f"line {lineno}", f"{what}: expected {n} numbers, got {' '.join(tok)}") from None
    if len(vals) != n:
        raise MotionFormatError(path, f"line {lineno}", f"{what}: expected {n} numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):  # float() reads 'nan' and 'inf' without complaint
        raise MotionFormatError(path, f"line {lineno}", f"{what}: not a finite number in {' '.join(tok[:n])}")
    return np.array(vals)


def _rot(angles: np.ndarray, order: str) -> np.ndarray:
    """Acclaim composition: for order 'XYZ', R = Rz @ Ry @ Rx; ``angles`` are given in x, y, z slots."""
    idx = ["XYZ".index(a) for a in reversed(order.upper())]
    return euler_matrix(angles[..., idx], "".join(reversed(order.upper())))


def _bone_field(cur: _Bone, tok: list[str], path: Path, n: int, in_limits: bool) -> bool:
    """One line of a bone block into ``cur``; returns whether the lines that follow are the block's limits."""
    key = tok[0]
    if key == "name":
        cur.name = tok[1]
    elif key == "direction":
        cur.direction = _floats(tok[1:], path, n, 3, "direction")
    elif key == "length":
        cur.length = float(_floats(tok[1:], path, n, 1, "length")[0])
    elif key == "axis":
        cur.axis = _floats(tok[1:4], path, n, 3, "axis")
        cur.axis_order = tok[4] if len(tok) > 4 else "XYZ"
    elif key == "dof":
        bad = [d for d in tok[1:] if d.lower() not in _DOF]
        if bad:
            raise MotionFormatError(path, f"line {n}", f"unknown dof {bad} (valid: {', '.join(_DOF)})")
        cur.dof = [d.lower() for d in tok[1:]]
    elif key == "limits":
        return True
    elif key != "id" and not in_limits:
        raise MotionFormatError(path, f"line {n}", f"unknown bone field '{key}'")
    return in_limits


def _depth_first(bones: dict[str, _Bone], children: dict[str, list[str]], path: Path) -> list[str]:
    """The bones in depth-first order from the root, each given its parent; every bone must be reachable."""
    order: list[str] = []
    stack = [("root", c) for c in reversed(children.get("root", []))]
    while stack:
        parent, b = stack.pop()
        if b not in bones:
            raise MotionFormatError(path, ":hierarchy", f"bone '{b}' (child of '{parent}') has no bonedata")
        bones[b].parent = parent
        order.append(b)
        stack.extend((b, c) for c in reversed(children.get(b, [])))
    missing = sorted(set(bones) - set(order))
    if missing:
        raise MotionFormatError(path, ":hierarchy", f"bones not reachable from root: {', '.join(missing)}")
    return order


def load_asf(path: str | Path) -> AsfSkeleton:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no ASF file at {path}")
    lines = path.read_text(errors="replace").splitlines()
    section = ""
    length_unit, degrees = 1.0, True
    root_order, root_axis, root_pos, root_ori = ["TX", "TY", "TZ", "RX", "RY", "RZ"], "XYZ", np.zeros(3), np.zeros(3)
    bones: dict[str, _Bone] = {}
    cur: _Bone | None = None
    children: dict[str, list[str]] = {}
    in_limits = False
    for n, raw in enumerate(lines, start=1):
        tok = raw.split()
        if not tok or tok[0].startswith("#"):
            continue
        if tok[0].startswith(":"):
            section = tok[0][1:]
            in_limits = False
            continue
        key = tok[0]
        if section == "units":
            if key == "length":
                length_unit = float(_floats(tok[1:], path, n, 1, "units length")[0])
            elif key == "angle":
                degrees = tok[1].lower().startswith("deg")
        elif section == "root":
            if key == "order":
                root_order = [t.upper() for t in tok[1:]]
            elif key == "axis":
                root_axis = tok[1]
            elif key == "position":
                root_pos = _floats(tok[1:], path, n, 3, "root position")
            elif key == "orientation":
                root_ori = _floats(tok[1:], path, n, 3, "root orientation")
        elif section == "bonedata":
            if key == "begin":
                cur = _Bone(name="")
            elif key == "end":
                if cur is None or not cur.name:
                    raise MotionFormatError(path, f"line {n}", "bone block without a name")
                bones[cur.name] = cur
                cur = None
            elif cur is None:
                raise MotionFormatError(path, f"line {n}", f"'{key}' outside a begin/end bone block")
            else:
                in_limits = _bone_field(cur, tok, path, n, in_limits)
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            children.setdefault(key, []).extend(tok[1:])
    if not bones:
        raise MotionFormatError(path, ":bonedata", "no bones")
    order = _depth_first(bones, children, path)
    return AsfSkeleton(
        str(path), 0.0254 / length_unit, degrees, root_order, root_axis, root_pos, root_ori, bones, order
    )


def load_amc(
    amc_path: str | Path,
    skeleton: AsfSkeleton | str | Path,
    up: str = "+y",
    forward: str = "+z",
    fps: float = 120.0,
    description: str = "",
) -> SkeletonMotion:
    """Read an AMC take with its ASF skeleton (a loaded one or a path). CMU takes are 120 fps, Y up, facing +z."""
    amc_path = Path(amc_path)
    asf = skeleton if isinstance(skeleton, AsfSkeleton) else load_asf(skeleton)
    if not amc_path.is_file():
        raise FileNotFoundError(f"no AMC file at {amc_path}")
    frames: list[dict[str, np.ndarray]] = []
    expect = {"root": len(asf.root_order), **{b: len(asf.bones[b].dof) for b in asf.bones}}
    for n, raw in enumerate(amc_path.read_text(errors="replace").splitlines(), start=1):
        tok = raw.split()
        if not tok or tok[0].startswith(("#", ":")):
            continue
        if len(tok) == 1 and tok[0].isdigit():
            frames.append({})
            continue
        if not frames:
            raise MotionFormatError(amc_path, f"line {n}", "bone values before the first frame number")
        name = tok[0]
        if name not in expect:
            raise MotionFormatError(amc_path, f"line {n}", f"bone '{name}' is not in the skeleton {asf.path}")
        if len(tok) - 1 != expect[name]:
            raise MotionFormatError(
                amc_path, f"line {n}", f"bone '{name}' has {len(tok) - 1} values, its dof lists {expect[name]}"
            )
        frames[-1][name] = _floats(tok[1:], amc_path, n, expect[name], name)
    if not frames:
        raise MotionFormatError(amc_path, "frames", "no frames")
    for k, fr in enumerate(frames):
        if len(fr) < len(frames[0]) or "root" not in fr:
            missing = sorted(set(frames[0]) - set(fr)) or ["root"]
            raise MotionFormatError(
                amc_path,
                f"frame {k + 1}",
                f"incomplete (truncated?): no values for {', '.join(missing[:6])}{' ...' if len(missing) > 6 else ''}",
            )
    T = len(frames)
    deg = 1.0 if asf.degrees else 180.0 / np.pi

    root = np.stack([f["root"] for f in frames])
    root_t = np.zeros((T, 3))
    root_r = np.zeros((T, 3))
    for i, ch in enumerate(asf.root_order):
        (root_t if ch.startswith("T") else root_r)[:, "XYZ".index(ch[1])] = root[:, i] * (
            1.0 if ch.startswith("T") else deg
        )
    c_root = _rot(asf.root_orientation * deg, asf.root_axis_order)
    g: dict[str, np.ndarray] = {"root": c_root @ _rot(root_r, asf.root_axis_order) @ c_root.T}
    p: dict[str, np.ndarray] = {"root": root_t + asf.root_position}
    for b in asf.order:
        bone = asf.bones[b]
        ang = np.zeros((T, 3))
        for i, d in enumerate(bone.dof):
            if d.startswith("r"):
                ang[:, "xyz".index(d[1])] = np.array([f.get(b, np.zeros(len(bone.dof)))[i] for f in frames]) * deg
        c = _rot(bone.axis * deg, bone.axis_order)
        g[b] = g[bone.parent] @ c @ _rot(ang, bone.axis_order) @ c.T
        p[b] = p[bone.parent] + bone.length * np.einsum("tij,j->ti", g[b], bone.direction)
    names = ["root", *asf.order]
    pos = np.stack([p[k] for k in names], axis=1)
    conv = up_axis_matrix(up, forward)
    world = np.einsum("ij,tkj->tki", conv, pos) * asf.length_to_m
    return SkeletonMotion(
        names, world, fps, str(amc_path), description, meta={"format": "asf/amc", "frames": T, "skeleton": asf.path}
    )
