"""Seats for sitting clips: where a take sits on something the flat scene lacks (a stool, a chair), the library
records a seat under the pelvis at the seated height, so a tracking world can place it while the clip plays.

Only takes whose description says they sit are searched (motion/categories.py: category "sit"), so a crouch
never gets a seat. Such a clip sits where, for at least ``min_s`` without a break, the pelvis is low (its origin below
``max_pelvis_frac`` of the standing height), still (slower than ``max_speed``) and resting above the floor (its and
the thighs' lowest point more than ``min_seat_m`` up: sitting on the floor needs no seat). The seat is a square
of ``half_m`` half-width (a stool's top) centred under the pelvis (the median over the sitting frames), its top at
the median lowest point of the pelvis and thigh geoms there: buttocks and thighs rest on it. One seat per clip
(the longest sitting stretch); ``None`` when the clip never sits.

In the scene a seat is a stool's top, a slab ``SEAT_THICKNESS`` thick with nothing beneath it (static geometry
needs no legs), not a block from the floor: people tuck their feet and shins under a stool. Measured on the five
CMU subject-14 sits, the reference's shins and feet reach up to 22 cm into a 0.2 m block from the floor (from 0.7-1.0 s
into four of the takes on, 3.4 s into the fifth), where the real stool had room for them; into a 4 cm slab of
0.15 m half-width they reach at most 7 cm, seated with the feet on the stool's rungs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from nap_newton.humanoid import spec
from nap_newton.humanoid.features import lowest_points
from nap_newton.motion.signal import longest_run

SITTING_BODIES = [spec.BODY_NAMES.index(n) for n in ("Pelvis", "L_Hip", "R_Hip")]  # pelvis and thighs
SEAT_FIELDS = 5  # centre x, centre y, top z, half-width, seconds seated (library array per clip; NaN: no seat)
SEAT_THICKNESS = 0.04  # m: the stool top's slab (see the module docstring)


@dataclass(frozen=True)
class Seat:
    x: float
    y: float
    top: float
    half: float
    seconds: float  # the length of the sitting stretch it was detected on

    def box(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(centre, half extents) of the seat's slab: its top at ``top``, open beneath (a seat lower than the slab
        is thick reaches down to the floor)."""
        thick = min(SEAT_THICKNESS, self.top)
        return (self.x, self.y, self.top - thick / 2), (self.half, self.half, thick / 2)

    def to_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.top, self.half, self.seconds], dtype=np.float64)

    @staticmethod
    def from_array(a: np.ndarray) -> Seat | None:
        return None if not np.isfinite(a).all() else Seat(*(float(v) for v in a))


def detect_seat(
    body_pos: np.ndarray,
    body_rot: np.ndarray,
    fps: float,
    min_s: float = 1.0,
    max_pelvis_frac: float = 0.9,
    max_speed: float = 0.3,
    min_seat_m: float = 0.2,
    half_m: float = 0.15,
) -> Seat | None:
    """The seat of a clip from its FK (body positions (T, 24, 3) and rotations (T, 24, 4)), or None."""
    pelvis = body_pos[:, 0]
    lows = lowest_points(torch.from_numpy(body_pos), torch.from_numpy(body_rot))[:, SITTING_BODIES].numpy()
    low = lows.min(axis=1)  # what rests on a seat: the pelvis and both thighs
    speed = np.linalg.norm(np.gradient(pelvis, axis=0), axis=-1) * fps if len(pelvis) > 1 else np.zeros(1)
    sitting = (pelvis[:, 2] < max_pelvis_frac * spec.PELVIS_HEIGHT) & (speed < max_speed) & (low > min_seat_m)
    a, b = longest_run(sitting)
    if (b - a) < min_s * fps:
        return None
    x, y = np.median(pelvis[a:b, :2], axis=0)
    return Seat(float(x), float(y), float(np.median(low[a:b])), half_m, (b - a) / fps)
