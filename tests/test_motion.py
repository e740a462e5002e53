"""Motion library: loaders, retargeting, library file, sampler and quality report."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from nap_newton.geometry.rotations import quat_rotate
from nap_newton.humanoid import spec
from nap_newton.motion.amass import load_amass
from nap_newton.motion.asf_amc import load_amc, load_asf
from nap_newton.motion.bvh import load_bvh
from nap_newton.motion.library import MotionLibrary, save_library
from nap_newton.motion.loaders import load_motion
from nap_newton.motion.quality import Thresholds, library_quality
from nap_newton.motion.retarget import (
    KEYPOINTS,
    BoneMap,
    clip_fk,
    foot_heights,
    ground,
    mirror,
    pose_keypoints,
    resample,
    retarget_skeleton,
)
from nap_newton.motion.skeleton import MotionFormatError, SkeletonMotion

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("NAP_SHARED", ROOT.parent / "shared"))  # ../shared, or where NAP_SHARED says
CMU = SHARED / "motions" / "cmu"
needs_cmu = pytest.mark.skipif(not CMU.is_dir(), reason=f"CMU motions not present at {CMU} (shared data)")


def _amass(tmp_path: Path, frames: int = 40, **overrides) -> Path:
    poses = np.zeros((frames, 156))
    poses[:, 0:3] = [math.pi / 2, 0.0, 0.0]  # AMASS: SMPL's Y-up body turned Z-up
    poses[:, 3 * 18 + 1] = np.linspace(0.0, math.pi / 2, frames)  # left elbow about SMPL's up (y) axis
    trans = np.zeros((frames, 3))
    trans[:, 1] = np.linspace(0.0, 1.0, frames)
    trans[:, 2] = 0.9
    data = {"poses": poses, "trans": trans, "mocap_framerate": np.array(60.0), "betas": np.zeros(16)}
    data.update(overrides)
    path = tmp_path / "clip_poses.npz"
    np.savez(path, **{k: v for k, v in data.items() if v is not None})
    return path


def test_amass_known_rotation_gives_known_positions(tmp_path):
    clip = load_amass(_amass(tmp_path))
    assert clip.fps == 60.0 and clip.num_frames == 40
    pos, rot = clip_fk(clip)
    head, pelvis = spec.BODY_NAMES.index("Head"), 0
    assert (pos[:, head, 2] - pos[:, pelvis, 2] > 0.4).all()  # upright after the Y-up -> Z-up conversion
    elbow = spec.BODY_NAMES.index("L_Elbow")
    dof = clip.dof_pos()
    np.testing.assert_allclose(dof[-1, 3 * (elbow - 1) : 3 * elbow], [0.0, 0.0, math.pi / 2], atol=1e-6)
    # the wrist swings by 90 deg about the elbow's up axis: its offset turns from +y (left) to -x in the elbow frame
    off = spec.OFFSETS[elbow + 1]
    local = torch.tensor([[-off[1], off[0], off[2]]])
    # the elbow's parent (the shoulder) carries the frame: R_elbow = R_shoulder * Rz(90)
    shoulder_rot = torch.from_numpy(rot[-1, elbow - 1 : elbow])
    expect = pos[-1, elbow] + quat_rotate(shoulder_rot, local).numpy()[0]
    np.testing.assert_allclose(pos[-1, elbow + 1], expect, atol=1e-6)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"trans": None}, "trans"),
        ({"poses": np.zeros((40, 10))}, "poses"),
        ({"trans": np.zeros((3, 3))}, "trans"),
        ({"mocap_framerate": None}, "mocap_framerate"),
    ],
)
def test_amass_bad_arrays_name_file_and_field(tmp_path, override, field):
    path = _amass(tmp_path, **override)
    with pytest.raises(MotionFormatError) as e:
        load_amass(path)
    assert str(path) in str(e.value) and field in str(e.value)


_ASF = """:version 1.10
:units
  mass 1.0
  length 1.0
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 0 -1 0
     length 10
     axis 0 0 0  XYZ
    dof rx ry rz
  end
  begin
     id 2
     name lower
     direction 0 -1 0
     length 5
     axis 0 0 0  XYZ
    dof rx
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""


def _amc(rows: list[str]) -> str:
    return ":FULLY-SPECIFIED\n:DEGREES\n" + "\n".join(rows) + "\n"


def test_asf_amc_chain_positions(tmp_path):
    (tmp_path / "s.asf").write_text(_ASF)
    (tmp_path / "s_01.amc").write_text(
        _amc(["1", "root 0 20 0 0 0 0", "upper 0 0 0", "lower 90", "2", "root 0 20 0 0 0 90", "upper 0 0 0", "lower 0"])
    )
    m = load_amc(tmp_path / "s_01.amc", tmp_path / "s.asf", up="+y", forward="+z", fps=30)
    inch = 0.0254
    p = {n: m.positions[:, i] / inch for i, n in enumerate(m.joint_names)}
    # frame 1: upper hangs down 10, lower turned 90 deg about x: from -y to -z (ASF) -> backward (-x here)
    np.testing.assert_allclose(p["upper"][0], [0, 0, 10], atol=1e-9)
    np.testing.assert_allclose(p["lower"][0], [-5, 0, 10], atol=1e-9)
    # frame 2: root turned 90 deg about z (ASF forward axis): the chain swings toward +x (ASF), left here
    np.testing.assert_allclose(p["lower"][1], [0, 15, 20], atol=1e-9)


@pytest.mark.parametrize(
    ("asf_patch", "amc_rows", "needle"),
    [
        (("dof rx\n", "dof rq\n"), ["1", "root 0 0 0 0 0 0"], "unknown dof"),
        (None, ["1", "root 0 0 0 0 0 0", "upper 0 0 0", "lower 0", "2", "root 0 0 0 0 0 0"], "truncated"),
        (None, ["1", "root 0 0 0 0 0 0", "elbow 3"], "bone 'elbow' is not in the skeleton"),
        (None, ["1", "root 0 0 0 0 0 0", "upper 0 0"], "line 5"),
        (("    upper lower\n", "    upper lower\n    lower hand\n"), ["1"], "no bonedata"),
        (None, ["1", "root 0 0 0 0 nan 0"], "line 4: root: not a finite number in 0 0 0 0 nan 0"),
        (None, ["1", "root 0 0 0 0 0 0", "upper inf 0 0"], "line 5: upper: not a finite number"),
    ],
)
def test_asf_amc_errors_name_file_and_line(tmp_path, asf_patch, amc_rows, needle):
    asf = _ASF if asf_patch is None else _ASF.replace(*asf_patch)
    (tmp_path / "s.asf").write_text(asf)
    (tmp_path / "s_01.amc").write_text(_amc(amc_rows))
    with pytest.raises(MotionFormatError) as e:
        load_amc(tmp_path / "s_01.amc", load_asf(tmp_path / "s.asf"))
    msg = str(e.value)
    assert needle in msg and ("s_01.amc" in msg or "s.asf" in msg)


_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Knee
  {
    OFFSET 0 -40 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
0 90 0 0 0 0 0 0 90
"""


def test_bvh_chain_positions(tmp_path):
    (tmp_path / "a.bvh").write_text(_BVH)
    m = load_bvh(tmp_path / "a.bvh", unit_scale=0.01, up="+y", forward="+z")
    assert m.joint_names == ["Hips", "Knee", "Knee_end"] and m.fps == pytest.approx(30.0, rel=1e-4)
    p = {n: m.positions[:, i] for i, n in enumerate(m.joint_names)}
    np.testing.assert_allclose(p["Hips"][0], [0, 0, 0.9], atol=1e-9)
    np.testing.assert_allclose(p["Knee_end"][0], [0, 0, 0.1], atol=1e-9)
    # frame 2: the knee turns 90 deg about x (BVH): the shin goes from -y to -z (BVH), i.e. backward here
    np.testing.assert_allclose(p["Knee_end"][1], [-0.4, 0, 0.5], atol=1e-9)


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        (("Xrotation\n    End", "Xrotaton\n    End"), "unknown channel 'Xrotaton'"),
        (("0 90 0 0 0 0 0 0 90\n", ""), "header says 2 frames, file has 1"),
        (("0 90 0 0 0 0 0 0 90\n", "0 90 0 0 0 0 0 0\n"), "line 20"),
        (("MOTION\n", ""), "line 16: unexpected 'Frames:'"),
        (None, "no MOTION section (truncated file?)"),
        (("0 90 0 0 0 0 0 0 90\n", "0 90 0 0 nan 0 0 0 90\n"), "line 20: frame 1 has a non-finite value (nan)"),
        (("OFFSET 0 -40 0\n    CHANNELS", "OFFSET 0 inf 0\n    CHANNELS"), "OFFSET values are not finite numbers"),
    ],
)
def test_bvh_errors_name_file_and_line(tmp_path, patch, needle):
    (tmp_path / "b.bvh").write_text(_BVH.replace(*patch) if patch else _BVH.split("MOTION")[0])
    with pytest.raises(MotionFormatError) as e:
        load_bvh(tmp_path / "b.bvh")
    assert needle in str(e.value) and "b.bvh" in str(e.value)


def _turn(angles: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle (rad) between the rotations of X-Y-Z hinge triples ``angles`` (..., 3) and quaternions ``q`` (..., 4)."""
    from nap_newton.geometry.rotations import euler_xyz_to_quat

    back = euler_xyz_to_quat(torch.from_numpy(np.asarray(angles, dtype=np.float64))).numpy()
    return 2 * np.arccos(np.clip(np.abs((back * q).sum(-1)), 0.0, 1.0))


def test_retarget_round_trip_reproduces_joint_positions():
    """Retargeting the humanoid's own keypoints reproduces every joint position, whatever the pose, in the frames
    where no joint is near gimbal lock (|cos Y| >= 0.2; there the hinge angles may trade 0.01 rad of a joint's
    rotation for continuity, test_a_knee_wobbling_through_90_degrees_stays_a_hinge: they are checked to that)."""
    from nap_newton.motion.retarget import quat_to_euler_xyz

    g = torch.Generator().manual_seed(0)
    d = torch.float64
    dof = 0.5 * torch.randn(6, 69, generator=g, dtype=d)
    rot = torch.tensor([[0.0, 0.0, 0.3826834, 0.9238795]], dtype=d).repeat(6, 1)
    kp = pose_keypoints(torch.tensor([[0.3, 0.2, 0.9]], dtype=d).repeat(6, 1), rot, dof).numpy()
    clip = retarget_skeleton(
        SkeletonMotion(list(KEYPOINTS), kp, 30.0, "self"), BoneMap("self", {k: k for k in KEYPOINTS})
    )
    kp2 = pose_keypoints(
        torch.from_numpy(clip.root_pos), torch.from_numpy(clip.root_rot), torch.from_numpy(clip.dof_pos())
    ).numpy()
    free = (np.abs(np.cos(quat_to_euler_xyz(clip.local_rot)[..., 1])) >= 0.2).all(-1)
    assert free.sum() >= 4  # this seed: one joint of one frame near lock
    assert np.abs(kp2 - kp)[free].max() < 1e-6
    assert _turn(clip.dof_pos().reshape(6, 23, 3), clip.local_rot).max() < 0.01 + 1e-9


def test_bone_map_errors():
    with pytest.raises(FileNotFoundError, match="shipped maps: character_creator, cmu_asf, cmu_bvh"):
        BoneMap.load("nope")


def test_resample_and_mirror(tmp_path):
    clip = load_amass(_amass(tmp_path))
    r = resample(clip, 30.0)
    assert r.fps == 30.0 and r.num_frames == 20  # 39 frames of 1/60 s -> 0.65 s -> 20 frames at 30 fps
    np.testing.assert_allclose(r.root_pos[1], clip.root_pos[2], atol=1e-12)
    twice = mirror(mirror(r))
    np.testing.assert_allclose(twice.root_pos, r.root_pos)
    np.testing.assert_allclose(twice.local_rot, r.local_rot)
    m = mirror(r)
    elbow_l, elbow_r = spec.BODY_NAMES.index("L_Elbow"), spec.BODY_NAMES.index("R_Elbow")
    dl = r.dof_pos()[:, 3 * (elbow_l - 1) : 3 * elbow_l]
    dr = m.dof_pos()[:, 3 * (elbow_r - 1) : 3 * elbow_r]
    np.testing.assert_allclose(dr, dl * np.array([-1, 1, -1]), atol=1e-9)  # left's motion on the right, reflected


def _walk(tmp_path: Path):
    """A synthetic AMASS clip: the same data on every machine (the CMU walk has tests of its own)."""
    return ground(resample(load_amass(_amass(tmp_path))))


@needs_cmu
def test_cmu_walk_duration_and_speed():
    """02_01.amc holds 343 frames at 120 fps (2.85 s: 86 frames at 30 fps). Its first and last root lines read
    x, z = (10.4194, -30.1003) and (11.0237, 29.4538) ASF units of 1/0.45 inch (Y up): 59.557 units = 3.362 m,
    1.18 m/s. The humanoid's shorter legs walk it a little shorter (retargeting scales the root path to the
    humanoid's leg length): within 10 percent. Planting the stance feet (motion/contacts.py) makes the humanoid
    walk at its own stride, slower still (measured 1.06 m/s), and takes the foot skating (the report's measure:
    the contact point's slip between two frames on the floor) from 0.29 m/s to at most 0.1 m/s (measured 0.015)."""
    from nap_newton.motion.quality import foot_skating
    from nap_newton.motion.retarget import clip_fk

    path = CMU / "asfamc" / "02" / "02_01.amc"
    speeds, skating = [], []
    for plant in (False, True):
        clip = load_motion(path, plant_feet=plant)
        assert clip.num_frames == 86 and clip.fps == 30.0
        speeds.append(np.linalg.norm(clip.root_pos[-1, :2] - clip.root_pos[0, :2]) / clip.duration)
        pos, rot = clip_fk(clip)
        s = foot_skating(torch.from_numpy(pos), torch.from_numpy(rot), clip.fps, 0.02)
        skating.append(float(np.nanmean(s)))
    assert speeds[0] == pytest.approx(1.18, rel=0.10), speeds
    assert 0.8 * speeds[0] < speeds[1] < speeds[0]
    assert skating[0] > 0.25 and skating[1] <= 0.1, skating


def test_a_library_of_an_older_format_is_refused_with_the_rebuild_command(tmp_path):
    """Format 3 could leave a knee on the far hinge branch (X and Z near +-pi) after gimbal lock, format 2 held
    unwrapped hinge angles (past the hinges' +-pi) and format 1 body-origin velocities: loading any of them must
    stop with the command that rebuilds it, not track targets the simulator cannot reach."""
    from nap_newton.motion.library import FORMAT_VERSION

    assert FORMAT_VERSION == 4
    path = tmp_path / "lib.npz"
    save_library([_walk(tmp_path)], path)
    with np.load(path) as z:
        arrays = dict(z)
    arrays["format_version"] = np.array(3)
    old = tmp_path / "old.npz"
    np.savez(old, **arrays)
    with pytest.raises(ValueError, match="library format 3, this code reads 4; rebuild it with scripts/build_motion"):
        MotionLibrary(old)


def test_library_file_and_sampler(tmp_path):
    clip = _walk(tmp_path)
    path = tmp_path / "lib.npz"
    save_library([clip, mirror(clip)], path)
    lib = MotionLibrary(path)
    assert lib.num_clips == 2 and lib.mirrored == [False, True]
    assert lib.total_duration == pytest.approx(2 * clip.duration, rel=1e-6)
    frames = lib.clip(0)
    assert frames["body_pos"].shape == (clip.num_frames, 24, 3)
    ids = torch.tensor([0, 0, 1])
    t = torch.tensor([0.0, 5 / 30, 2 / 30])
    s = lib.state(ids, t)
    torch.testing.assert_close(s.body_pos[1], frames["body_pos"][5])
    torch.testing.assert_close(s.dof_pos[2], lib.clip(1)["dof_pos"][2])
    mid = lib.state(torch.tensor([0]), torch.tensor([5.5 / 30]))
    torch.testing.assert_close(mid.root_pos[0], 0.5 * (frames["root_pos"][5] + frames["root_pos"][6]))
    assert torch.allclose(mid.root_rot.norm(dim=-1), torch.ones(1))
    picks = lib.sample_clips(200, weights=torch.tensor([0.0, 1.0]))
    assert (picks == 1).all()
    times = lib.sample_times(lib.sample_clips(100), end_margin=0.5)
    assert (times >= 0).all() and (times <= lib.clip_duration.max() - 0.5 + 1e-6).all()
    with pytest.raises(FileNotFoundError):
        MotionLibrary(tmp_path / "missing.npz")


def test_usable_clips_keep_the_training_subsets_categories(tmp_path):
    """Three takes described as CMU describes them: "walk, veer left" is a turn (turn's rule comes before walk's),
    "forward jumps" a jump, "sit on high stool, stand up" a sit; a subset of turn and sit keeps clips 0 and 2."""
    import dataclasses

    from nap_newton.motion.quality import usable_clips

    clip = _walk(tmp_path)
    texts = ["walk, veer left", "forward jumps", "sit on high stool, stand up"]
    save_library([dataclasses.replace(clip, description=t) for t in texts], tmp_path / "lib.npz")
    lib = MotionLibrary(tmp_path / "lib.npz")
    assert lib.categories == ["turn", "jump", "sit"]
    assert usable_clips(lib, [], ["turn", "sit"]) == ([0, 2], {})
    assert usable_clips(lib, [])[0] == [0, 1, 2]
    with pytest.raises(ValueError, match=r"no clip in the categories \['climb'\]"):
        usable_clips(lib, [], ["climb"])


def test_library_fk_matches_simulator(tmp_path, scene4):
    clip = _walk(tmp_path)
    path = tmp_path / "lib.npz"
    save_library([clip], path)
    lib = MotionLibrary(path)
    frames = lib.clip(0)
    idx = torch.linspace(0, clip.num_frames - 1, 4).long()
    scene4.reset(torch.arange(4), frames["root_pos"][idx], frames["root_rot"][idx], frames["dof_pos"][idx])
    err = (scene4.body_pos - frames["body_pos"][idx]).norm(dim=-1).max()
    assert err < 1e-3, f"library FK differs from the simulator by {err * 1000:.2f} mm"


@needs_cmu
def test_cmu_walk_feet_on_the_ground():
    for path in (CMU / "asfamc" / "02" / "02_01.amc", CMU / "bvh" / "007" / "007_01.bvh"):
        clip = load_motion(path)
        h = foot_heights(clip)
        assert h.min() > -0.02, f"{path.name}: a foot {-h.min() * 100:.1f} cm under the ground"
        assert np.median(h) < 0.03, f"{path.name}: stance feet float {np.median(h) * 100:.1f} cm"
        travel = np.linalg.norm(clip.root_pos[-1, :2] - clip.root_pos[0, :2])
        assert travel > 2.0  # a walk goes somewhere
        assert np.abs(np.diff(clip.dof_pos(), axis=0)).max() * 30 < 30  # no hinge flips


@needs_cmu
def test_cmu_asf_parses_whole_subject():
    asf = load_asf(CMU / "asfamc" / "02" / "02.asf")
    assert len(asf.bones) == 30 and asf.length_to_m == pytest.approx(0.0254 / 0.45)


def test_quality_report_flags_penetration(tmp_path):
    clip = _walk(tmp_path)
    sunk = ground(clip)
    sunk.root_pos = sunk.root_pos - np.array([0.0, 0.0, 0.06])
    save_library([clip, sunk], tmp_path / "q.npz")
    rows = library_quality(MotionLibrary(tmp_path / "q.npz"), Thresholds())
    assert not any("penetration" in f for f in rows[0].flags)
    assert any("penetration" in f for f in rows[1].flags) and rows[1].penetration_m > 0.05


def test_build_script_names_bad_file(tmp_path):
    (tmp_path / "bad.bvh").write_text(_BVH.replace("Xrotation\n    End", "Xrotaton\n    End"))
    r = subprocess.run(
        [sys.executable, "scripts/build_motion_library.py", str(tmp_path), "--out", str(tmp_path / "l.npz")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "bad.bvh" in r.stderr and "Xrotaton" in r.stderr


def test_bvh_missing_bones_for_the_map_names_file_and_joint(tmp_path):
    (tmp_path / "short.bvh").write_text(_BVH)
    with pytest.raises(MotionFormatError) as e:
        load_motion(tmp_path / "short.bvh", bone_map="cmu_bvh")
    msg = str(e.value)
    assert "short.bvh" in msg and "Hips, Knee" in msg
    # every missing joint at once (cmu_bvh maps 29 keypoints; this rig has only Hips), and the map by name
    assert "bone map 'cmu_bvh': 28 of its joints are not in the skeleton: LeftUpLeg, LeftLeg," in msg


def test_a_guessed_bone_map_says_it_was_guessed(tmp_path):
    """A LaFAN1-like rig (LeftUpLeg, but no LowerBack, LeftToeBase, ...) is taken for CMU's BVH naming by its joint
    names; the error names the guessed map and asks for one of the rig's own."""
    (tmp_path / "rig.bvh").write_text(_BVH.replace("Knee", "LeftUpLeg"))
    with pytest.raises(MotionFormatError) as e:
        load_motion(tmp_path / "rig.bvh")
    msg = str(e.value)
    assert "bone map 'cmu_bvh, guessed from the joint names': 27 of its joints" in msg and "--bone-map" in msg


def _velocity_gap(clip, scene) -> tuple[float, float]:
    """Set 4 worlds to 4 frames of ``clip`` (pose and velocities, as reference-state initialisation does; exact
    frame times, no interpolation between frames) and
    return the largest difference between the simulator's body velocities and the library's (m/s, rad/s)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        save_library([clip], Path(tmp) / "lib.npz")
        lib = MotionLibrary(Path(tmp) / "lib.npz")
    t = torch.tensor([0.2, 0.4, 0.6, 0.8]) * clip.num_frames // 1 / clip.fps  # four library frames
    r = lib.state(torch.zeros(4, dtype=torch.long), t)
    scene.reset(torch.arange(4), r.root_pos, r.root_rot, r.dof_pos, root_lin_vel=r.root_lin_vel,
                root_ang_vel=r.root_ang_vel, dof_vel=r.dof_vel)  # fmt: skip
    lin = (scene.body_lin_vel - r.body_lin_vel).norm(dim=-1).max().item()
    ang = (scene.body_ang_vel - r.body_ang_vel).norm(dim=-1).max().item()
    scene.set_default_pose()
    return lin, ang


def test_library_velocities_are_the_simulators_for_a_spinning_body(tmp_path, scene4):
    """The whole body turns about the vertical at 3 rad/s: every body's centre of mass, 2-20 cm from its frame's
    origin, moves up to 0.6 m/s faster or slower than the origin. The library stores what the simulator reports
    for the root and hinge velocities it holds: every body within 1 mm/s and 1 mrad/s."""
    frames = 61
    poses = np.zeros((frames, 156))
    yaw = 3.0 * np.arange(frames) / 30.0
    # SMPL root: Z-up turn (AMASS Y-up body turned by +90 deg about x), then the yaw about world z
    from nap_newton.geometry.rotations import quat_mul, quat_to_axis_angle, yaw_quat

    up = torch.tensor([math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)], dtype=torch.float64)
    q = quat_mul(yaw_quat(torch.from_numpy(yaw)), up.expand(frames, 4))
    poses[:, 0:3] = quat_to_axis_angle(q).numpy()
    trans = np.zeros((frames, 3))
    trans[:, 2] = 0.9
    path = tmp_path / "spin.npz"
    np.savez(path, poses=poses, trans=trans, mocap_framerate=np.array(30.0))
    lin, ang = _velocity_gap(load_amass(path), scene4)
    assert lin < 1e-3 and ang < 1e-3, (lin, ang)


@needs_cmu
def test_library_velocities_are_the_simulators_on_the_cmu_walk(scene4):
    """02_01 at four times: all 24 bodies' velocities within 1 mm/s and 1 mrad/s of the simulator's (finite
    differences of the body origins were off by up to 1.22 m/s on the shins, 0.34 rad/s in rotation)."""
    lin, ang = _velocity_gap(load_motion(CMU / "asfamc" / "02" / "02_01.amc"), scene4)
    assert lin < 1e-3 and ang < 1e-3, (lin, ang)


@pytest.mark.parametrize(
    "path",
    [
        # Y through +90 deg and on to 126 deg (the X-Y-Z chain's singularity), X and Z drifting
        ((0.3, 1.2, -0.4), (0.2, 1.0, 0.3)),
        # far from it, but where the per-frame smaller-|angle| triple flips to the other branch (X and Z jump by pi)
        ((2.69, -0.11, 1.55), (-0.01, 0.06, 0.57)),
    ],
)
def test_a_hinge_crossing_the_singularity_comes_out_continuous(path):
    """Rotations made from smooth X-Y-Z angles over 30 frames decompose into angles that stay continuous (at most
    0.1 rad per frame; the true rates are under 0.04) and reproduce every rotation (near lock, within 0.01 rad)."""
    from nap_newton.geometry.rotations import euler_xyz_to_quat
    from nap_newton.motion.retarget import euler_xyz_sequence

    t = np.linspace(0.0, 1.0, 31)[:, None]
    truth = np.array(path[0]) + np.array(path[1]) * t
    q = euler_xyz_to_quat(torch.from_numpy(truth)).numpy()[:, None]
    out = euler_xyz_sequence(q)[:, 0]
    assert np.abs(np.diff(out, axis=0)).max() < 0.1
    turn = _turn(out, q[:, 0])  # the same rotations (up to sign)
    near = np.abs(np.cos(truth[:, 1])) < 0.2
    assert turn[~near].max() < 1e-6 and np.max(turn[near], initial=0.0) < 0.01 + 1e-9  # exact; near lock, to 0.01


def test_a_knee_wobbling_through_90_degrees_stays_a_hinge():
    """A knee flexing 1.2 -> 2.0 rad over 30 frames (through the X-Y-Z chain's lock at 90 degrees) whose shin
    wobbles 0.01 rad about X and Z, alternating frame to frame (marker noise). The exact decomposition swings X and
    Z by up to 1.3 rad near 90 degrees; the hinge angles stay within 0.06 rad of the truth's X = Z = 0, Y within
    0.01 of the flexion, and every triple within the 0.01 rad tolerance of its rotation."""
    from nap_newton.geometry.rotations import euler_xyz_to_quat, quat_mul
    from nap_newton.motion.retarget import euler_xyz_sequence

    y = np.linspace(1.2, 2.0, 31)
    knee = euler_xyz_to_quat(torch.from_numpy(np.stack((0 * y, y, 0 * y), -1)))
    sign = np.where(np.arange(31) % 2 == 0, 0.01, -0.01)
    q = quat_mul(knee, euler_xyz_to_quat(torch.from_numpy(np.stack((sign, 0 * y, sign), -1)))).numpy()[:, None]
    out = euler_xyz_sequence(q)[:, 0]
    assert np.abs(out[:, [0, 2]]).max() < 0.06
    assert np.abs(out[:, 1] - y).max() < 0.01
    assert _turn(out, q[:, 0]).max() < 0.01 + 1e-9


def test_a_knee_extending_through_90_degrees_reads_as_flexion_not_as_the_far_branch():
    """Six frames of a CMU run's right knee (127_19, frames 0-5, as the 2026-12-17 library held them), flexing
    0.62 -> 1.62 rad and back to 1.42 through the lock. On hinge travel alone the whole stretch came out on the far
    branch, X and Z near +-pi and Y = pi - flexion ((2.99, 2.52, -3.07) at frame 0: the same rotation as
    (-0.15, 0.62, 0.07)); with the pull toward the zero pose the first three frames read as the flexion they are
    (Y 0.62, 0.92, 1.29, below 90 degrees) and no frame has X or Z beyond 1.1 rad."""
    from nap_newton.motion.retarget import euler_xyz_sequence

    q = np.array([
        [-0.060176, 0.308510, 0.009049, 0.949273],
        [-0.057052, 0.443101, -0.005124, 0.894640],
        [-0.050622, 0.601002, -0.012661, 0.797543],
        [-0.044009, 0.700244, -0.016353, 0.712358],
        [-0.042646, 0.718011, -0.017033, 0.694515],
        [-0.047387, 0.652486, -0.014555, 0.756178],
    ])  # fmt: skip
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    out = euler_xyz_sequence(q[:, None])[:, 0]
    np.testing.assert_allclose(out[:3, 1], [0.62, 0.92, 1.29], atol=0.01)
    assert np.abs(out[:, [0, 2]]).max() < 1.1
    assert _turn(out, q).max() < 0.01 + 1e-9


def test_a_hinge_passing_180_degrees_takes_the_other_branch_inside_the_limits():
    """The hinges stop at +-pi. X going 2.9 -> 3.4 rad (past pi) with Y = 0.3, Z = 0.2 is the same rotation as
    X - pi (-0.24 -> 0.26), Y = pi - 0.3, Z = 0.2 - pi: continuous and inside the limits all along, so that is
    the decomposition (unwrapping the first branch would leave the limits; wrapping it would jump 2 pi)."""
    from nap_newton.geometry.rotations import euler_xyz_to_quat
    from nap_newton.motion.retarget import euler_xyz_sequence

    a = np.linspace(2.9, 3.4, 26)
    truth = np.stack((a, np.full_like(a, 0.3), np.full_like(a, 0.2)), -1)
    q = euler_xyz_to_quat(torch.from_numpy(truth)).numpy()[:, None]
    out = euler_xyz_sequence(q)[:, 0]
    expected = np.stack((a - np.pi, np.full_like(a, np.pi - 0.3), np.full_like(a, 0.2 - np.pi)), -1)
    np.testing.assert_allclose(out, expected, atol=1e-9)


def test_hinge_swings_and_rotation_jumps_are_told_apart():
    """At Y = 90 deg, Rx(a) Ry(pi/2) Rz(c) = Rx(a + c) Ry(pi/2) (Ry(pi/2) turns z onto x): going from
    (0, pi/2, 0) to (1.2, pi/2, -1.2) swings two hinges by 1.2 rad without turning the joint (a swing); then to
    (2.5, pi/2, -1.2) the joint turns 1.3 rad about x (a jump)."""
    from nap_newton.motion.quality import hinge_jumps

    dof = torch.zeros(3, 69, dtype=torch.float64)
    dof[:, 1] = np.pi / 2
    dof[1, 0], dof[1, 2] = 1.2, -1.2
    dof[2, 0], dof[2, 2] = 2.5, -1.2
    assert hinge_jumps(dof) == (1, 1)


@pytest.mark.parametrize("x", ["1e30", "2000"])  # a corrupt value; 2000 inches in 1/120 s is 6096 m/s
def test_an_absurd_root_translation_is_refused_by_name(tmp_path, x):
    """Issue 28.8: a body faster than 50 m/s between two frames is not motion capture: refused, naming the file,
    the frames and the speed, before retargeting (it would otherwise reach the report as "foot skating")."""
    from nap_newton.motion.loaders import load_motion

    (tmp_path / "s.asf").write_text(_ASF)
    rows = ["1", "root 0 20 0 0 0 0", "upper 0 0 0", "lower 0", "2", f"root {x} 20 0 0 0 0", "upper 0 0 0", "lower 0"]
    (tmp_path / "s_01.amc").write_text(_amc(rows))
    with pytest.raises(MotionFormatError, match=r"s_01\.amc: root translation: moves at .* m/s from frame 0 "
                       r"to 1 \(over 50 m/s: not human motion"):  # fmt: skip
        load_motion(tmp_path / "s_01.amc", asf=tmp_path / "s.asf")
    # a walk at 1.5 m/s passes the same check: 1.5 m/s x (1/120 s) = 0.0125 m = 0.49 inch per frame
    rows[5] = "root 0.49 20 0 0 0 0"
    (tmp_path / "s_01.amc").write_text(_amc(rows))
    from nap_newton.motion.skeleton import check_speed

    m = load_amc(tmp_path / "s_01.amc", tmp_path / "s.asf", up="+y", forward="+z", fps=120)
    check_speed("s_01.amc", m.positions, m.fps, "root")  # no error


@needs_cmu
def test_a_flipped_toe_in_a_cmu_take_is_bridged_when_loading():
    """39_05.amc (walk): retargeted and resampled, the right toe (joint 7) turns by 3.11 rad from frame 39 to 40
    and back to 41 (a flip by ~pi, found by inspection, 2026-12-20). Loaded, its largest step anywhere in the
    clip is under 1.5 rad, and frame 40 is within 0.2 rad of frame 39 (a toe turns a few degrees in a frame)."""
    from nap_newton.geometry.rotations import quat_angle, quat_normalize
    from nap_newton.motion.retarget import despike

    skel = load_asf(CMU / "asfamc" / "39" / "39.asf")
    bm = BoneMap.load("cmu_asf")
    raw = resample(retarget_skeleton(load_amc(CMU / "asfamc" / "39" / "39_05.amc", skel, bm.up, bm.forward), bm))
    q = quat_normalize(torch.from_numpy(raw.local_rot[:, 7]))
    assert quat_angle(q[39], q[40]) > 3.0 and quat_angle(q[40], q[41]) > 3.0
    assert despike(raw) is not raw
    clip = load_motion(CMU / "asfamc" / "39" / "39_05.amc")
    q = quat_normalize(torch.from_numpy(clip.local_rot[:, 7]))
    assert quat_angle(q[1:], q[:-1]).max() < 1.5
    assert quat_angle(q[39], q[40]) < 0.2
