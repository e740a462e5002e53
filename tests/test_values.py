"""Values worked out by hand (or copied from ../shared/specs/smpl_humanoid.md), never from the code under test:
the order maps, the action scale per hinge, proprioception and the compact state of hand-built poses with a
yawed, pitched pelvis, a free-fall step, jerk of a cubic trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from nap_newton.eval.episodes import jerk
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import compact_state, lowest_points, proprioception
from nap_newton.humanoid.pd import scale_actions

C3, S3 = math.cos(0.3), math.sin(0.3)
C5, S5 = math.cos(0.5), math.sin(0.5)

# SMPL's joint order (smplx's JOINT_NAMES, PHC's names), and for each body of the spec's depth-first table its
# index in that order, read off the two tables by hand.
SMPL_ORDER = (
    "Pelvis", "L_Hip", "R_Hip", "Torso", "L_Knee", "R_Knee", "Spine", "L_Ankle", "R_Ankle", "Chest", "L_Toe",
    "R_Toe", "Neck", "L_Thorax", "R_Thorax", "Head", "L_Shoulder", "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist",
    "R_Wrist", "L_Hand", "R_Hand",
)  # fmt: skip
SMPL_INDEX_OF_DFS_BODY = (0, 1, 4, 7, 10, 2, 5, 8, 11, 3, 6, 9, 12, 15, 13, 16, 18, 20, 22, 14, 17, 19, 21, 23)


def test_smpl_order_and_maps_are_the_literal_tables():
    assert spec.SMPL_NAMES == SMPL_ORDER
    assert spec.SMPL_TO_DFS == SMPL_INDEX_OF_DFS_BODY
    x_smpl = torch.arange(24) * 10
    assert (x_smpl[list(spec.SMPL_TO_DFS)][list(spec.DFS_TO_SMPL)] == x_smpl).all()
    assert spec.BODY_NAMES[2] == "L_Knee" and spec.BODY_NAMES[6] == "R_Knee"  # table rows 2 and 6


def test_action_scale_is_pi_except_knee_flexion():
    """Hinge k of joint j (body j + 1 in the depth-first table) is DoF 3 j + k with k = 0, 1, 2 for X, Y, Z: the
    knees are bodies 2 and 6, so their Y hinges are DoFs 4 and 16 and take 5 rad per unit action."""
    targets = scale_actions(torch.ones(69))
    assert (targets != torch.tensor(math.pi)).nonzero().flatten().tolist() == [4, 16]
    assert targets[4] == 5.0 and targets[16] == 5.0 and targets[3] == targets[5] == torch.tensor(math.pi)


def _posed_bodies():
    """Two bodies: the root at (1, 2, 0.9), rotated yaw 90 deg, pitch 0.3 rad, roll 0.2 rad
    (R = Rz(90) Ry(0.3) Rx(0.2)); body 1
    at 1 m straight up (world) from the root; root velocity (1, 0, 0), angular velocity (0, 0, 2); body 1 at rest.
    The other 22 bodies sit on the root, unrotated, at rest (their rows are not checked)."""
    half = math.pi / 4
    qz = torch.tensor([0.0, 0.0, math.sin(half), math.cos(half)])
    qy = torch.tensor([0.0, math.sin(0.15), 0.0, math.cos(0.15)])
    from nap_newton.geometry.rotations import quat_mul

    qx = torch.tensor([math.sin(0.1), 0.0, 0.0, math.cos(0.1)])
    root_rot = quat_mul(quat_mul(qz, qy), qx)
    pos = torch.tensor([1.0, 2.0, 0.9]).repeat(1, 24, 1)
    pos[0, 1] += torch.tensor([0.0, 0.0, 1.0])
    rot = torch.tensor([0.0, 0.0, 0.0, 1.0]).repeat(1, 24, 1)
    rot[0, 0] = root_rot
    lin = torch.zeros(1, 24, 3)
    ang = torch.zeros(1, 24, 3)
    lin[0, 0] = torch.tensor([1.0, 0.0, 0.0])
    ang[0, 0] = torch.tensor([0.0, 0.0, 2.0])
    return pos, rot, lin, ang, root_rot


def test_proprioception_of_a_yawed_and_pitched_pelvis():
    """The rotated x axis is Rz(90) (cos .3, 0, -sin .3): heading 90 deg, so the heading frame is the yaw-only
    inverse Rz(-90): world up stays up, world +x becomes -y. Worked by hand: root height 0.9; body 1 relative
    (0, 0, 1); root rotation in the heading frame Ry(0.3) Rx(0.2), tan-norm = rotated x (cos .3, 0, -sin .3)
    and rotated z (cos .2 sin .3, -sin .2, cos .2 cos .3); body 1 (world-aligned) tan-norm: x -> (0, -1, 0),
    z -> (0, 0, 1); root linear velocity (0, -1, 0), angular (0, 0, 2)."""
    pos, rot, lin, ang, _ = _posed_bodies()
    p = proprioception(pos, rot, lin, ang)[0]
    assert p[0] == pytest.approx(0.9)
    torch.testing.assert_close(p[1:4], torch.tensor([0.0, 0.0, 1.0]), atol=1e-6, rtol=0)
    rots = p[70:214].reshape(24, 6)
    c2, s2 = math.cos(0.2), math.sin(0.2)
    torch.testing.assert_close(rots[0], torch.tensor([C3, 0.0, -S3, c2 * S3, -s2, c2 * C3]), atol=1e-6, rtol=0)
    torch.testing.assert_close(rots[1], torch.tensor([0.0, -1.0, 0.0, 0.0, 0.0, 1.0]), atol=1e-6, rtol=0)
    vel = p[214:286].reshape(24, 3)
    angv = p[286:358].reshape(24, 3)
    torch.testing.assert_close(vel[0], torch.tensor([0.0, -1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(angv[0], torch.tensor([0.0, 0.0, 2.0]), atol=1e-6, rtol=0)


def test_compact_state_of_a_known_pose():
    """The canonical frame of the root itself (origin at its ground projection (1, 2, 0), heading along +y):
    yaw 90 deg is already +y, so positions and velocities keep their world values with z kept: root position
    (0, 0, 0.9); 6-D root rotation = the first two matrix columns of Rz(90) Ry(0.3) Rx(0.2): col x =
    (0, cos .3, -sin .3), col y = Rz(90) (sin .2 sin .3, cos .2, sin .2 cos .3) = (-cos .2, sin .2 sin .3,
    sin .2 cos .3); linear (1, 0, 0); angular (0, 0, 2). Joint 0 (L_Hip) at X = 0.5 rad: Rx(0.5) columns
    (1, 0, 0), (0, cos .5, sin .5); the other 22 joints identity; DoF velocities copied."""
    from nap_newton.humanoid.features import canonical_frame

    _, _, _, _, root_rot = _posed_bodies()
    root_pos = torch.tensor([[1.0, 2.0, 0.9]])
    dof = torch.zeros(1, 69)
    dof[0, 0] = 0.5
    dof_vel = torch.arange(69.0)[None]
    origin, to_canon = canonical_frame(root_pos, root_rot[None])
    s = compact_state(
        root_pos, root_rot[None], torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([[0.0, 0.0, 2.0]]), dof, dof_vel,
        origin, to_canon,
    )[0]  # fmt: skip
    assert s.shape == (222,)
    torch.testing.assert_close(s[0:3], torch.tensor([0.0, 0.0, 0.9]), atol=1e-6, rtol=0)
    c2, s2 = math.cos(0.2), math.sin(0.2)
    torch.testing.assert_close(s[3:9], torch.tensor([0.0, C3, -S3, -c2, s2 * S3, s2 * C3]), atol=1e-6, rtol=0)
    torch.testing.assert_close(s[9:12], torch.tensor([1.0, 0.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(s[12:15], torch.tensor([0.0, 0.0, 2.0]), atol=1e-6, rtol=0)
    joints = s[15:153].reshape(23, 6)
    torch.testing.assert_close(joints[0], torch.tensor([1.0, 0.0, 0.0, 0.0, C5, S5]), atol=1e-6, rtol=0)
    torch.testing.assert_close(joints[1:], torch.tensor([1.0, 0, 0, 0, 1, 0]).expand(22, 6), atol=1e-6, rtol=0)
    torch.testing.assert_close(s[153:222], dof_vel[0])


def test_jerk_of_a_cubic_is_six_times_its_coefficient():
    """x(t) = t^3 m has jerk 6 m/s^3 everywhere; the third forward difference of samples at 30 fps times 30^3
    gives exactly that. A body at rest adds 0, so two bodies average to 3."""
    t = np.arange(10) / 30.0
    pos = np.zeros((10, 2, 3))
    pos[:, 0, 0] = t**3
    assert jerk(pos, 30.0) == pytest.approx(3.0, rel=1e-9)


def test_resampling_at_a_non_integer_ratio():
    """50 fps -> 30 fps: 1.0 s of motion (51 frames) becomes 31 frames; the root moves x = t (linear, so linear
    interpolation is exact: frame k at x = k / 30) and one hinge turns at 1 rad/s (slerp of a constant-rate
    rotation about a fixed axis is exact: frame 7 at 7 / 30 rad)."""
    from nap_newton.motion.retarget import HumanoidClip, resample

    t = np.arange(51) / 50.0
    local = np.zeros((51, 23, 4))
    local[..., 3] = 1.0
    local[:, 2, 0], local[:, 2, 3] = np.sin(t / 2), np.cos(t / 2)  # joint 2 about x at 1 rad/s
    clip = HumanoidClip(
        root_pos=np.stack((t, np.zeros(51), np.full(51, 0.9)), -1),
        root_rot=np.tile([0.0, 0.0, 0.0, 1.0], (51, 1)),
        local_rot=local,
        fps=50.0,
        source="synthetic",
    )
    out = resample(clip, 30.0)
    assert out.num_frames == 31 and out.fps == 30.0
    np.testing.assert_allclose(out.root_pos[:, 0], np.arange(31) / 30.0, atol=1e-9)
    angle = 2 * np.arctan2(out.local_rot[7, 2, 0], out.local_rot[7, 2, 3])
    assert angle == pytest.approx(7 / 30.0, abs=1e-9)


def _about(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[axis], q[3] = math.sin(angle / 2), math.cos(angle / 2)
    return q


def _joint_clip(rot: np.ndarray, joint: int, fps: float):  # -> HumanoidClip
    """Every joint at rest but ``joint``, which follows ``rot`` (T, 4)."""
    from nap_newton.motion.retarget import HumanoidClip

    local = np.tile([0.0, 0.0, 0.0, 1.0], (len(rot), 23, 1))
    local[:, joint] = rot
    return HumanoidClip(np.zeros((len(rot), 3)), np.tile([0.0, 0.0, 0.0, 1.0], (len(rot), 1)), local, fps, "synthetic")


def test_a_rotation_spike_is_bridged_from_its_ends():
    """The left wrist (joint 16) turns about X at 0.1 rad a frame; frames 5 and 6 are flipped by pi about Z (what
    the CMU takes show for a toe or a hand). Bridged from frame 4 (0.4 rad) to frame 7 (0.7 rad), they read 0.5
    and 0.6 rad about X, the rotations they would have had; every other frame and joint stays bit for bit."""
    from nap_newton.geometry.rotations import quat_mul
    from nap_newton.motion.retarget import despike

    rot = np.stack([_about(0, 0.1 * t) for t in range(12)])
    flip = torch.from_numpy(_about(2, math.pi))
    rot[5:7] = quat_mul(flip.expand(2, 4), torch.from_numpy(rot[5:7])).numpy()
    clip = _joint_clip(rot, 16, 120.0)
    out = despike(clip)
    for t, angle in ((5, 0.5), (6, 0.6)):
        q = out.local_rot[t, 16] * np.sign(out.local_rot[t, 16, 3])
        np.testing.assert_allclose(q, _about(0, angle), atol=1e-12)
    keep = np.ones(12, bool)
    keep[5:7] = False
    np.testing.assert_array_equal(out.local_rot[keep], clip.local_rot[keep])
    np.testing.assert_array_equal(np.delete(out.local_rot, 16, axis=1), np.delete(clip.local_rot, 16, axis=1))


def test_a_jump_coming_back_gradually_or_at_a_clip_end_is_repaired():
    """At 30 fps (0.5 s = 15 frames). Identity for 20 frames, then pi about Z (a jump of pi), 2.1, 1.1 and from
    frame 23 on 0.1 rad about Z: frame 23 is the first back within 0.75 rad of frame 19, so frames 20-22 are
    slerped from identity to 0.1 rad: 0.025, 0.05, 0.075 rad about Z. A flip in a clip's last 3 frames takes the
    rotation before it (0.2 rad about X); one in its first 2 frames takes the rotation after it."""
    from nap_newton.motion.retarget import despike

    def angles_about(axis: int, rot: np.ndarray) -> np.ndarray:
        rot = rot * np.sign(rot[:, 3:])
        return 2 * np.arctan2(rot[:, axis], rot[:, 3])

    gradual = np.stack([_about(2, 0.0)] * 20 + [_about(2, a) for a in (math.pi, 2.1, 1.1)] + [_about(2, 0.1)] * 5)
    out = despike(_joint_clip(gradual, 16, 30.0)).local_rot[:, 16]
    np.testing.assert_allclose(angles_about(2, out[20:23]), [0.025, 0.05, 0.075], atol=1e-12)
    np.testing.assert_array_equal(out[:20], gradual[:20])
    np.testing.assert_array_equal(out[23:], gradual[23:])
    good, flip = _about(0, 0.2), _about(2, math.pi)
    for rot in (np.stack([good] * 20 + [flip] * 3), np.stack([flip] * 2 + [good] * 20)):
        out = despike(_joint_clip(rot, 16, 30.0)).local_rot[:, 16]
        np.testing.assert_allclose(np.abs(out), np.abs(np.stack([good] * len(rot))), atol=1e-12)


def test_jumps_that_do_not_come_back_soon_are_left_alone():
    """Left as they are (20 frames before and after, so neither clip end is near): a flip that stays (nothing
    says which side is right), one that lands elsewhere (0.2 rad about X, pi about Z, then pi/2 about Y: 1.59
    rad from where it left, more than half of 1.5), a flip that lasts 16 frames at 30 fps (past 0.5 s = 15
    frames), and a swing of 1.4 rad a frame out and back (below 1.5 rad a frame). A flip of 15 frames is
    bridged."""
    from nap_newton.motion.retarget import despike

    good, flip = _about(0, 0.2), _about(2, math.pi)
    stays = np.stack([good] * 20 + [flip] * 20)
    elsewhere = np.stack([good] * 20 + [flip] * 3 + [_about(1, math.pi / 2)] * 20)
    long = np.stack([good] * 20 + [flip] * 16 + [good] * 20)
    swing = np.stack([_about(0, a) for a in (0.0, 0.0, 1.4, 0.0, 0.0)])
    for rot in (stays, elsewhere, long, swing):
        clip = _joint_clip(rot, 16, 30.0)
        assert despike(clip) is clip
    flipped_for_15 = np.stack([good] * 20 + [flip] * 15 + [good] * 20)
    bridged = despike(_joint_clip(flipped_for_15, 16, 30.0)).local_rot[:, 16]
    np.testing.assert_allclose(np.abs(bridged), np.abs(np.stack([good] * 55)), atol=1e-12)


def test_height_map_offsets_are_the_cell_centres():
    """A 4 x 4 m window at 0.125 m: 32 x 32 cell centres from -1.9375 to 1.9375 m, forward index outermost."""
    from nap_newton.terrain.heightmap import window_offsets

    off = window_offsets()
    assert off.shape == (1024, 2)
    np.testing.assert_allclose(off[0], [-1.9375, -1.9375])
    np.testing.assert_allclose(off[1], [-1.9375, -1.8125])
    np.testing.assert_allclose(off[32], [-1.8125, -1.9375])
    np.testing.assert_allclose(off[-1], [1.9375, 1.9375])


def test_free_fall_step_pins_the_time_step_and_gravity(scene4):
    """From rest at 2 m, one 1/30 s control step of 4 semi-implicit substeps (dt = 1/120 s) drops the pelvis by
    g dt^2 (1 + 2 + 3 + 4) = 9.81 * 10 / 14400 = 6.8125 mm and leaves it falling at 4 g dt = 0.327 m/s."""
    ids = torch.arange(4)
    pose = scene4.default_joint_q.clone()
    root = pose[:, 0:3].clone()
    root[:, 2] = 2.0
    scene4.reset(ids, root, pose[:, 3:7], pose[:, 7:])
    z0 = scene4.root_pos[:, 2].clone()
    scene4.step()
    torch.testing.assert_close(z0 - scene4.root_pos[:, 2], torch.full((4,), 0.0068125), atol=2e-5, rtol=0)
    torch.testing.assert_close(scene4.root_lin_vel[:, 2], torch.full((4,), -0.327), atol=1e-3, rtol=0)
    scene4.set_default_pose()


def test_stand_reward_terms_computed_by_hand():
    """Pelvis 0.1 m below the 0.92 m target, pitched 0.3 rad (chest with it: zero joint angles), moving at
    (0.3, 0.4) m/s, every hinge at 0.5 rad/s. By hand: upright 0.3 exp(-3 * 2 (1 - cos 0.3)) = 0.2294767,
    height 0.3 exp(-1) = 0.1103638, still 0.2 exp(-2 * 0.25) = 0.1213061, calm 0.1 exp(-0.002 * 69 * 0.25)
    = 0.0966088, alive 0.1."""
    from conftest import stand_cfg
    from nap_newton.compose import build_env

    cfg, tcfg = stand_cfg(num_envs=2, push_velocity=0.0)
    fe = build_env("stand", cfg, tcfg, "cpu").unwrapped.frame_env
    ids = torch.arange(2)
    pitch = torch.tensor([[0.0, math.sin(0.15), 0.0, math.cos(0.15)]]).repeat(2, 1)
    fe.scene.reset(
        ids, torch.tensor([[0.0, 0.0, 0.82]]).repeat(2, 1), pitch, torch.zeros(2, 69),
        root_lin_vel=torch.tensor([[0.3, 0.4, 0.0]]).repeat(2, 1), dof_vel=torch.full((2, 69), 0.5),
    )  # fmt: skip
    terms = fe.task.reward()
    expected = {"upright": 0.2294767, "height": 0.1103638, "still": 0.1213061, "calm": 0.0966088, "alive": 0.1}
    assert set(terms) == set(expected)
    for key, value in expected.items():
        torch.testing.assert_close(terms[key], torch.full((2,), value), atol=2e-6, rtol=0, msg=key)


@pytest.mark.parametrize("pose", ["rest", "zero"])
def test_the_standing_start_hangs_the_arms_at_the_sides_in_the_rest_pose(pose):
    """The left elbow sits (-0.0275, 0.2596, -0.0128) m from the shoulder in the zero pose (the spec's table: arm
    out along +y). The rest pose rolls the shoulder -1.35 rad about x: y' = 0.2596 cos 1.35 - 0.0128 sin 1.35 =
    0.0444, z' = -0.2596 sin 1.35 - 0.0128 cos 1.35 = -0.2561, so 0.0522 m across and 0.2561 m down; the zero
    pose leaves it 0.2610 m across and 0.0128 m down. The start is noise-free and upright, its heading random
    (hence across, not along y); the lowest point is 5 mm above the ground either way."""
    from conftest import stand_cfg
    from nap_newton.compose import build_env

    cfg, tcfg = stand_cfg(num_envs=2, pose=pose, pose_noise=0.0, tilt_noise=0.0, push_velocity=0.0)
    s = build_env("stand", cfg, tcfg, "cpu").unwrapped.frame_env.scene
    names = spec.BODY_NAMES
    arm = s.body_pos[:, names.index("L_Elbow")] - s.body_pos[:, names.index("L_Shoulder")]
    across, down = {"rest": (0.0522, -0.2561), "zero": (0.2610, -0.0128)}[pose]
    torch.testing.assert_close(arm[:, :2].norm(dim=-1), torch.full((2,), across), atol=2e-4, rtol=0)
    torch.testing.assert_close(arm[:, 2], torch.full((2,), down), atol=2e-4, rtol=0)
    low = lowest_points(s.body_pos, s.body_rot).min(dim=1).values
    torch.testing.assert_close(low, torch.full((2,), 0.005), atol=1e-4, rtol=0)


def test_push_changes_the_root_velocity_at_the_scheduled_frame():
    """Two identical worlds, only world 0 due for a push this frame: after the frame their horizontal root
    velocities differ by the push (each axis within +-0.5 m/s, not zero), and world 0's next push is 2-4 s
    (60-120 frames) ahead."""
    from conftest import stand_cfg
    from nap_newton.compose import build_env

    cfg, tcfg = stand_cfg(num_envs=2, pose_noise=0.0, tilt_noise=0.0)
    fe = build_env("stand", cfg, tcfg, "cpu").unwrapped.frame_env
    ids = torch.arange(2)
    pose = fe.scene.default_joint_q[:1].repeat(2, 1)
    fe.scene.reset(ids, pose[:, 0:3], pose[:, 3:7], pose[:, 7:])
    fe.frame_count.zero_()
    fe.task._next_push[:] = torch.tensor([0, 1000])
    fe.step_frame(torch.zeros(2, 69))
    dv = fe.scene.root_lin_vel[0, :2] - fe.scene.root_lin_vel[1, :2]
    assert float(dv.norm()) > 0.01 and float(dv.abs().max()) < 0.5 + 0.02, dv
    assert 60 <= int(fe.task._next_push[0]) <= 121 and int(fe.task._next_push[1]) == 1000


def test_pd_holding_error_under_gravity():
    """Fixed base, zero pose and zero targets: the left arm, stretched sideways along +y, hangs on the shoulder's
    X hinge (kp 500). Its bodies beyond the joint weigh 1.896, 1.050, 0.298 and 0.398 kg with centres of mass
    0.130, 0.384, 0.551 and 0.642 m out along y (the geoms' midpoints, from the spec's table), so gravity pulls
    with 9.81 * 1.069 = 10.49 N m and the hinge settles 10.49 / 500 = 0.0210 rad below its target (the arm
    droops: negative about +x)."""
    from nap_newton.humanoid.builder import HumanoidBuildCfg
    from nap_newton.sim.scene import Scene, SceneCfg

    scene = Scene(SceneCfg(num_envs=1, device="cpu", humanoid=HumanoidBuildCfg(fixed_base=True)))
    for _ in range(60):  # 2 s
        scene.step()
    shoulder_x = 3 * (spec.BODY_NAMES.index("L_Shoulder") - 1)
    assert scene.dof_pos[0, shoulder_x].item() == pytest.approx(-0.0210, rel=0.1)
    assert abs(scene.dof_vel[0, shoulder_x].item()) < 1e-3  # settled


def test_tracking_spread_over_repeated_runs_by_hand():
    """Three runs over four clips (the fourth the first's mirror: same source): success and MPJPE per run
    worked out by hand, the subset (walk) apart, and the clips whose outcome changes."""
    from nap_newton.eval.track import summarise_repeats

    meta = [(0, "x/a.amc", "walk"), (1, "x/b.amc", "walk"), (2, "x/c.amc", "jump"), (3, "x/a.amc", "walk")]
    table = [  # (success, mpjpe) per clip, per run
        [(True, 10.0), (True, 20.0), (False, 30.0), (False, 40.0)],  # 2/4, MPJPE 25; walk 2/3
        [(True, 10.0), (False, 20.0), (False, 30.0), (False, 60.0)],  # 1/4, 30; walk 1/3
        [(True, 10.0), (True, 20.0), (True, 60.0), (False, 40.0)],  # 3/4, 32.5; walk 2/3
    ]
    runs = [[{"clip": c, "source": s, "category": k, "success": ok, "mpjpe_mm": e,
              "mpjpe_root_rel_mm": e, "jerk": 1.0}
             for (c, s, k), (ok, e) in zip(meta, run, strict=True)] for run in table]  # fmt: skip
    rep = summarise_repeats(runs, ["walk"], 0.001)
    assert rep["runs"] == 3 and rep["action_noise"] == 0.001
    assert rep["success_rate"] == {"runs": [0.5, 0.25, 0.75], "min": 0.25, "median": 0.5, "max": 0.75}
    assert rep["mpjpe_mm"]["runs"] == [25.0, 30.0, 32.5] and rep["mpjpe_mm"]["median"] == 30.0
    sub = rep["subset_success_rate"]
    assert sub["runs"] == pytest.approx([2 / 3, 1 / 3, 2 / 3]) and sub["median"] == pytest.approx(2 / 3)
    assert rep["successes"] == {"a (clip 0)": 3, "b": 2, "c": 1, "a (clip 3)": 0}
    assert rep["changing"] == ["b", "c"]
    assert "subset_success_rate" not in summarise_repeats(runs, None, 0.001)
    with pytest.raises(ValueError, match="same clips"):
        summarise_repeats([runs[0], runs[1][::-1]], None, 0.001)


def test_perturbed_policy_draws_fresh_seeded_noise_each_frame():
    """The noise has the asked std, is new every call (not one offset), and the same seed gives the same run."""
    from nap_newton.eval.track import perturbed

    def zero(obs):
        return torch.zeros(2000, 69)

    a, b = perturbed(zero, 0.01, seed=1), perturbed(zero, 0.01, seed=1)
    first, second = a({}), a({})
    assert float(first.std()) == pytest.approx(0.01, rel=0.01) and abs(float(first.mean())) < 1e-4
    assert not torch.equal(first, second)
    assert torch.equal(b({}), first) and torch.equal(b({}), second)
    assert not torch.equal(perturbed(zero, 0.01, seed=2)({}), first)
