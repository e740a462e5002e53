"""Terrains: seeding, difficulty mapping, height-map values, resting on stairs, curriculum, spec errors."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from nap_newton.config import ConfigError
from nap_newton.humanoid.features import humanoid_fk, lowest_points
from nap_newton.terrain.curriculum import TerrainCurriculum
from nap_newton.terrain.generator import generate
from nap_newton.terrain.heightmap import TerrainSensor, add_terrain, window_offsets
from nap_newton.terrain.spec import SubTerrainCfg, TerrainCfg, load_terrain_cfg

ROOT = Path(__file__).resolve().parents[1]


def _single(kind: str, **params) -> TerrainCfg:
    return TerrainCfg(
        name=kind,
        tile_size=4.0,
        num_levels=1,
        num_columns=1,
        horizontal_scale=0.1,
        border=1.0,
        platform=1.0,
        curriculum=False,
        sub_terrains={"t": SubTerrainCfg(kind, 1.0, {k: [v, v] for k, v in params.items()})},
    )


def test_same_seed_same_terrain_other_seed_differs():
    cfg = load_terrain_cfg(ROOT / "terrains/nap_uneven.yaml")
    a, b, c = generate(cfg, 3), generate(cfg, 3), generate(cfg, 4)
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)  # rough slopes and blocks are random
    assert a.heights.shape == c.heights.shape


def test_difficulty_maps_linearly_to_parameters():
    cfg = load_terrain_cfg(ROOT / "terrains/nap_uneven.yaml")
    t = generate(cfg, 0)
    cols = t.column_types
    stairs = cols.index("stairs_up")
    blocks = cols.index("discrete_blocks")
    first, last = t.tile_params[0], t.tile_params[cfg.num_levels - 1]
    assert first[stairs] == {"step_height": 0.02, "step_width": 0.40}
    assert last[stairs] == {"step_height": pytest.approx(0.18), "step_width": pytest.approx(0.30)}
    assert last[blocks]["block_height"] == pytest.approx(0.12) and first[blocks]["block_size"] == 1.0
    mid = t.tile_params[2][cols.index("smooth_slope")]["slope_deg"]
    assert mid == pytest.approx(10.0)  # level 2 of 5 = difficulty 0.5
    assert cols.count("smooth_slope") == 5 and cols.count("rough_slope") == 3 and cols.count("discrete_blocks") == 2


@pytest.fixture(scope="module")
def slope_sensor():
    t = generate(_single("smooth_slope", slope_deg=20.0), 0)
    return t, TerrainSensor(t, 3, "cpu")


def test_height_map_matches_analytic_slope(slope_sensor):
    t, sensor = slope_sensor
    cx, cy, top = t.origins[0, 0]
    # characters at (rotated) positions on the slope; analytic height of a pyramid face: top - tan(a) * (d - p/2)
    centre = torch.tensor([[cx + 1.2, cy, 1.5], [cx, cy - 1.0, 1.4], [cx - 0.8, cy + 0.2, 1.3]])
    heading = torch.tensor([0.0, math.pi / 2, 2.0])
    root_z = torch.tensor([1.0, 1.1, 0.9])
    hm = sensor.height_map(centre, root_z, heading).clone()
    assert hm.shape == (3, 1024)
    off = torch.as_tensor(window_offsets())
    c, s = torch.cos(heading)[:, None], torch.sin(heading)[:, None]
    x = centre[:, :1] + c * off[:, 0] - s * off[:, 1]
    y = centre[:, 1:2] + s * off[:, 0] + c * off[:, 1]
    cheb = torch.maximum((x - cx).abs(), (y - cy).abs())
    analytic = top - math.tan(math.radians(20.0)) * (cheb.clamp(min=0.5) - 0.5)
    inside = (cheb < 1.95) & ((x - cx).abs() - (y - cy).abs()).abs().gt(0.15)  # off the tile edge and the ridges
    err = (hm - (analytic - root_z[:, None]))[inside].abs().max()
    assert err < 1e-4, err


def test_height_map_matches_analytic_stairs():
    t = generate(_single("stairs_up", step_height=0.1, step_width=0.4), 0)
    sensor = TerrainSensor(t, 1, "cpu")
    cx, cy, _ = t.origins[0, 0]
    hm = sensor.height_map(torch.tensor([[cx, cy, 0.0]]), torch.tensor([0.0]), torch.tensor([0.0]))[0]
    off = window_offsets()
    cheb = np.maximum(np.abs(off[:, 0]), np.abs(off[:, 1]))
    analytic = -0.1 * np.floor((2.0 - np.maximum(cheb, 0.5)) / 0.4)
    # on the treads, away from the one-cell risers of the grid
    on_tread = np.abs(((2.0 - cheb) / 0.4) - np.round((2.0 - cheb) / 0.4)) > 0.3
    np.testing.assert_allclose(hm.numpy()[on_tread], analytic[on_tread], atol=1e-5)
    assert on_tread.sum() > 300


def test_humanoids_come_to_rest_on_stair_treads():
    from nap_newton.sim.scene import Scene, SceneCfg

    t = generate(_single("stairs_down", step_height=0.15, step_width=0.4), 0)
    scene = Scene(SceneCfg(num_envs=4, ground_plane=False), add_static=lambda b: add_terrain(b, t))
    sensor = TerrainSensor(t, 4, "cpu")
    cx, cy, _ = t.origins[0, 0]
    # centres of the flat part of two treads (on a 0.1 m grid each riser is a 0.1 m ramp: |u| in 0.8..0.9 and
    # 1.2..1.3 rise, 0.9..1.2 and 1.3..1.6 are flat), along both axes and both signs
    xy = torch.tensor([[cx + 1.45, cy], [cx - 1.05, cy], [cx, cy + 1.45], [cx, cy - 1.05]])
    rot = torch.tensor([[0.0, 0.0, 0.0, 1.0]]).repeat(4, 1)
    dof = torch.zeros(4, 69)
    pos, brot = humanoid_fk(torch.zeros(4, 3), rot, dof)
    ground = sensor.heights(xy)
    root = torch.cat((xy, (ground + 0.02 - lowest_points(pos, brot).min(1).values)[:, None]), 1)
    scene.reset(torch.arange(4), root, rot, dof)
    for _ in range(15):  # 0.5 s: dropped 2 cm, landed, settled
        scene.step()
    feet = [3, 4, 7, 8]
    low = lowest_points(scene.body_pos, scene.body_rot)[:, feet]
    under = sensor.heights(scene.body_pos[:, feet, :2])
    gap = low - under
    assert gap.min() > -0.02, f"a foot sank {-gap.min() * 100:.1f} cm into the stairs"
    assert gap.min(dim=1).values.max() < 0.01, "a character is not standing on the tread"
    torch.testing.assert_close(scene.root_pos[:, 2] - ground, torch.full((4,), 0.934), atol=0.01, rtol=0)


def test_promotion_and_demotion():
    cfg = load_terrain_cfg(ROOT / "terrains/nap_uneven.yaml")
    t = generate(cfg, 0)
    cur = TerrainCurriculum(t, 4, torch.device("cpu"))
    assert cur.max_level == 0 and (cur.levels == 0).all()
    ids = torch.arange(4)
    yes, no = True, False
    cur.update(ids, torch.tensor([yes, yes, no, no]))
    assert (cur.levels == 0).all()  # nothing unlocked yet
    cur.record_returns(torch.full((50,), 60.0))
    assert cur.max_level == 1
    cur.update(ids, torch.tensor([yes, yes, no, no]))
    assert cur.levels.tolist() == [1, 1, 0, 0]
    cur.record_returns(torch.full((200,), 150.0))
    assert cur.max_level == 4
    for _ in range(5):
        cur.update(ids, torch.tensor([yes, no, yes, no]))
    assert cur.levels.tolist() == [4, 0, 4, 0]  # promoted to the top, demoted to the bottom
    assert cur.level_fraction(ids).tolist() == pytest.approx([1.0, 0.2, 1.0, 0.2])  # (level + 1) / 5 levels
    origins = cur.origins(ids)
    np.testing.assert_allclose(origins[0].numpy(), t.origins[4, int(cur.columns[0])], atol=1e-6)
    log = cur.log()
    assert float(log["/terrain/level_4_fraction"]) == 0.5


def test_a_held_tile_type_spreads_worlds_over_its_columns_and_stays():
    """nap_uneven's 20 columns by its proportions [0.25, 0.15, 0.25, 0.25, 0.1]: smooth 0-4, rough 5-7, stairs up
    8-12, stairs down 13-17, blocks 18-19. Held on blocks level 2, seven worlds take columns 18, 19, 18, ... and
    keep them (and the level) whatever their episodes say."""
    t = generate(load_terrain_cfg(ROOT / "terrains/nap_uneven.yaml"), 0)
    cur = TerrainCurriculum(t, 7, torch.device("cpu"))
    cur.hold(2, "discrete_blocks")
    assert cur.columns.tolist() == [18, 19, 18, 19, 18, 19, 18] and (cur.levels == 2).all()
    cur.record_returns(torch.full((200,), 150.0))  # everything unlocked
    cur.update(torch.arange(7), torch.tensor([True, False] * 3 + [True]))
    assert cur.columns.tolist() == [18, 19, 18, 19, 18, 19, 18] and (cur.levels == 2).all()
    cur.hold(0, "stairs_up")
    assert cur.columns.tolist() == [8, 9, 10, 11, 12, 8, 9]


def test_a_point_is_on_a_worlds_tile_by_the_grid_of_the_generator():
    """nap_uneven: 4 m border, 8 m tiles, tile (level r, column c) spans x in 4 + 8 r, y in 4 + 8 c. Held on stairs
    up level 3, world 0 takes column 8 (x 28-36 m, y 68-76 m), world 1 column 9 (y 76-84 m)."""
    t = generate(load_terrain_cfg(ROOT / "terrains/nap_uneven.yaml"), 0)
    cur = TerrainCurriculum(t, 2, torch.device("cpu"))
    cur.hold(3, "stairs_up")
    on = [cur.on_own_tile(torch.tensor(xy)).tolist() for xy in (
        [[32.0, 72.0], [32.0, 75.9]],  # both in column 8: world 1 is not on its tile
        [[36.1, 72.0], [32.0, 76.1]],  # world 0 on level 4's tile, world 1 on its own
        [[28.1, 68.1], [27.9, 80.0]],  # just inside; world 1 just short of level 3
    )]  # fmt: skip
    assert on == [[True, False], [False, True], [True, False]]


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        (("type: stairs_up", "type: stairs_sideways"), "sub_terrains.stairs_up.type: unknown type 'stairs_sideways'"),
        (("proportion: 0.1", "proportion: 0.2"), "proportions must sum to 1, they sum to 1.1"),
        (("step_height: [0.02, 0.18]", "step_height: [-0.02, 0.18]"), "stairs_up.params.step_height: must not be neg"),
        (("tile_size: 8.0", "tile_sise: 8.0"), "unknown config key 'tile_sise'"),
        (("slope_deg: [0.0, 20.0]\n  rough", "slope: [0.0, 20.0]\n  rough"), "unknown parameter(s) ['slope']"),
        (("slope_deg: [0.0, 20.0]\n  rough", "slope_deg: [0, 90]\n  rough"), "slopes must lie within +-60 degrees"),
        (("block_size: [1.0, 0.6]", "block_size: [9.0, 0.6]"), "block_size: must fit in a tile (8 m), got [9.0, 0.6]"),
        # 48 m x 168 m at 1e-4 m
        (("horizontal_scale: 0.1", "horizontal_scale: 0.0001"), "horizontal_scale: 0.0001 m gives a 8.06e+11-sample"),
        (("platform: 1.5", "platform: 12.0"), "platform: must fit in a tile (8 m), got 12.0"),
    ],
)
def test_malformed_spec_names_the_field(tmp_path, patch, needle):
    text = (ROOT / "terrains/nap_uneven.yaml").read_text()
    assert patch[0] in text
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace(*patch, 1))
    with pytest.raises(ConfigError) as e:
        load_terrain_cfg(path)
    assert needle in str(e.value) and str(path) in str(e.value)


def test_generate_script_writes_mesh_heightfield_and_preview(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "scripts/generate_terrain.py",
            "--config",
            "terrains/flat.yaml",
            "--seed",
            "1",
            "--out",
            str(tmp_path),
            "--mesh-format",
            "obj",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    import trimesh
    from PIL import Image

    mesh = trimesh.load(tmp_path / "flat_seed1.obj")
    assert len(mesh.faces) > 0 and mesh.bounds[1, 0] == pytest.approx(12.0)
    z = np.load(tmp_path / "flat_seed1_heightfield.npz")
    assert z["heights"].shape == (121, 121)
    assert Image.open(tmp_path / "flat_seed1_preview.png").size[0] > 50


def test_stand_on_terrain_env_spawns_on_tiles():
    """A task without terrain code runs on a terrain: worlds spawn on their tiles' platforms."""
    from conftest import stand_cfg
    from nap_newton.compose import build_env

    cfg, tcfg = stand_cfg(num_envs=2, push_velocity=0.0, height_map=True)
    cfg.env.terrain = "terrains/nap_uneven.yaml"
    cfg.runner.obs_groups = {"actor": ["policy", "height_map"], "critic": ["critic", "height_map"]}
    env = build_env("stand", cfg, tcfg, "cpu")
    fe = env.unwrapped.frame_env
    spawn = fe.spawn_points(torch.arange(2))
    torch.testing.assert_close(fe.scene.root_pos[:, :2], spawn[:, :2])
    _, _, done, _ = env.step(torch.zeros(2, 69))
    assert not done.any()
    hm = fe.height_map()
    assert hm.shape == (2, 1024) and (hm < 0).all()  # the ground is below the root everywhere around
    obs = env.get_observations()
    torch.testing.assert_close(obs["height_map"], hm)  # the opt-in observation group
    # the sensor overwrites its buffer on every call: what rsl-rl holds must be a copy, or the previous step's
    # observation would change under it (here: after the pelvis is lifted 0.5 m, every height drops by 0.5)
    kept = obs["height_map"].clone()
    lifted = fe.scene.root_pos.clone()
    lifted[:, 2] += 0.5
    fe.scene.reset(torch.arange(2), lifted, fe.scene.root_rot.clone(), fe.scene.dof_pos.clone())
    later = env.get_observations()["height_map"]
    torch.testing.assert_close(obs["height_map"], kept)
    assert (later < kept - 0.4).all()
    from nap_newton.rl.runner import make_runner

    runner = make_runner(env, cfg, None, "cpu")  # rsl-rl builds its networks over both groups
    assert runner.alg.get_policy().obs_dim == 358 + 1024
