"""Seats for sitting clips (motion/seats.py): detected where a take that says it sits rests its pelvis above the
floor, at the lowest point of the pelvis and thighs; stored in the library; a seated take's time off the floor is
no flag; a tracking world sits on it."""

from __future__ import annotations

import numpy as np
import pytest

from nap_newton.humanoid import spec
from nap_newton.motion.retarget import HumanoidClip

FPS = 30.0


def _seated_clip(description: str = "sit on a chair", airborne_s: float = 0.0, feet_up: float = 0.0) -> HumanoidClip:
    """3 s sitting still: hips flexed 90 deg (Y -pi/2), knees 90 deg (Y +pi/2), soles ``feet_up`` above the floor
    (a high stool's dangling feet)."""
    import torch

    from nap_newton.geometry.rotations import euler_xyz_to_quat
    from nap_newton.humanoid.features import humanoid_fk, lowest_points

    dof = np.zeros(spec.NUM_DOFS)
    for side in ("L", "R"):
        dof[3 * (spec.BODY_NAMES.index(f"{side}_Hip") - 1) + 1] = -np.pi / 2
        dof[3 * (spec.BODY_NAMES.index(f"{side}_Knee") - 1) + 1] = np.pi / 2
    pos, rot = humanoid_fk(torch.zeros(1, 3, dtype=torch.float64), torch.tensor([[0.0, 0.0, 0.0, 1.0]]).double(),
                           torch.from_numpy(dof)[None])  # fmt: skip
    feet = [spec.BODY_NAMES.index(n) for n in spec.FOOT_BODIES]
    z = -lowest_points(pos, rot)[0, feet].min().item() + feet_up  # pelvis height, soles feet_up above the floor
    t = 90
    root = np.tile([0.0, 0.0, z], (t, 1))
    local = np.tile(euler_xyz_to_quat(torch.from_numpy(dof.reshape(23, 3))).numpy(), (t, 1, 1))
    return HumanoidClip(root, np.tile([0.0, 0.0, 0.0, 1.0], (t, 1)), local, FPS, "synthetic", description,
                        airborne_s=airborne_s)  # fmt: skip


# Seated (hip Y = -90 deg maps a thigh point (x, y, z) to (-z, y, x)), the lowest resting point is the right
# thigh capsule's (spec: hip offset z -0.0905, endpoint x -0.0071, radius 0.0606): pelvis z - 0.1582; the left
# thigh's is pelvis z - 0.1565, the pelvis box's pelvis z - 0.0843.
SEAT_BELOW_PELVIS = 0.0905 + 0.0071 + 0.0606


def test_seat_under_the_pelvis_at_the_thighs_lowest_point():
    from nap_newton.motion.retarget import clip_fk
    from nap_newton.motion.seats import detect_seat

    clip = _seated_clip()
    pos, rot = clip_fk(clip)
    seat = detect_seat(pos, rot, FPS)
    assert seat is not None
    assert seat.top == pytest.approx(clip.root_pos[0, 2] - SEAT_BELOW_PELVIS, abs=1e-4)
    assert (seat.x, seat.y, seat.half, seat.seconds) == pytest.approx((0.0, 0.0, 0.15, 90 / FPS), abs=1e-9)


def test_a_seat_is_a_stool_top_open_beneath():
    """The scene's seat is a 4 cm slab under its top (feet and shins tuck beneath it); a seat lower than that
    reaches the floor."""
    from nap_newton.motion.seats import Seat

    def flat(seat: Seat) -> list[float]:
        centre, half = seat.box()
        return [*centre, *half]

    assert flat(Seat(1.0, 2.0, 0.45, 0.15, 3.0)) == pytest.approx([1.0, 2.0, 0.43, 0.15, 0.15, 0.02])
    assert flat(Seat(0.0, 0.0, 0.03, 0.15, 3.0)) == pytest.approx([0.0, 0.0, 0.015, 0.15, 0.15, 0.015])


def test_library_keeps_seats_only_for_takes_that_sit(tmp_path):
    from nap_newton.motion.library import MotionLibrary, save_library

    save_library([_seated_clip("sit on high stool, stand up"), _seated_clip("walk")], tmp_path / "lib.npz")
    lib = MotionLibrary(tmp_path / "lib.npz")
    assert lib.seats[0] is not None and lib.seats[1] is None  # the same motion, but the take does not say it sits


def test_a_seated_takes_time_off_the_floor_is_not_flagged(tmp_path):
    from nap_newton.motion.library import MotionLibrary, save_library
    from nap_newton.motion.quality import Thresholds, clip_quality

    clips = [_seated_clip("sit on a stool", airborne_s=1.5), _seated_clip("walk", airborne_s=1.5)]
    save_library(clips, tmp_path / "lib.npz")
    lib = MotionLibrary(tmp_path / "lib.npz")
    seated, walking = (clip_quality(lib, i, Thresholds()) for i in range(2))
    assert not any("off the ground" in f for f in seated.flags)
    assert any("off the ground" in f for f in walking.flags)


def test_a_tracking_world_sits_on_its_clips_seat(tmp_path):
    """A high-stool sit (feet 10 cm off the floor) moves to its own spot (x = 200 m) with its seat; a tracking
    world playing it (reference PD, no policy) rests on the seat: its pelvis stays within 2 cm of the reference.
    Without the seat the same world falls (by then more than 5 cm lower)."""
    import torch

    from nap_newton.compose import build_env, load_train_cfg
    from nap_newton.motion.library import MotionLibrary, save_library

    save_library([_seated_clip(feet_up=0.1)], tmp_path / "lib.npz")
    lib = MotionLibrary(tmp_path / "lib.npz")
    seat = lib.seats[0]
    assert seat is not None and (seat.x, seat.y) == pytest.approx((200.0, 0.0))
    assert float(lib.clip(0)["root_pos"][0, 0]) == pytest.approx(200.0, abs=1e-3)
    gaps = []
    for seats in (True, False):
        cfg, tcfg = load_train_cfg("track")
        cfg.num_envs = 2
        tcfg.motion_library = str(tmp_path / "lib.npz")
        tcfg.seats, tcfg.perturb_fraction, tcfg.max_error = seats, 0.0, 10.0
        env = build_env("track", cfg, tcfg, "cpu").unwrapped
        task = env.task
        task.reset_to(torch.arange(2), torch.zeros(2, dtype=torch.long), torch.tensor([0.0, 0.2]))
        zero = torch.zeros(2, env.num_actions)
        for _ in range(10):  # 1/3 s: without the seat the fall is not over (it ends the episode at ~0.6 s)
            env.step(zero)
        gaps.append(task.reference().root_pos[:, 2] - env.frame_env.scene.root_pos[:, 2])
    assert bool((gaps[0].abs() < 0.02).all()), gaps
    assert bool((gaps[1] > 0.05).all()), gaps
