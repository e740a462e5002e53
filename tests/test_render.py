"""Headless rendering: the character shows where its body projects, videos have the expected frames,
a missing GL library says how to install it (and leaves simulation working), trajectories survive a save/load
and a real rollout records."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import nap_newton.render  # noqa: F401  (before mujoco: picks the GL backend)
from nap_newton.humanoid.features import humanoid_fk
from nap_newton.render.renderer import RenderBackendError, TrajectoryRenderer, configure_backend, write_video
from nap_newton.render.trajectory import Marker, Trajectory


def _standing(frames: int, x_offset: float = 0.0) -> Trajectory:
    root = torch.tensor([[x_offset, 0.0, 0.94]]).repeat(frames, 1)
    root[:, 0] += torch.linspace(0, 0.3, frames)
    pos, rot = humanoid_fk(root, torch.tensor([[0.0, 0.0, 0.0, 1.0]]).repeat(frames, 1), torch.zeros(frames, 69))
    return Trajectory(pos.numpy(), rot.numpy(), 30.0, [Marker("goal", np.tile([1.0, 1.0, 0.5], (frames, 1)))])


def test_character_pixels_differ_from_background():
    traj = _standing(3)
    r = TrajectoryRenderer([traj], width=160, height=120)
    with_char = r.frame(0)
    r.trajs[0] = Trajectory(traj.body_pos + np.array([0.0, 0.0, -50.0]), traj.body_rot, 30.0, traj.markers)
    r._look = [None]
    empty = r.frame(0)
    r.close()
    assert with_char.shape == (120, 160, 3) and with_char.dtype == np.uint8
    diff = np.abs(with_char.astype(int) - empty.astype(int)).sum(-1) > 30
    # the camera looks at the pelvis: the body covers the image centre column, and nothing at the corners
    assert diff[30:100, 70:90].mean() > 0.3, "no character at the image centre"
    assert diff[:8, :8].mean() == 0 and diff[:8, -8:].mean() == 0


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_has_expected_frames(tmp_path, suffix):
    traj = _standing(7)
    r = TrajectoryRenderer([traj, _standing(5)], width=96, height=64)  # two panels; the shorter holds its end
    frames = list(r.frames())
    r.close()
    assert len(frames) == 7 and frames[0].shape == (64, 192, 3)
    path = write_video(frames, tmp_path / f"v{suffix}")
    if suffix == ".gif":
        from PIL import Image

        assert Image.open(path).n_frames == 7
    else:
        import imageio.v2 as imageio

        assert sum(1 for _ in imageio.get_reader(path)) == 7


def test_missing_gl_library_says_how_to_install(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(RenderBackendError, match="apt-get install libosmesa6"):
        configure_backend(find_library=lambda name: None)


def test_missing_gl_library_leaves_simulation_working():
    """Without libOSMesa, importing the renderer must not break `import mujoco` (i.e. every Scene)."""
    import subprocess
    import sys

    code = (
        "import ctypes.util, os; ctypes.util.find_library = lambda name: None; "
        "os.environ.pop('MUJOCO_GL', None); os.environ.pop('DISPLAY', None); "
        "import nap_newton.render, mujoco; assert 'MUJOCO_GL' not in os.environ, os.environ['MUJOCO_GL']; "
        "from nap_newton.render.renderer import RenderBackendError, configure_backend\n"
        "try:\n configure_backend()\nexcept RenderBackendError as e:\n print('hint:', e)"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "apt-get install libosmesa6" in out.stdout


def test_trajectory_roundtrip(tmp_path):
    traj = _standing(4)
    traj.save(tmp_path / "t.npz")
    back = Trajectory.load(tmp_path / "t.npz")
    np.testing.assert_allclose(back.body_pos, traj.body_pos)
    np.testing.assert_allclose(back.body_rot, traj.body_rot, atol=2e-3)  # float16 rotations
    assert back.markers[0].name == "goal" and back.fps == 30.0
    with pytest.raises(ValueError, match="must be"):
        Trajectory(np.zeros((3, 5, 3)), np.zeros((3, 5, 4)))


def test_play_records_a_rollout(tmp_path):
    from nap_newton.cli.play import main as play_main
    from nap_newton.cli.train import main as train_main

    run = tmp_path / "run"
    assert train_main(["--task", "stand", "--num-envs", "2", "--max-iterations", "1", "--run-dir", str(run)]) == 0
    out = tmp_path / "rollout.npz"
    assert (
        play_main(
            [
                "--task",
                "stand",
                "--checkpoint",
                str(run),
                "--episodes",
                "2",
                "--num-envs",
                "2",
                "--record",
                str(out),
                "--record-seconds",
                "0.5",
            ]
        )
        == 0
    )
    traj = Trajectory.load(out)
    assert traj.num_frames == 15 and traj.body_pos[0, 0, 2] > 0.5
    # a recording longer than an episode lengthens the episodes: 0.5 s at 30 fps is 15 frames, not the 0.3 s
    # episode's 9 (the recording stops when world 0's episode ends)
    short = tmp_path / "short.yaml"
    short.write_text("env: {episode_length_s: 0.3}\n")
    args = ["--task", "stand", "--checkpoint", str(run), "--overlay", str(short), "--episodes", "1"]
    assert play_main([*args, "--record", str(out), "--record-seconds", "0.5"]) == 0
    assert Trajectory.load(out).num_frames == 15


def test_terrain_is_drawn():
    from nap_newton.terrain.generator import generate
    from nap_newton.terrain.spec import SubTerrainCfg, TerrainCfg

    cfg = TerrainCfg(
        name="s",
        tile_size=4.0,
        num_levels=1,
        num_columns=1,
        border=1.0,
        curriculum=False,
        sub_terrains={"t": SubTerrainCfg("stairs_up", 1.0, {"step_height": [0.2, 0.2], "step_width": [0.4, 0.4]})},
    )
    terrain = generate(cfg, 0)
    traj = _standing(1, x_offset=3.0)
    traj.body_pos[..., 1] += 3.0
    flat = TrajectoryRenderer([traj], width=96, height=64).frame(0)
    stairs = TrajectoryRenderer([traj], width=96, height=64, terrain=terrain).frame(0)
    lower = np.abs(flat.astype(int) - stairs.astype(int)).sum(-1)[40:, :] > 30  # the ground part of the image
    assert lower.mean() > 0.05, "the stairs do not show"


def test_scenery_boxes_round_trip_and_are_drawn(tmp_path):
    """The sofa task's boxes travel in the trajectory file and show up in the rendering: a box next to the
    character changes pixels that are background without it."""
    from nap_newton.envs.tasks.sit import SitCfg, sofa_boxes

    traj = _standing(2)
    boxes = np.array([(*c, *h) for c, h in sofa_boxes(SitCfg())], dtype=np.float32)
    assert boxes.shape == (4, 6)
    traj.boxes = boxes + np.array([1.0, 0, 0, 0, 0, 0], np.float32)  # 1 m in front of the character
    traj.save(tmp_path / "t.npz")
    back = Trajectory.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(back.boxes, traj.boxes)
    plain = _standing(2)
    frames = []
    for t in (back, plain):
        r = TrajectoryRenderer([t], width=160, height=120)
        frames.append(r.frame(0))
        r.close()
    with_box, without = frames
    assert (np.abs(with_box.astype(int) - without.astype(int)).sum(-1) > 30).mean() > 0.02
