"""The SMPL-like humanoid as numbers (docs/method.md section 0), free of any simulator.

Everything that knows the body layout reads it from here: the Newton builder, the torch forward kinematics,
the feature functions and (later) the motion retargeting. Bodies are stored in depth-first order, which is the
simulator's body and DoF order; ``SMPL_TO_DFS`` / ``DFS_TO_SMPL`` convert to and from SMPL's breadth-first order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Capsule:
    """Capsule between two end points ``p0``, ``p1`` (body frame) with ``radius``."""

    radius: float
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    """Box with ``center`` and ``half`` extents in the body frame, axis-aligned with the body."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass(frozen=True)
class BodySpec:
    name: str
    parent: int  # index into BODIES (depth-first), -1 for the free root
    offset: tuple[float, float, float]  # joint position in the parent frame (zero pose)
    geom: Capsule | Box
    density: float
    kp: float
    kd: float


# fmt: off
BODIES: tuple[BodySpec, ...] = (
    BodySpec("Pelvis", -1, (0.0, 0.0, 0.0), Box((-0.0055, 0.0, -0.0121), (0.0830, 0.1069, 0.0722)), 1000.0, 0, 0),
    BodySpec("L_Hip", 0, (-0.0068, 0.0695, -0.0914),
             Capsule(0.0615, (-0.0036, 0.0274, -0.3002), (-0.0009, 0.0069, -0.0750)), 2040.8, 800, 80),
    BodySpec("L_Knee", 1, (-0.0045, 0.0343, -0.3752),
             Capsule(0.0541, (-0.0350, -0.0109, -0.3184), (-0.0087, -0.0027, -0.0796)), 1234.6, 800, 80),
    BodySpec("L_Ankle", 2, (-0.0437, -0.0136, -0.3980), Box((0.0242, 0.0233, -0.0239), (0.0850, 0.0483, 0.0464)),
             1000.0, 800, 80),
    BodySpec("L_Toe", 3, (0.1193, 0.0264, -0.0558), Box((0.0248, -0.0030, 0.0055), (0.0496, 0.0478, 0.0200)),
             1000.0, 500, 50),
    BodySpec("R_Hip", 0, (-0.0043, -0.0677, -0.0905),
             Capsule(0.0606, (-0.0071, -0.0306, -0.3061), (-0.0018, -0.0077, -0.0765)), 2040.8, 800, 80),
    BodySpec("R_Knee", 5, (-0.0089, -0.0383, -0.3826),
             Capsule(0.0541, (-0.0338, 0.0126, -0.3187), (-0.0085, 0.0032, -0.0797)), 1234.6, 800, 80),
    BodySpec("R_Ankle", 6, (-0.0423, 0.0158, -0.3984), Box((0.0256, -0.0212, -0.0174), (0.0865, 0.0483, 0.0478)),
             1000.0, 800, 80),
    BodySpec("R_Toe", 7, (0.1233, -0.0254, -0.0481), Box((0.0227, 0.0042, 0.0045), (0.0493, 0.0479, 0.0216)),
             1000.0, 500, 50),
    BodySpec("Torso", 0, (-0.0267, -0.0025, 0.1090),
             Capsule(0.0769, (0.0006, 0.0030, 0.0743), (0.0005, 0.0025, 0.0608)), 2040.8, 1000, 100),
    BodySpec("Spine", 9, (0.0011, 0.0055, 0.1352),
             Capsule(0.0755, (0.0140, 0.0008, 0.0291), (0.0114, 0.0007, 0.0238)), 2040.8, 1000, 100),
    BodySpec("Chest", 10, (0.0254, 0.0015, 0.0529),
             Capsule(0.1002, (-0.0212, -0.0010, 0.0833), (-0.0173, -0.0009, 0.0682)), 2040.8, 1000, 100),
    BodySpec("Neck", 11, (-0.0429, -0.0028, 0.2139),
             Capsule(0.0436, (0.0411, 0.0041, 0.0520), (0.0103, 0.0010, 0.0130)), 1000.0, 500, 50),
    BodySpec("Head", 12, (0.0513, 0.0052, 0.0650), Box((-0.0116, -0.0042, 0.0876), (0.0760, 0.0606, 0.1154)),
             1000.0, 500, 50),
    BodySpec("L_Thorax", 11, (-0.0341, 0.0788, 0.1217),
             Capsule(0.0521, (-0.0071, 0.0728, 0.0244), (-0.0018, 0.0182, 0.0061)), 1000.0, 500, 50),
    BodySpec("L_Shoulder", 14, (-0.0089, 0.0910, 0.0305),
             Capsule(0.0517, (-0.0220, 0.2077, -0.0102), (-0.0055, 0.0519, -0.0026)), 1000.0, 500, 50),
    BodySpec("L_Elbow", 15, (-0.0275, 0.2596, -0.0128),
             Capsule(0.0405, (-0.0009, 0.1994, 0.0072), (-0.0002, 0.0498, 0.0018)), 1000.0, 500, 50),
    BodySpec("L_Wrist", 16, (-0.0012, 0.2492, 0.0090),
             Capsule(0.0318, (-0.0120, 0.0672, -0.0065), (-0.0030, 0.0168, -0.0016)), 1000.0, 300, 30),
    BodySpec("L_Hand", 17, (-0.0149, 0.0840, -0.0082), Box((-0.0058, 0.0493, 0.0010), (0.0538, 0.0585, 0.0158)),
             1000.0, 300, 30),
    BodySpec("R_Thorax", 11, (-0.0386, -0.0818, 0.1188),
             Capsule(0.0511, (-0.0073, -0.0768, 0.0260), (-0.0018, -0.0192, 0.0065)), 1000.0, 500, 50),
    BodySpec("R_Shoulder", 19, (-0.0091, -0.0960, 0.0326),
             Capsule(0.0531, (-0.0171, -0.2030, -0.0107), (-0.0043, -0.0507, -0.0027)), 1000.0, 500, 50),
    BodySpec("R_Elbow", 20, (-0.0214, -0.2537, -0.0133),
             Capsule(0.0408, (-0.0044, -0.2042, 0.0062), (-0.0011, -0.0511, 0.0016)), 1000.0, 500, 50),
    BodySpec("R_Wrist", 21, (-0.0056, -0.2553, 0.0078),
             Capsule(0.0326, (-0.0083, -0.0677, -0.0049), (-0.0021, -0.0169, -0.0012)), 1000.0, 300, 30),
    BodySpec("R_Hand", 22, (-0.0103, -0.0846, -0.0061), Box((-0.0079, -0.0462, -0.0009), (0.0546, 0.0569, 0.0164)),
             1000.0, 300, 30),
)
# fmt: on

BODY_NAMES: tuple[str, ...] = tuple(b.name for b in BODIES)
NUM_BODIES = len(BODIES)  # 24
NUM_JOINTS = NUM_BODIES - 1  # 23 actuated D6 joints (every body but the root)
NUM_DOFS = 3 * NUM_JOINTS  # 69 hinge DoF, X then Y then Z per joint
PARENTS: tuple[int, ...] = tuple(b.parent for b in BODIES)
OFFSETS = np.array([b.offset for b in BODIES], dtype=np.float64)  # (24, 3)

# SMPL's own (breadth-first) joint order, as PHC / ProtoMotions name it.
SMPL_NAMES: tuple[str, ...] = (
    "Pelvis",
    "L_Hip",
    "R_Hip",
    "Torso",
    "L_Knee",
    "R_Knee",
    "Spine",
    "L_Ankle",
    "R_Ankle",
    "Chest",
    "L_Toe",
    "R_Toe",
    "Neck",
    "L_Thorax",
    "R_Thorax",
    "Head",
    "L_Shoulder",
    "R_Shoulder",
    "L_Elbow",
    "R_Elbow",
    "L_Wrist",
    "R_Wrist",
    "L_Hand",
    "R_Hand",
)
# The one place that maps between the two orders: x_dfs = x_smpl[SMPL_TO_DFS]; x_smpl = x_dfs[DFS_TO_SMPL].
SMPL_TO_DFS: tuple[int, ...] = tuple(SMPL_NAMES.index(n) for n in BODY_NAMES)
DFS_TO_SMPL: tuple[int, ...] = tuple(BODY_NAMES.index(n) for n in SMPL_NAMES)

FOOT_BODIES: tuple[str, ...] = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")

# Self-collision exclusions beyond parent-child (spec, "Contacts").
EXTRA_COLLISION_EXCLUSIONS: tuple[tuple[str, str], ...] = (
    ("Torso", "Chest"),
    ("Head", "Chest"),
    ("R_Knee", "R_Toe"),
    ("R_Knee", "L_Ankle"),
    ("R_Knee", "L_Toe"),
    ("L_Knee", "L_Toe"),
    ("L_Knee", "R_Ankle"),
    ("L_Knee", "R_Toe"),
    ("L_Shoulder", "Chest"),
    ("R_Shoulder", "Chest"),
)

ARMATURE = 0.02
TORQUE_LIMIT = 500.0
PELVIS_HEIGHT = 0.937  # pelvis origin above the lowest foot corner in the zero pose

_D = math.pi / 180.0
_FULL = (-math.pi, math.pi)


def _sym(deg: float) -> tuple[float, float]:
    return (-deg * _D, deg * _D)


# Anatomical limits per joint (x, y, z) in radians; anything not listed is +-180 deg.
_ANATOMICAL: dict[str, tuple[tuple[float, float], ...]] = {}
for _side in ("L", "R"):
    _ANATOMICAL[f"{_side}_Hip"] = (_sym(90), _sym(90), _sym(90))
    _ANATOMICAL[f"{_side}_Knee"] = (_sym(5.6), (0.0, math.pi), _sym(5.6))
    _ANATOMICAL[f"{_side}_Ankle"] = (_sym(45), _sym(90), _sym(45))
    _ANATOMICAL[f"{_side}_Thorax"] = (_sym(5.6),) * 3
for _n in ("Torso", "Spine", "Chest"):
    _ANATOMICAL[_n] = (_sym(60),) * 3
for _n in ("Neck", "Head"):
    _ANATOMICAL[_n] = (_sym(5.6), _sym(90), _sym(90))
_ANATOMICAL["R_Elbow"] = (_sym(5.6), _sym(5.6), (0.0, math.pi))
_ANATOMICAL["L_Elbow"] = (_FULL, _FULL, (-math.pi, 0.0))


# A standing pose with the arms down, the standing start's ``pose: rest``. The zero pose holds the arms out
# level (SMPL's T-pose), a pose no motion clip holds, so a latent model and a prior trained on clips start every
# episode out of their data from it (docs/chain.md, "The sixth window"). Set by geometry, not from any data: the
# shoulders rolled 1.35 rad about the forward (x) axis and the elbows bent 0.2 rad put the hands beside the hips,
# 0.13 m below the pelvis and 0.29 m to its side.
REST_POSE: dict[tuple[str, int], float] = {
    ("L_Shoulder", 0): -1.35,
    ("R_Shoulder", 0): 1.35,
    ("L_Elbow", 2): -0.2,
    ("R_Elbow", 2): 0.2,
}


def rest_pose() -> np.ndarray:
    """(69,) hinge angles of ``REST_POSE`` (depth-first joint order, X/Y/Z per joint), zero elsewhere."""
    dof = np.zeros(NUM_DOFS)
    for (name, axis), angle in REST_POSE.items():
        dof[3 * (BODY_NAMES.index(name) - 1) + axis] = angle
    return dof


def joint_limits(anatomical: bool = False) -> np.ndarray:
    """Per-DoF (lower, upper) limits in radians, shape (69, 2), depth-first joint order, X/Y/Z per joint."""
    lim = np.tile(np.array(_FULL), (NUM_DOFS, 1))
    if anatomical:
        for j, body in enumerate(BODIES[1:]):
            if body.name in _ANATOMICAL:
                lim[3 * j : 3 * j + 3] = np.array(_ANATOMICAL[body.name])
    return lim


def body_com_offsets() -> np.ndarray:
    """(24, 3) centre of mass of each body in its own frame: every body is one geom of uniform density, so the
    capsule's midpoint or the box's centre (what the simulator reports the linear velocity of)."""
    return np.array(
        [
            (np.array(b.geom.p0) + np.array(b.geom.p1)) / 2 if isinstance(b.geom, Capsule) else np.array(b.geom.center)
            for b in BODIES
        ]
    )


def pd_gains() -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per DoF, shape (69,) each."""
    kp = np.repeat([b.kp for b in BODIES[1:]], 3).astype(np.float64)
    kd = np.repeat([b.kd for b in BODIES[1:]], 3).astype(np.float64)
    return kp, kd


def action_scale() -> np.ndarray:
    """PD target = action * scale (offset 0): pi on every hinge, 5 rad on the knees' flexion (Y) axis."""
    scale = np.full(NUM_DOFS, math.pi)
    for name in ("L_Knee", "R_Knee"):
        scale[3 * (BODY_NAMES.index(name) - 1) + 1] = 5.0
    return scale


def geom_mass(body: BodySpec) -> float:
    """Mass of a body's single geom from its density (capsule = cylinder + sphere)."""
    g = body.geom
    if isinstance(g, Box):
        vol = 8.0 * g.half[0] * g.half[1] * g.half[2]
    else:
        length = float(np.linalg.norm(np.subtract(g.p1, g.p0)))
        vol = math.pi * g.radius**2 * length + 4.0 / 3.0 * math.pi * g.radius**3
    return vol * body.density


TOTAL_MASS = sum(geom_mass(b) for b in BODIES)
