"""Retargeting onto the humanoid: source motion -> root trajectory + 23 joint rotations at 30 fps.

Skeleton sources (ASF/AMC, BVH) are retargeted from joint *positions*: each humanoid body gets a frame from
two bone vectors (a primary one it points along, a secondary one that fixes its twist), built the same way
on the humanoid's own zero pose (a T-pose, arms out) and on the source in every frame; the body's world
rotation maps the first onto the second. This aligns rest poses implicitly, so a rig whose zero pose is not a
T-pose (the Character-Creator rig) works like one that is, and it never reads a rig's local axes.
AMASS (SMPL) shares the humanoid's skeleton, so its joint rotations map directly.

The output uses the humanoid's bone lengths: the root path is scaled by the leg-length ratio and the clip is
lowered or raised so that its lowest foot point over the clip touches the ground.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import yaml

from nap_newton.geometry.rotations import (
    euler_xyz_to_quat,
    quat_angle,
    quat_conj,
    quat_mul,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
)
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import humanoid_fk, lowest_points
from nap_newton.motion.contacts import (
    ground_on_contacts,
    lift_swing_feet,
    no_new_penetration,
    plant_feet,
    source_contacts,
)
from nap_newton.motion.signal import gaussian_smooth, longest_run, window_min
from nap_newton.motion.skeleton import MotionFormatError, SkeletonMotion

BONE_MAP_DIR = Path(__file__).parent / "bone_maps"
END_POINTS = ("L_Toe_end", "R_Toe_end", "L_Hand_end", "R_Hand_end", "Head_end")
KEYPOINTS = (*spec.BODY_NAMES, *END_POINTS)
FOOT_IDS = [spec.BODY_NAMES.index(n) for n in spec.FOOT_BODIES]


@dataclass
class BoneMap:
    """Which source joint stands for each humanoid keypoint, plus the file's axes and unit."""

    name: str
    joints: dict[str, str]
    up: str = "+y"
    forward: str = "+z"
    unit_scale: float = 1.0  # BVH length unit -> metres (ASF files carry their own unit)

    @staticmethod
    def load(name_or_path: str | Path) -> BoneMap:
        p = Path(name_or_path)
        if not p.suffix:
            p = BONE_MAP_DIR / f"{name_or_path}.yaml"
        if not p.is_file():
            known = ", ".join(sorted(f.stem for f in BONE_MAP_DIR.glob("*.yaml")))
            raise FileNotFoundError(f"no bone map '{name_or_path}' (shipped maps: {known})")
        data = yaml.safe_load(p.read_text())
        valid = {"name", "joints", "up", "forward", "unit_scale"}
        bad = sorted(set(data) - valid)
        if bad:
            raise MotionFormatError(p, "bone map", f"unknown key(s) {bad}; valid: {sorted(valid)}")
        unknown = sorted(set(data.get("joints", {})) - set(KEYPOINTS))
        if unknown:
            raise MotionFormatError(p, "joints", f"not humanoid keypoints: {unknown}; valid: {', '.join(KEYPOINTS)}")
        missing = [n for n in spec.BODY_NAMES if n not in data.get("joints", {})]
        if missing:
            raise MotionFormatError(p, "joints", f"every humanoid body needs a source joint; missing: {missing}")
        return BoneMap(**{**data, "name": data.get("name", p.stem)})


@dataclass
class HumanoidClip:
    """A motion in humanoid terms. Rotations are xyzw quaternions; ``local_rot`` is parent-relative."""

    root_pos: np.ndarray  # (T, 3)
    root_rot: np.ndarray  # (T, 4)
    local_rot: np.ndarray  # (T, 23, 4)
    fps: float
    source: str
    description: str = ""
    mirrored: bool = False
    airborne_s: float = 0.0  # longest time with every foot above 0.3 m, measured before per-window grounding
    # (T, 2) bool, left and right foot standing, detected in the source (motion/contacts.py); None: not known
    contacts: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return len(self.root_pos)

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    def dof_pos(self) -> np.ndarray:
        return euler_xyz_sequence(self.local_rot).reshape(self.num_frames, spec.NUM_DOFS)


# ----- rotation helpers (numpy) -----
def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) xyzw, robust (Shepperd)."""
    m = np.asarray(m, dtype=np.float64)
    t = np.trace(m, axis1=-2, axis2=-1)
    q = np.empty((*m.shape[:-2], 4))
    cases = np.stack((t, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]), -1).argmax(-1)
    for c in range(4):
        sel = cases == c
        if not sel.any():
            continue
        r = m[sel]
        if c == 0:
            s = np.sqrt(1.0 + r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]) * 2
            q[sel] = np.stack(
                ((r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s),
                -1,
            )
        else:
            i = c - 1
            j, k = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k]) * 2
            v = np.empty((len(r), 4))
            v[:, i] = 0.25 * s
            v[:, j] = (r[:, j, i] + r[:, i, j]) / s
            v[:, k] = (r[:, k, i] + r[:, i, k]) / s
            v[:, 3] = (r[:, k, j] - r[:, j, k]) / s
            q[sel] = v
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_euler_xyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) -> (..., 3) angles (a, b, c) with R = Rx(a) Ry(b) Rz(c), the D6 joint's hinge order.

    Every rotation has two such triples, (a, b, c) and (a + pi, pi - b, c + pi); the one with the smaller
    total |angle| is returned, so a knee bent past 90 degrees reads as a large Y angle, not as X and Z flips."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    r02 = 2 * (x * z + w * y)
    r01 = 2 * (x * y - w * z)
    r00 = 1 - 2 * (y * y + z * z)
    r12 = 2 * (y * z - w * x)
    r22 = 1 - 2 * (x * x + y * y)
    one = np.stack((np.arctan2(-r12, r22), np.arcsin(np.clip(r02, -1.0, 1.0)), np.arctan2(-r01, r00)), -1)
    other = _other_branch(one)
    pick = np.abs(other).sum(-1, keepdims=True) < np.abs(one).sum(-1, keepdims=True)
    return np.where(pick, other, one)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _other_branch(one: np.ndarray) -> np.ndarray:
    """The second X-Y-Z triple of the same rotation: (a + pi, pi - b, c + pi), wrapped."""
    other = one + np.array([np.pi, 0.0, np.pi])
    other[..., 1] = np.pi - one[..., 1]
    return _wrap(other)


def euler_xyz_sequence(q: np.ndarray, lock: float = 0.2, tol: float = 0.01, rest: float = 0.05) -> np.ndarray:
    """Hinge angles (T, ..., 3) in [-pi, pi] for a time series of rotations (T, ..., 4), as continuous as the
    X-Y-Z chain allows.

    The simulator's hinges stop at +-180 degrees, so a hinge may not be unwrapped past it; instead, per joint,
    the sequence of decomposition branches ((a, b, c) or (a + pi, pi - b, c + pi), both wrapped) with the least
    total hinge travel is chosen over the whole clip (a Viterbi pass: a greedy per-frame choice can walk into a
    branch that must later cross +-pi). Near gimbal lock (|cos Y| < ``lock``: a knee or hip flexed about 90
    degrees) X and Z are ill-conditioned: a turn of the joint by a hundredth of a radian swings them by a radian,
    and both continuations after the lock cost about the same travel, so on travel alone a knee flexing through
    90 degrees often came out on the far branch (X and Z near +-pi) and stayed there (17.7% of the CMU library's
    frames had a knee so). Two terms fix that: every frame's triple also costs ``rest`` per radian of total
    |angle| (a slight pull toward the zero pose, so a path does not stay on the far branch), and a third candidate
    near lock moves X from the previous frame's value toward the exact one only as far as it must for the triple
    (Y, Z solved for that X) to reproduce the rotation within ``tol`` radians (1 cm at most at the feet), which
    smooths the swing through the lock. Every returned triple reproduces its rotation: within ``tol`` near lock,
    exactly elsewhere; the jumps that remain (a hinge that must pass +-pi) are what the quality report counts."""
    q = np.asarray(q, dtype=np.float64)
    m = quat_to_matrix(torch.from_numpy(q)).numpy()
    one = quat_to_euler_xyz(q)
    other = _other_branch(one)
    t_len = len(q)
    # states per frame: the two branches and the held-X triple (inf cost where it does not apply)
    cands = np.empty((t_len, 3, *q.shape[1:-1], 3))
    cands[:, 0], cands[:, 1], cands[:, 2] = one, other, one
    usable = np.ones((t_len, 3, *q.shape[1:-1]), bool)
    usable[:, 2] = False
    # the pull toward the zero pose from the first frame on (and a tiny one of its own that decides ties when
    # ``rest`` is 0 and the clip never moves)
    cost = (rest + 1e-9) * np.abs(cands[0]).sum(-1)
    cost[2] = np.inf
    back = np.zeros((t_len, 3, *q.shape[1:-1]), np.int64)
    for t in range(1, t_len):
        near = np.abs(np.cos(one[t][..., 1])) < lock
        if near.any():
            best = np.take_along_axis(cands[t - 1], cost.argmin(0)[None, ..., None], 0)[0][near]
            closer = np.abs(_wrap(one[t][near] - best)).sum(-1) <= np.abs(_wrap(other[t][near] - best)).sum(-1)
            exact = np.where(closer[..., None], one[t][near], other[t][near])
            cands[t, 2][near] = _held_x(best, exact, m[t][near], tol)
            usable[t, 2] = near
        step = np.abs(cands[t][None] - cands[t - 1][:, None]).sum(-1)  # (from, to, ...)
        total = cost[:, None] + step + rest * np.abs(cands[t]).sum(-1)[None]
        back[t] = total.argmin(0)
        cost = np.where(usable[t], total.min(0), np.inf)
    state = cost.argmin(0)
    out = np.empty((t_len, *q.shape[1:-1], 3))
    for t in range(t_len - 1, -1, -1):
        out[t] = np.take_along_axis(cands[t], state[None, ..., None], 0)[0]
        state = np.take_along_axis(back[t], state[None], 0)[0]
    return out


def _held_x(prev: np.ndarray, exact: np.ndarray, r: np.ndarray, tol: float, steps: int = 16) -> np.ndarray:
    """Triples (n, 3) for rotations ``r`` (n, 3, 3): X moved from ``prev``'s toward ``exact``'s (an exact triple
    of ``r``) in ``steps`` even steps, the first within ``tol`` radians of ``r``; Y and Z solved from
    R' = Rx(a)^T R ~ Ry(b) Rz(c) (b from R'02, R'22; c from R'10, R'11). At X = exact's the triple is exact."""
    s = np.linspace(0.0, 1.0, steps + 1)  # (S,), the last one exact
    a = _wrap(prev[:, None, 0] + s * _wrap(exact[:, 0] - prev[:, 0])[:, None])  # (n, S)
    ca, sa = np.cos(a)[..., None], np.sin(a)[..., None]
    r1 = ca * r[:, None, 1, :] + sa * r[:, None, 2, :]
    r2 = -sa * r[:, None, 1, :] + ca * r[:, None, 2, :]
    trip = np.stack((a, np.arctan2(np.broadcast_to(r[:, None, 0, 2], a.shape), r2[..., 2]),
                     np.arctan2(r1[..., 0], r1[..., 1])), -1)  # fmt: skip
    trip[:, -1] = exact
    back = quat_to_matrix(euler_xyz_to_quat(torch.from_numpy(trip))).numpy()
    cos = np.clip((np.einsum("nsij,nij->ns", back, r) - 1) / 2, -1.0, 1.0)
    ok = np.arccos(cos) <= tol
    ok[:, -1] = True
    return trip[np.arange(len(trip)), ok.argmax(1)]


# ----- humanoid keypoints in the zero pose -----
_END_BODY = {
    "L_Toe_end": "L_Toe",
    "R_Toe_end": "R_Toe",
    "L_Hand_end": "L_Hand",
    "R_Hand_end": "R_Hand",
    "Head_end": "Head",
}


def _end_offsets() -> np.ndarray:
    """(5, 3) end points in their body's frame: toe tips, hand tips, head top (from the geoms)."""

    def tip(body: str, axis: int, sign: float) -> np.ndarray:
        g = spec.BODIES[spec.BODY_NAMES.index(body)].geom
        p = np.array(g.center, dtype=np.float64)
        p[axis] += sign * g.half[axis]
        return p

    return np.stack(
        [tip("L_Toe", 0, 1), tip("R_Toe", 0, 1), tip("L_Hand", 1, 1), tip("R_Hand", 1, -1), tip("Head", 2, 1)]
    )


def pose_keypoints(root_pos: torch.Tensor, root_rot: torch.Tensor, dof_pos: torch.Tensor) -> torch.Tensor:
    """(..., 29, 3) world positions of the 24 joints and the five end points for a humanoid pose."""
    pos, rot = humanoid_fk(root_pos, root_rot, dof_pos)
    idx = [spec.BODY_NAMES.index(b) for b in _END_BODY.values()]
    base = pos[..., idx, :]
    ends = base + quat_rotate(rot[..., idx, :], torch.as_tensor(_end_offsets()).to(pos).expand_as(base))
    return torch.cat((pos, ends), dim=-2)


def humanoid_keypoints() -> np.ndarray:
    """(29, 3) zero-pose keypoints (see ``pose_keypoints``)."""
    d = torch.float64
    return pose_keypoints(
        torch.zeros(3, dtype=d), torch.tensor([0.0, 0, 0, 1], dtype=d), torch.zeros(spec.NUM_DOFS, dtype=d)
    ).numpy()


# How each body's frame is built from keypoints. ("vec", primary, secondary, fallback): the body points along
# the primary vector and the secondary fixes its twist; where the secondary is nearly parallel to the primary,
# the fallback direction ("pelvis_fwd", "chest_fwd" or a keypoint pair) is blended in. Thighs and upper arms
# take their twist from the bend of the knee or elbow below them (falling back to the foot or the chest).
# ("hinge", primary, parent): the body
# points along the primary vector and keeps its parent's third axis, so knees, elbows and wrists bend as hinges.
_Frame = tuple  # ("vec", (a, b), (c, d), fallback) | ("hinge", (a, b), parent)
_FRAMES: dict[str, _Frame] = {
    "Pelvis": ("vec", ("R_Hip", "L_Hip"), ("Pelvis", "Torso"), "pelvis_fwd"),
    "Torso": ("vec", ("Torso", "Spine"), "chest_left", "pelvis_fwd"),
    "Spine": ("vec", ("Spine", "Chest"), "chest_left", "pelvis_fwd"),
    "Chest": ("vec", ("Chest", "Neck"), "chest_left", "pelvis_fwd"),
    "Neck": ("vec", ("Neck", "Head"), "chest_left", "chest_fwd"),
    "Head": ("vec", ("Head", "Head_end"), "chest_left", "chest_fwd"),
}
for _s in ("L", "R"):
    _FRAMES.update(
        {
            f"{_s}_Hip": (
                "vec",
                (f"{_s}_Hip", f"{_s}_Knee"),
                (f"{_s}_Knee", f"{_s}_Ankle"),
                (f"{_s}_Toe", f"{_s}_Ankle"),
            ),
            f"{_s}_Knee": ("hinge", (f"{_s}_Knee", f"{_s}_Ankle"), f"{_s}_Hip"),
            f"{_s}_Ankle": ("vec", (f"{_s}_Ankle", f"{_s}_Toe"), (f"{_s}_Ankle", f"{_s}_Knee"), "pelvis_fwd"),
            f"{_s}_Toe": ("vec", (f"{_s}_Toe", f"{_s}_Toe_end"), (f"{_s}_Ankle", f"{_s}_Knee"), "pelvis_fwd"),
            f"{_s}_Thorax": ("vec", (f"{_s}_Thorax", f"{_s}_Shoulder"), ("Chest", "Neck"), "chest_fwd"),
            f"{_s}_Shoulder": ("vec", (f"{_s}_Shoulder", f"{_s}_Elbow"), (f"{_s}_Elbow", f"{_s}_Wrist"), "chest_fwd"),
            f"{_s}_Elbow": ("hinge", (f"{_s}_Elbow", f"{_s}_Wrist"), f"{_s}_Shoulder"),
            f"{_s}_Wrist": ("hinge", (f"{_s}_Wrist", f"{_s}_Hand"), f"{_s}_Elbow"),
            f"{_s}_Hand": ("hinge", (f"{_s}_Hand", f"{_s}_Hand_end"), f"{_s}_Wrist"),
        }
    )
# End points a source may lack: fall back to the parent bone's direction.
_END_FALLBACK = {
    "L_Toe_end": ("L_Ankle", "L_Toe"),
    "R_Toe_end": ("R_Ankle", "R_Toe"),
    "L_Hand_end": ("L_Wrist", "L_Hand"),
    "R_Hand_end": ("R_Wrist", "R_Hand"),
    "Head_end": ("Neck", "Head"),
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True).clip(min=1e-9)


def _perp(v: np.ndarray, e: np.ndarray) -> np.ndarray:
    return v - (v * e).sum(-1, keepdims=True) * e


# In the humanoid's own zero pose, limbs are almost straight, so the bend direction that fixes thigh and
# upper-arm twist is given exactly: knees flex backward about Y, elbows forward about Z (the spec's limits).
_REST_SECONDARY = {
    "L_Hip": (-1.0, 0.0, 0.0),
    "R_Hip": (-1.0, 0.0, 0.0),
    "L_Shoulder": (1.0, 0.0, 0.0),
    "R_Shoulder": (1.0, 0.0, 0.0),
}


def _frames(points: dict[str, np.ndarray], rest: bool = False) -> np.ndarray:
    """Per-body orthonormal frames (..., 24, 3, 3), columns (e1, e2, e3), from keypoint positions (..., 3).
    ``rest`` marks the humanoid's zero pose (``_REST_SECONDARY`` applies)."""

    def vec(a: str, b: str) -> np.ndarray:
        if b in _END_FALLBACK and b not in points:
            a, b = _END_FALLBACK[b]
        return points[b] - points[a]

    up_p = _unit(vec("Pelvis", "Torso"))
    # The chest's left axis: the clavicle roots, rigid on the chest, where the source has two (a rig like
    # CMU's ASF starts both clavicles at one point: then the shoulder line).
    thorax = vec("R_Thorax", "L_Thorax")
    chest_left = thorax if np.linalg.norm(thorax, axis=-1).mean() > 0.02 else vec("R_Shoulder", "L_Shoulder")
    fallback = {
        "pelvis_fwd": _unit(np.cross(vec("R_Hip", "L_Hip"), up_p)),
        "chest_fwd": _unit(np.cross(chest_left, vec("Chest", "Neck"))),
    }
    out: dict[str, np.ndarray] = {}
    for name in spec.BODY_NAMES:  # parents first
        kind, (pa, pb), *rest_args = _FRAMES[name]
        e1 = _unit(vec(pa, pb))
        if kind == "hinge":
            e3 = _unit(_perp(out[rest_args[0]][..., 2], e1))
            out[name] = np.stack((e1, np.cross(e3, e1), e3), axis=-1)
            continue
        sec, fb = rest_args
        if rest and name in _REST_SECONDARY:
            e2 = _unit(_perp(np.array(_REST_SECONDARY[name]), e1))
            out[name] = np.stack((e1, e2, np.cross(e1, e2)), axis=-1)
            continue
        vp = _perp(_unit(chest_left if sec == "chest_left" else vec(*sec)), e1)
        weak = np.clip(0.3 - np.linalg.norm(vp, axis=-1, keepdims=True), 0.0, None) / 0.3
        fdir = _unit(vec(*fb)) if isinstance(fb, tuple) else fallback[fb]
        e2 = _unit(vp + weak * _perp(fdir, e1))
        out[name] = np.stack((e1, e2, np.cross(e1, e2)), axis=-1)
    return np.stack([out[n] for n in spec.BODY_NAMES], axis=-3)


def _leg_length(points: dict[str, np.ndarray]) -> float:
    total = 0.0
    for s in ("L", "R"):
        total += np.linalg.norm(points[f"{s}_Knee"] - points[f"{s}_Hip"], axis=-1).mean()
        total += np.linalg.norm(points[f"{s}_Ankle"] - points[f"{s}_Knee"], axis=-1).mean()
    return float(total / 2)


def retarget_skeleton(motion: SkeletonMotion, bone_map: BoneMap) -> HumanoidClip:
    """Skeleton positions -> humanoid clip at the source frame rate (not yet resampled or grounded)."""
    missing = [v for v in bone_map.joints.values() if v not in motion.joint_names]
    if missing:  # every joint at once: a rig of another naming lacks many, and one a run would take many runs
        names = motion.joint_names
        raise MotionFormatError(
            motion.source,
            f"bone map '{bone_map.name}'",
            f"{len(missing)} of its joints are not in the skeleton: {', '.join(missing)} (the skeleton's "
            f"{len(names)} joints: {', '.join(names[:16])}{', ...' if len(names) > 16 else ''}); write a bone "
            "map for this rig (docs/data.md) and pass it with --bone-map",
        )
    src = {k: motion.positions[:, motion.index(v)] for k, v in bone_map.joints.items()}
    rest_kp = humanoid_keypoints()
    rest = {k: rest_kp[i] for i, k in enumerate(KEYPOINTS) if k in src or k in spec.BODY_NAMES}
    f_src = _frames(src)  # (T, 24, 3, 3)
    f_rest = _frames(rest, rest=True)  # (24, 3, 3)
    glob = f_src @ np.swapaxes(f_rest, -1, -2)  # world rotation of every body
    gq = matrix_to_quat(glob)
    parents = np.array(spec.PARENTS[1:])
    local = quat_mul(quat_conj(torch.from_numpy(gq[:, parents])), torch.from_numpy(gq[:, 1:])).numpy()
    scale = _leg_length(rest) / _leg_length(src)
    root = src["Pelvis"] * scale
    contacts = np.stack(
        [source_contacts(src[f"{s}_Ankle"] * scale, src[f"{s}_Toe"] * scale, motion.fps) for s in ("L", "R")], 1
    )
    return HumanoidClip(root, gq[:, 0], local, motion.fps, motion.source, motion.description, contacts=contacts)


# SMPL rest frame (x left, y up, z forward) -> humanoid frame (x forward, y left, z up).
SMPL_TO_HUMANOID = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def from_smpl(poses: np.ndarray, trans: np.ndarray, fps: float, source: str, description: str = "") -> HumanoidClip:
    """SMPL/SMPL-H axis-angle body poses (T, >= 66) in AMASS's Z-up world -> humanoid clip.

    Joint 0 is the global orientation; SMPL joints 22/23 (hands) come from ``poses`` when it has 72 numbers
    (SMPL), and are zero for SMPL-H/X, whose hands are finger chains. ``trans`` is taken as the pelvis
    position (it differs from it by the SMPL template's constant pelvis offset, which grounding absorbs
    vertically)."""
    T = len(poses)
    aa = np.zeros((T, 24, 3))
    n = 24 if poses.shape[1] == 72 else 22
    aa[:, :n] = poses[:, : 3 * n].reshape(T, n, 3)
    rotvec = torch.from_numpy(aa)
    angle = rotvec.norm(dim=-1, keepdim=True)
    axis = rotvec / angle.clamp_min(1e-12)
    q = torch.cat((axis * torch.sin(angle / 2), torch.cos(angle / 2)), -1).numpy()  # SMPL order, SMPL frame
    c = matrix_to_quat(SMPL_TO_HUMANOID)
    c_t = torch.from_numpy(np.broadcast_to(c, q.shape).copy())
    qt = torch.from_numpy(q)
    local = quat_mul(quat_mul(c_t, qt), quat_conj(c_t)).numpy()  # conjugated into the humanoid frame
    root = quat_mul(qt[:, 0], quat_conj(c_t[:, 0])).numpy()  # Q = R_root C^T
    dfs = local[:, list(spec.SMPL_TO_DFS)]
    return HumanoidClip(np.asarray(trans, dtype=np.float64), root, dfs[:, 1:], fps, source, description)


def despike(clip: HumanoidClip, max_step_rad: float = 1.5, max_s: float = 0.5) -> HumanoidClip:
    """Repair single joints' rotation glitches. No joint turns more than ``max_step_rad`` in one frame (1.5 rad
    at the library's 30 fps is 45 rad/s): such a jump is a marker swap or a bone frame built across its
    singularity (the CMU takes flip a toe, a hand or a wrist by ~pi for a few frames). Where the joint comes
    back within ``max_s`` to within half that of where it jumped from, the frames between are slerped from the
    frame before the jump to the first frame back. A jump that does not come back is a glitch the clip starts
    or ends in when it lies within ``max_s`` of the clip's end (the frames after it take the rotation before
    it) or of its start (the frames before it take the rotation after it); elsewhere it is left as it is
    (nothing says which side is right). Run at the library's frame rate: at a source's 120 fps a flip spread
    over a few frames steps less than the threshold in each."""
    q = quat_normalize(torch.from_numpy(clip.local_rot))
    n = len(q)
    step = quat_angle(q[1:], q[:-1]).numpy()  # (T - 1, J): from frame t to t + 1
    longest = max(1, round(max_s * clip.fps))
    out = clip.local_rot.copy()
    for j in np.nonzero((step > max_step_rad).any(0))[0]:
        settled = 0  # frames before this are repaired
        for a in np.nonzero(step[:, j] > max_step_rad)[0]:  # the joint jumps from frame a to a + 1
            if a < settled:
                continue
            near = (quat_angle(q[a, j], q[a + 2 : min(n, a + 2 + longest), j]) < max_step_rad / 2).numpy()
            if near.any():
                c = a + 2 + int(np.argmax(near))  # the first frame back
                w = torch.arange(1, c - a, dtype=torch.float64)[:, None] / (c - a)
                out[a + 1 : c, j] = quat_slerp(q[a, j], q[c, j], w).numpy()
                settled = c
            elif n - 1 - a <= longest:
                out[a + 1 :, j] = q[a, j].numpy()
                settled = n
            elif a + 1 <= longest:
                out[: a + 1, j] = q[a + 1, j].numpy()
    return clip if np.array_equal(out, clip.local_rot) else replace(clip, local_rot=out)


def resample(clip: HumanoidClip, fps: float = 30.0) -> HumanoidClip:
    """Resample to ``fps``: linear for the root position, slerp for every rotation."""
    if clip.num_frames < 2:
        raise MotionFormatError(clip.source, "frames", f"need at least 2 frames, got {clip.num_frames}")
    n_out = int(np.floor(clip.duration * fps + 1e-6)) + 1
    t = np.arange(n_out) / fps * clip.fps
    i0 = np.clip(np.floor(t).astype(int), 0, clip.num_frames - 2)
    a = (t - i0)[:, None]
    pos = (1 - a) * clip.root_pos[i0] + a * clip.root_pos[i0 + 1]

    def slerp(q: np.ndarray, w: np.ndarray) -> np.ndarray:
        q = torch.from_numpy(q)
        return quat_slerp(q[i0], q[i0 + 1], torch.from_numpy(w)).numpy()

    root = slerp(clip.root_rot, a)
    local = slerp(clip.local_rot, a[:, :, None])
    contacts = (
        None if clip.contacts is None else clip.contacts[np.clip(np.round(t).astype(int), 0, clip.num_frames - 1)]
    )
    return replace(clip, root_pos=pos, root_rot=root, local_rot=local, fps=fps, contacts=contacts)


def foot_heights(clip: HumanoidClip) -> np.ndarray:
    """(T,) lowest point of any foot geom per frame."""
    pos, rot = clip_fk(clip)
    low = lowest_points(torch.from_numpy(pos).reshape(-1, 24, 3), torch.from_numpy(rot).reshape(-1, 24, 4))
    return low[:, FOOT_IDS].min(dim=1).values.numpy()


def ground(clip: HumanoidClip, window_s: float = 1.0, max_correction_m: float = 0.1) -> HumanoidClip:
    """Place the root so that the feet touch the ground.

    First the whole clip is shifted so its lowest foot point is at z = 0 (this is what ``airborne_s`` is
    measured on: time with every foot above 0.3 m means the take rests on something the scene lacks). Then,
    because copying bone directions onto the humanoid's own leg proportions makes the stance foot drift up
    and down by a few centimetres with the gait, the root follows a smoothed running minimum of the foot
    height over ``window_s``: in every such window the lowest foot touches the floor, jumps shorter than the
    window keep their flight, and no frame goes below the floor by more than the smoothing undershoot. The
    per-window lowering is capped at ``max_correction_m``: a take sitting on a stool with its feet off the floor
    keeps its height (and its seat, motion/seats.py, its top)."""
    raw = foot_heights(clip)
    h = raw - raw.min()
    a, b = longest_run(h > 0.3)
    airborne = (b - a) / clip.fps
    half = max(1, round(window_s * clip.fps / 2))
    smooth = gaussian_smooth(window_min(h, half), max(1.0, half / 2), radius=2 * half)
    # a gait's drift is centimetres; more is a take resting on something (a stool, a frame), kept at its height
    smooth = np.minimum(smooth, max_correction_m)
    root = clip.root_pos.copy()
    root[:, 2] -= raw.min() + smooth
    out = replace(clip, root_pos=root)
    out.airborne_s = airborne
    return out


def clip_fk(clip: HumanoidClip) -> tuple[np.ndarray, np.ndarray]:
    """World body positions (T, 24, 3) and rotations (T, 24, 4) of a clip, through its hinge angles (so they
    equal what the simulator shows for the same joint coordinates)."""
    dof = torch.from_numpy(clip.dof_pos())
    pos, rot = humanoid_fk(torch.from_numpy(clip.root_pos), quat_normalize(torch.from_numpy(clip.root_rot)), dof)
    return pos.numpy(), rot.numpy()


_MIRROR_BODY = [
    spec.BODY_NAMES.index(n.replace("L_", "#").replace("R_", "L_").replace("#", "R_")) for n in spec.BODY_NAMES
]


def mirror(clip: HumanoidClip) -> HumanoidClip:
    """Left-right mirror (reflection y -> -y): swaps left and right joints and reflects every rotation."""
    flip = np.array([-1.0, 1.0, -1.0, 1.0])
    root = clip.root_pos * np.array([1.0, -1.0, 1.0])
    local = clip.local_rot[:, [m - 1 for m in _MIRROR_BODY[1:]]] * flip
    contacts = None if clip.contacts is None else clip.contacts[:, ::-1].copy()
    return replace(clip, root_pos=root, root_rot=clip.root_rot * flip, local_rot=local, mirrored=not clip.mirrored,
                   contacts=contacts)  # fmt: skip


def clip_contacts(clip: HumanoidClip) -> np.ndarray:
    """(T, 2) the clip's foot contacts: the source's when retargeting found them, else detected on the clip's
    own ankles and toes (AMASS: the source is the humanoid's skeleton)."""
    if clip.contacts is not None:
        return clip.contacts
    pos, _ = clip_fk(clip)
    ids = {n: spec.BODY_NAMES.index(n) for n in ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")}
    return np.stack(
        [source_contacts(pos[:, ids[f"{s}_Ankle"]], pos[:, ids[f"{s}_Toe"]], clip.fps) for s in ("L", "R")], 1
    )


def plant(clip: HumanoidClip, blend_frames: int = 1, clearance_m: float = 0.025) -> HumanoidClip:
    """Contact-aware clean-up (motion/contacts.py): standing feet put on the floor (root height), swing feet
    lifted to ``clearance_m`` by a leg IK where they skim it, then standing feet planted by correcting the
    root's horizontal path."""
    contacts = clip_contacts(clip)
    pos, rot = clip_fk(clip)
    low_before = _lowest(pos, rot)
    out = replace(clip, root_pos=ground_on_contacts(clip.root_pos, pos, rot, contacts), contacts=contacts)
    dof = lift_swing_feet(out.root_pos, out.root_rot, out.dof_pos(), contacts, clearance_m)
    out = replace(out, local_rot=euler_xyz_to_quat(torch.from_numpy(dof.reshape(-1, spec.NUM_JOINTS, 3))).numpy())
    pos, rot = clip_fk(out)
    root = no_new_penetration(out.root_pos, low_before, _lowest(pos, rot))
    return replace(out, root_pos=plant_feet(root, pos, rot, contacts, blend_frames))


def _lowest(pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(T,) the lowest point of any geom per frame."""
    return lowest_points(torch.from_numpy(pos), torch.from_numpy(rot)).min(dim=1).values.numpy()
