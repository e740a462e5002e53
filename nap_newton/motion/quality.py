"""Per-clip quality numbers and flags: ground penetration, foot skating, joint speed, leaving the ground plane.

Nothing is dropped here: every clip gets its numbers and a list of the thresholds it crosses, and callers
decide what to leave out (and print what they left out).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from nap_newton.geometry.rotations import euler_xyz_to_quat, quat_angle, quat_rotate
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import lowest_points
from nap_newton.motion.library import MotionLibrary


@dataclass
class Thresholds:
    penetration_m: float = 0.03  # deepest geom point below the floor
    skating_m_s: float = 0.3  # mean horizontal speed of a foot's contact point between two frames on the floor
    contact_height_m: float = 0.02  # a foot geom this close to the floor counts as in contact
    joint_speed_rad_s: float = 30.0  # peak hinge speed
    airborne_s: float = 1.0  # all feet above 0.3 m for longer: the take rests on something that is not there


@dataclass
class ClipQuality:
    clip: int
    source: str
    description: str
    duration_s: float
    mean_speed_m_s: float
    penetration_m: float
    skating_m_s: float
    peak_joint_speed_rad_s: float
    longest_airborne_s: float
    max_abs_dof_rad: float
    # frame-to-frame hinge changes over 1 rad, where the joint's rotation barely moves (under 0.3 rad: the X-Y-Z
    # chain's singularity) and where it moves as much (the source jumps)
    hinge_swings: int = 0
    rotation_jumps: int = 0
    seat_top_m: float | None = None  # the detected seat's height (motion/seats.py); None: sits on nothing
    seated_s: float = 0.0  # how long it sits on that seat
    flags: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


_SIGNS = torch.tensor([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=torch.float64)


def foot_skating(body_pos: torch.Tensor, body_rot: torch.Tensor, fps: float, contact_height: float) -> np.ndarray:
    """Per frame t >= 1, the horizontal speed of the contact point of each foot (left, right) that touches the
    floor in frames t - 1 and t, NaN where it does not (frame 0 is always NaN). The contact point is a foot box's
    lowest corner at t and its speed that same corner's displacement since t - 1 (the slip ``plant_feet``
    removes), so a foot rolling from heel to toe is not counted as sliding, nor is a foot lifting off or landing:
    as in the usual skating measure, both frames of a step must be in contact (a central difference would count
    half of the lift-off step at the last stance frame)."""
    speeds = []
    t = torch.arange(len(body_pos))
    for side in ("L", "R"):
        per_geom = []
        for name in (f"{side}_Ankle", f"{side}_Toe"):
            b = spec.BODY_NAMES.index(name)
            g = spec.BODIES[b].geom
            local = torch.tensor(g.center, dtype=torch.float64) + _SIGNS * torch.tensor(g.half, dtype=torch.float64)
            rot = body_rot[:, b : b + 1].expand(-1, 8, 4)
            corners = body_pos[:, b : b + 1] + quat_rotate(rot, local.expand(len(body_pos), 8, 3))  # (T, 8, 3)
            k = corners[..., 2].argmin(dim=1)
            prv = corners[(t - 1).clamp(min=0), k]
            v = ((corners[t, k] - prv)[:, :2].norm(dim=-1) * fps).numpy()
            low = (corners[..., 2].amin(dim=1) < contact_height).numpy()
            both = low & np.concatenate(([False], low[:-1]))
            per_geom.append(np.where(both, v, np.nan))
        geoms = np.stack(per_geom)  # (2, T): ankle, toe
        speeds.append(np.where(np.isnan(geoms).all(0), np.nan, np.nanmin(np.where(np.isnan(geoms), np.inf, geoms), 0)))
    return np.stack(speeds, axis=1)


def hinge_jumps(dof_pos: torch.Tensor, hinge_rad: float = 1.0, rotation_rad: float = 0.3) -> tuple[int, int]:
    """Joint-frames where a hinge changes by more than ``hinge_rad`` in one frame: (swings) while the joint's
    rotation changes by less than ``rotation_rad`` (a decomposition artefact of the X-Y-Z chain near its
    singularity), (jumps) while the rotation itself changes by ``rotation_rad`` or more (the source jumps)."""
    t = len(dof_pos)
    if t < 2:
        return 0, 0
    d = dof_pos.double().reshape(t, spec.NUM_JOINTS, 3)
    q = euler_xyz_to_quat(d)
    geo = quat_angle(q[1:], q[:-1])
    step = (d[1:] - d[:-1]).abs().amax(-1)
    big = step > hinge_rad
    return int((big & (geo < rotation_rad)).sum()), int((big & (geo >= rotation_rad)).sum())


def clip_quality(lib: MotionLibrary, i: int, th: Thresholds) -> ClipQuality:
    c = {k: v.double().cpu() for k, v in lib.clip(i).items()}
    fps = float(lib.clip_fps[i])
    low = lowest_points(c["body_pos"], c["body_rot"]).numpy()  # (T, 24)
    skate = foot_skating(c["body_pos"], c["body_rot"], fps, th.contact_height_m)
    skate = skate[~np.isnan(skate)]
    root_speed = np.linalg.norm(c["body_lin_vel"][:, 0, :2].numpy(), axis=-1)
    swings, jumps = hinge_jumps(c["dof_pos"])
    q = ClipQuality(
        clip=i,
        source=lib.sources[i],
        description=lib.descriptions[i],
        duration_s=float(lib.clip_duration[i]),
        mean_speed_m_s=float(root_speed.mean()),
        penetration_m=float(max(0.0, -low.min())),
        skating_m_s=float(skate.mean()) if skate.size else 0.0,
        peak_joint_speed_rad_s=float(np.abs(c["dof_vel"].numpy()).max()),
        longest_airborne_s=lib.airborne_s[i],
        max_abs_dof_rad=float(np.abs(c["dof_pos"].numpy()).max()),
        hinge_swings=swings,
        rotation_jumps=jumps,
        seat_top_m=None if lib.seats[i] is None else lib.seats[i].top,
        seated_s=0.0 if lib.seats[i] is None else lib.seats[i].seconds,
    )
    if q.penetration_m > th.penetration_m:
        q.flags.append(f"penetration {q.penetration_m:.3f} m > {th.penetration_m}")
    if q.skating_m_s > th.skating_m_s:
        q.flags.append(f"foot skating {q.skating_m_s:.2f} m/s > {th.skating_m_s}")
    if q.peak_joint_speed_rad_s > th.joint_speed_rad_s:
        q.flags.append(f"joint speed {q.peak_joint_speed_rad_s:.1f} rad/s > {th.joint_speed_rad_s}")
    # a take whose time off the floor is its time on the seat rests on something the library provides
    if q.longest_airborne_s > th.airborne_s and q.longest_airborne_s > q.seated_s + th.airborne_s:
        q.flags.append(f"off the ground plane {q.longest_airborne_s:.1f} s > {th.airborne_s} (needs objects)")
    if q.max_abs_dof_rad > np.pi:
        q.flags.append(f"hinge beyond +-180 deg ({q.max_abs_dof_rad:.2f} rad)")
    return q


def library_quality(lib: MotionLibrary, th: Thresholds | None = None) -> list[ClipQuality]:
    th = th or Thresholds()
    with torch.no_grad():
        return [clip_quality(lib, i, th) for i in range(lib.num_clips)]


def usable_clips(
    lib: MotionLibrary, exclude_flags: list[str], categories: list[str] | None = None
) -> tuple[list[int], dict[int, list[str]]]:
    """The clips a tracker trains on, an evaluation plays or a dataset holds: none of their flags matches
    ``exclude_flags`` and, given ``categories``, their motion category (motion/categories.py) is one of them;
    and the flagged ones with their matching flags. An error names the library when nothing is left."""
    flagged = flagged_clips(lib, exclude_flags) if exclude_flags else {}
    wanted = set(categories) if categories is not None else None
    clips = [c for c in range(lib.num_clips) if c not in flagged and (wanted is None or lib.categories[c] in wanted)]
    if not clips:
        subset = f" in the categories {sorted(wanted)}" if wanted is not None else ""
        raise ValueError(f"{lib.path}: no clip{subset} is free of the flags {exclude_flags}")
    return clips, flagged


def flagged_clips(lib: MotionLibrary, patterns: list[str], th: Thresholds | None = None) -> dict[int, list[str]]:
    """Clip index -> its flags that contain any of ``patterns`` (clips with no such flag are absent)."""
    out = {}
    for q in library_quality(lib, th):
        hits = [f for f in q.flags if any(p in f for p in patterns)]
        if hits:
            out[q.clip] = hits
    return out
