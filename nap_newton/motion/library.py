"""The motion library: retargeted clips with everything a tracker or a prior reads per frame, one npz file.

Per frame (all clips concatenated; ``clip_start``/``clip_length`` index them):
    root_pos (3), root_rot (4, xyzw), dof_pos (69), dof_vel (69), body_pos (24, 3), body_rot (24, 4),
    body_lin_vel (24, 3), body_ang_vel (24, 3); root velocities are body 0's.
Per clip: fps, source file, description, mirrored flag, and the longest time all feet were above 0.3 m
before per-window grounding (``retarget.ground``). Body positions come from the humanoid's FK of the
stored hinge angles, so they are what the simulator shows for the same joint coordinates.

``MotionLibrary`` also samples: random clips (optionally weighted) and times, and the interpolated state at
any time (linear for positions, velocities and hinge angles, slerp for rotations), batched in torch on any
device.
"""

from __future__ import annotations

import contextlib
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from nap_newton.geometry.rotations import quat_conj, quat_mul, quat_rotate, quat_slerp, quat_to_axis_angle
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import humanoid_velocities
from nap_newton.motion.categories import category
from nap_newton.motion.retarget import HumanoidClip, clip_fk
from nap_newton.motion.seats import SEAT_FIELDS, Seat, detect_seat

SEAT_SPOT_X = 200.0  # where the first seated take's seat goes (m); the next ones follow every SEAT_SPACING
SEAT_SPACING = 25.0
# 4: hinge branches pulled toward the zero pose, near gimbal lock a triple within 0.01 rad (3: travel alone,
# knees could sit on the far branch with X and Z near +-pi); 3: hinge angles inside the hinges' +-pi (2:
# unwrapped, could leave them); 2: body linear velocities of the centres of mass (1: of the body origins)
FORMAT_VERSION = 4
FRAME_KEYS = ("root_pos", "root_rot", "dof_pos", "dof_vel", "body_pos", "body_rot", "body_lin_vel", "body_ang_vel")
CLIP_KEYS = (
    "clip_start",
    "clip_length",
    "clip_fps",
    "clip_source",
    "clip_description",
    "clip_mirrored",
    "clip_airborne_s",
)


def clip_arrays(clip: HumanoidClip) -> dict[str, np.ndarray]:
    """Per-frame arrays of one clip. Velocities are what the simulator reports for the same motion: the free
    root's (its centre of mass, and its world angular velocity) and the hinge rates by finite differences
    (central inside, one-sided at the ends), and every body's centre-of-mass and angular velocity from those
    by the joint chain (``humanoid_velocities``). A body frame origin's finite-difference velocity differs
    from its centre of mass's by omega x (R c): up to 1.2 m/s on the shins of a walk."""
    dof = clip.dof_pos()
    pos, rot = clip_fk(clip)
    dt = 1.0 / clip.fps
    t_rot = torch.from_numpy(rot)
    com0 = (
        pos[:, 0] + quat_rotate(t_rot[:, 0], torch.from_numpy(spec.body_com_offsets()[0]).expand(len(pos), 3)).numpy()
    )
    if len(pos) > 1:
        root_vel = np.gradient(com0, dt, axis=0)
        dof_vel = np.gradient(dof, dt, axis=0)
        d = quat_to_axis_angle(quat_mul(t_rot[1:, 0], quat_conj(t_rot[:-1, 0]))).numpy() / dt  # world
        root_ang = np.empty((len(pos), 3))
        root_ang[1:-1] = 0.5 * (d[1:] + d[:-1])
        root_ang[0], root_ang[-1] = d[0], d[-1]
    else:
        root_vel, dof_vel, root_ang = np.zeros((1, 3)), np.zeros_like(dof), np.zeros((1, 3))
    lin, ang = humanoid_velocities(
        t_rot[:, 0], torch.from_numpy(dof), torch.from_numpy(root_vel), torch.from_numpy(root_ang),
        torch.from_numpy(dof_vel),
    )  # fmt: skip
    return {
        "root_pos": pos[:, 0],
        "root_rot": rot[:, 0],
        "dof_pos": dof,
        "dof_vel": dof_vel,
        "body_pos": pos,
        "body_rot": rot,
        "body_lin_vel": lin.numpy(),
        "body_ang_vel": ang.numpy(),
    }


def save_library(clips: list[HumanoidClip], path: str | Path) -> None:
    if not clips:
        raise ValueError("no clips to save")
    frames = [clip_arrays(c) for c in clips]
    lengths = np.array([c.num_frames for c in clips])
    seats = np.full((len(clips), SEAT_FIELDS), np.nan)
    for i, (c, f) in enumerate(zip(clips, frames, strict=True)):
        if category(c.description) != "sit":  # only takes that say they sit get a seat (no crouch gets one)
            continue
        seat = detect_seat(f["body_pos"].astype(np.float64), f["body_rot"].astype(np.float64), c.fps)
        if seat is None:
            continue
        # Each seated take moves to a spot of its own, far from the others and from the origin where takes
        # start, so every seat can be static geometry in every world and only its own clip ever reaches it.
        k = int(np.isfinite(seats[:, 0]).sum())
        shift = np.array([SEAT_SPOT_X + SEAT_SPACING * k, 0.0]) - np.array([seat.x, seat.y])
        f["body_pos"][..., :2] += shift
        if not np.shares_memory(f["root_pos"], f["body_pos"]):  # (root_pos is body 0's view of body_pos)
            f["root_pos"][:, :2] += shift
        seats[i] = seat.to_array()
        seats[i, :2] += shift
    data = {k: np.concatenate([f[k] for f in frames]).astype(np.float32) for k in FRAME_KEYS}
    data.update(
        clip_start=np.concatenate(([0], np.cumsum(lengths)[:-1])),
        clip_length=lengths,
        clip_fps=np.array([c.fps for c in clips], dtype=np.float64),
        clip_source=np.array([c.source for c in clips]),
        clip_description=np.array([c.description for c in clips]),
        clip_mirrored=np.array([c.mirrored for c in clips]),
        clip_airborne_s=np.array([c.airborne_s for c in clips], dtype=np.float64),
        clip_seat=seats,  # (clips, 5): a detected seat's centre x, y, top z, half-width, seconds; NaN: none
        format_version=np.array(FORMAT_VERSION),
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)


@dataclass
class MotionState:
    """Interpolated reference state, batch-first."""

    root_pos: torch.Tensor
    root_rot: torch.Tensor
    dof_pos: torch.Tensor
    dof_vel: torch.Tensor
    body_pos: torch.Tensor
    body_rot: torch.Tensor
    body_lin_vel: torch.Tensor
    body_ang_vel: torch.Tensor

    @property
    def root_lin_vel(self) -> torch.Tensor:
        return self.body_lin_vel[:, 0]

    @property
    def root_ang_vel(self) -> torch.Tensor:
        return self.body_ang_vel[:, 0]


class LibraryError(ValueError):
    """A file that is not a motion library (a renamed text file, a truncated download): named, in one line."""


@contextlib.contextmanager
def open_library(path: str | Path):
    """``np.load`` of a library file, with every way a file can fail to be one turned into a ``LibraryError``
    that names it (numpy, zipfile and zlib raise half a dozen types, none saying "motion library")."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no motion library at {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            yield z
    except LibraryError:
        raise
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        if "pickled" in reason:  # numpy's guess for a file that is not a zip archive at all
            reason = "not an .npz archive"
        raise LibraryError(
            f"{path} is not a readable motion library ({reason}); build one with scripts/build_motion_library.py"
        ) from e


def _seats(z) -> list[Seat | None]:
    """Per clip its seat from an open library file (none in a file built before seats)."""
    if "clip_seat" not in z.files:
        return [None] * len(z["clip_length"])
    return [Seat.from_array(r) for r in z["clip_seat"]]


def read_seats(path: str | Path) -> list[Seat | None]:
    """The library's seats alone (what a scene needs before any frame is loaded): reads one small array."""
    with open_library(path) as z:
        return _seats(z)


class MotionLibrary:
    """A loaded library on one torch device."""

    def __init__(self, path: str | Path, device: str | torch.device = "cpu") -> None:
        path = Path(path)
        with open_library(path) as z:
            missing = [k for k in (*FRAME_KEYS, *CLIP_KEYS) if k not in z.files]
            if missing:
                raise LibraryError(f"{path}: not a motion library (missing {', '.join(missing)})")
            if int(z["format_version"]) != FORMAT_VERSION:
                raise LibraryError(
                    f"{path}: library format {int(z['format_version'])}, this code reads {FORMAT_VERSION}; rebuild it "
                    "with scripts/build_motion_library.py"
                )
            arrays = {k: z[k] for k in (*FRAME_KEYS, *CLIP_KEYS)}
            seats = _seats(z)
        self.path = path
        self.device = torch.device(device)
        self.frames = {k: torch.as_tensor(arrays[k], device=self.device) for k in FRAME_KEYS}
        self.clip_start = torch.as_tensor(arrays["clip_start"], device=self.device, dtype=torch.long)
        self.clip_length = torch.as_tensor(arrays["clip_length"], device=self.device, dtype=torch.long)
        self.clip_fps = torch.as_tensor(arrays["clip_fps"], device=self.device, dtype=torch.float32)
        self.clip_duration = (self.clip_length - 1).float() / self.clip_fps
        self.sources: list[str] = [str(s) for s in arrays["clip_source"]]
        self.descriptions: list[str] = [str(s) for s in arrays["clip_description"]]
        self.categories: list[str] = [category(d) for d in self.descriptions]  # walk, run, sit, ... (categories.py)
        self.mirrored: list[bool] = [bool(m) for m in arrays["clip_mirrored"]]
        self.airborne_s: list[float] = [float(a) for a in arrays["clip_airborne_s"]]
        # the seat a sitting clip rests on (motion/seats.py), in the clip's own frame; None where it sits on nothing
        self.seats: list[Seat | None] = seats

    @property
    def num_clips(self) -> int:
        return len(self.sources)

    @property
    def total_duration(self) -> float:
        return float(self.clip_duration.sum())

    def clip(self, i: int) -> dict[str, torch.Tensor]:
        """All frames of clip ``i``."""
        a, n = int(self.clip_start[i]), int(self.clip_length[i])
        return {k: v[a : a + n] for k, v in self.frames.items()}

    def sample_clips(
        self, n: int, weights: torch.Tensor | None = None, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """``n`` clip ids, uniform or proportional to ``weights`` (num_clips,)."""
        if weights is None:
            return torch.randint(self.num_clips, (n,), device=self.device, generator=generator)
        return torch.multinomial(weights.to(self.device, torch.float32), n, replacement=True, generator=generator)

    def sample_times(
        self, clip_ids: torch.Tensor, end_margin: float = 0.0, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Uniform times in [0, duration - end_margin] of each clip (seconds)."""
        span = (self.clip_duration[clip_ids] - end_margin).clamp_min(0.0)
        return torch.rand(len(clip_ids), device=self.device, generator=generator) * span

    def _frames_around(
        self, clip_ids: torch.Tensor, times: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Global indices of the two frames around each (clip, time) and the blend weight between them."""
        clip_ids = clip_ids.to(self.device, torch.long)
        times = times.to(self.device, torch.float32)
        f = (times.clamp_min(0.0) * self.clip_fps[clip_ids]).clamp(max=(self.clip_length[clip_ids] - 1).float())
        i0 = f.floor().long().clamp(max=self.clip_length[clip_ids] - 2).clamp_min(0)
        i1 = (i0 + 1).clamp(max=self.clip_length[clip_ids] - 1)
        a = (f - i0.float()).clamp(0.0, 1.0)
        return self.clip_start[clip_ids] + i0, self.clip_start[clip_ids] + i1, a

    def _blend(self, key: str, g0: torch.Tensor, g1: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        x0, x1 = self.frames[key][g0], self.frames[key][g1]
        w = a.view(-1, *([1] * (x0.dim() - 1)))
        return quat_slerp(x0, x1, w) if key in ("root_rot", "body_rot") else (1 - w) * x0 + w * x1

    def state(self, clip_ids: torch.Tensor, times: torch.Tensor) -> MotionState:
        """Reference state of each (clip, time), interpolated between the two surrounding frames."""
        g0, g1, a = self._frames_around(clip_ids, times)
        return MotionState(**{k: self._blend(k, g0, g1, a) for k in self.frames})

    def dof_pos(self, clip_ids: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
        """``state(...).dof_pos`` alone (per-frame PD offsets need only the joint angles)."""
        return self._blend("dof_pos", *self._frames_around(clip_ids, times))
