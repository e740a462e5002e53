"""Seats for sitting clips (motion/seats.py): detected where a take that says it sits rests its pelvis above the
floor, at the pelvis geom's lowest point; stored in the library; a seated take's time off the floor is no flag."""

from __future__ import annotations

import numpy as np
import pytest

from nap_newton.humanoid import spec
from nap_newton.motion.retarget import HumanoidClip

FPS = 30.0


def _clip(description: str, airborne_s: float = 0.0) -> HumanoidClip:
    """1 s standing (pelvis at its standing height), then 2 s with the pelvis still at 0.6 m, zero pose."""
    t = 90
    root = np.zeros((t, 3))
    root[:30, 2] = spec.PELVIS_HEIGHT
    root[30:, 2] = 0.6
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (t, 1))
    local = np.tile([0.0, 0.0, 0.0, 1.0], (t, spec.NUM_JOINTS, 1))
    return HumanoidClip(root, ident, local, FPS, "synthetic", description, airborne_s=airborne_s)


def test_seat_under_the_pelvis_at_its_lowest_point():
    """The pelvis box (spec: centre z -0.0121, half height 0.0722) seated at 0.6 m: its lowest point, the seat's
    top, is 0.6 - 0.0121 - 0.0722 = 0.5157 m. Seated frames: 31..89 (59 frames); frame 30's central difference
    sees the 0.337 m drop (5.1 m/s), and the standing second is not low."""
    from nap_newton.motion.retarget import clip_fk
    from nap_newton.motion.seats import detect_seat

    pos, rot = clip_fk(_clip("sit on a chair"))
    seat = detect_seat(pos, rot, FPS)
    assert seat is not None
    assert seat.top == pytest.approx(0.5157, abs=1e-4)
    assert (seat.x, seat.y, seat.half) == pytest.approx((0.0, 0.0, 0.2), abs=1e-9)
    assert seat.seconds == pytest.approx(59 / FPS)


def test_library_keeps_seats_only_for_takes_that_sit(tmp_path):
    from nap_newton.motion.library import MotionLibrary, save_library

    save_library([_clip("sit on high stool, stand up"), _clip("walk")], tmp_path / "lib.npz")
    lib = MotionLibrary(tmp_path / "lib.npz")
    assert lib.seats[0] is not None and lib.seats[0].top == pytest.approx(0.5157, abs=1e-4)
    assert lib.seats[1] is None  # the same motion, but the take does not say it sits


def test_a_seated_takes_time_off_the_floor_is_not_flagged(tmp_path):
    from nap_newton.motion.library import MotionLibrary, save_library
    from nap_newton.motion.quality import Thresholds, clip_quality

    save_library([_clip("sit on a stool", airborne_s=1.5), _clip("walk", airborne_s=1.5)], tmp_path / "lib.npz")
    lib = MotionLibrary(tmp_path / "lib.npz")
    seated, walking = (clip_quality(lib, i, Thresholds()) for i in range(2))
    assert not any("off the ground" in f for f in seated.flags)
    assert any("off the ground" in f for f in walking.flags)
    assert seated.seat_top_m == pytest.approx(0.5157, abs=1e-4)
