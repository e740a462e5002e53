"""NaP on uneven terrain: the split policy (proprioception to the main MLP, height map and task inputs through a
task MLP), goals on the terrain's surface, and a two-iteration terrain run with its evaluation on the CPU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from nap_newton.rl.models import TaskEncoderMLPModel

GROUPS = {"actor": ["proprio", "task", "height_map"], "critic": ["proprio", "task", "height_map"]}


def _obs(n: int = 4, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {"proprio": torch.randn(n, 10, generator=g), "task": torch.randn(n, 3, generator=g),
         "height_map": torch.randn(n, 16, generator=g)},
        batch_size=[n],
    )  # fmt: skip


def _model() -> TaskEncoderMLPModel:
    torch.manual_seed(0)
    return TaskEncoderMLPModel(_obs(), GROUPS, "actor", 5, [32, 16], "swish", False, None,
                               task_groups=["task", "height_map"], task_hidden_dims=[24, 8])  # fmt: skip


def test_task_mlp_takes_the_height_map_and_task_inputs():
    model = _model()
    assert model.task_mlp[0].in_features == 3 + 16 and model.task_mlp[-2].out_features == 8
    assert model.mlp[0].in_features == 10 + 8  # proprioception plus the task MLP's output
    obs = _obs()
    base = model(obs)
    other = obs.clone()
    other["height_map"] = other["height_map"] + 0.5  # another terrain under the character
    assert not torch.allclose(model(other), base)
    with torch.no_grad():  # route check: without the task MLP the height map cannot matter
        for m in model.task_mlp:
            if isinstance(m, torch.nn.Linear):
                m.weight.zero_()
                m.bias.zero_()
    torch.testing.assert_close(model(other), model(obs))
    moved = obs.clone()
    moved["proprio"] = moved["proprio"] + 0.5
    assert not torch.allclose(model(moved), model(obs))  # proprioception goes around it


def test_the_exported_policy_acts_as_the_model(tmp_path):
    """``as_onnx`` (export_controller.py's policy) on the groups concatenated in ``obs_groups`` order gives the
    model's deterministic action, normaliser and split included, in eager torch and through onnxruntime."""
    ort = pytest.importorskip("onnxruntime")
    torch.manual_seed(0)
    dist = {"class_name": "GaussianDistribution", "init_std": 0.37, "learn_std": False}
    model = TaskEncoderMLPModel(_obs(), GROUPS, "actor", 5, [32, 16], "swish", True, dist,
                                task_groups=["task", "height_map"], task_hidden_dims=[24, 8])  # fmt: skip
    stats = _obs(64, seed=1)
    for g in ("proprio", "task", "height_map"):
        stats[g] = stats[g] * 3.0 + 2.0  # a normaliser far from the identity
    model.update_normalization(stats)
    obs = _obs(6, seed=2)
    want = model(obs).detach()
    flat = torch.cat([obs[g] for g in GROUPS["actor"]], dim=-1)
    exported = model.as_onnx().eval()
    from nap_newton.deploy.export import quiet_exporter

    with torch.no_grad(), quiet_exporter():
        torch.testing.assert_close(exported(flat), want)
        path = tmp_path / "policy.onnx"
        torch.onnx.export(exported, (flat,), path, input_names=["obs"], output_names=["actions"], dynamo=True,
                          external_data=False, dynamic_shapes=({0: torch.export.Dim("batch", min=1)},))  # fmt: skip
    got = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"obs": flat.numpy()})[0]
    np.testing.assert_allclose(got, want.numpy(), atol=2e-5, rtol=0)


def test_task_groups_must_be_some_of_the_groups():
    with pytest.raises(ValueError, match="must be some, not all"):
        TaskEncoderMLPModel(_obs(), GROUPS, "actor", 5, [8], "swish", task_groups=["terrain"])


def test_goals_lie_on_the_terrain_surface():
    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.tasks.goal import GoalCfg, GoalTask
    from nap_newton.sim.scene import SceneCfg

    cfg = EnvCfg(scene=SceneCfg(num_envs=4, device="cpu", use_graph=False), terrain="terrains/nap_uneven.yaml")
    fe = FrameEnv(cfg, GoalTask, GoalCfg(height_map=True))
    for _ in range(2):
        fe.reset(torch.arange(4))
        above = fe.task.goal[:, 2] - fe.ground_height(fe.task.goal[:, :2])
        assert bool(((above >= 0.9 - 1e-5) & (above <= 0.92 + 1e-5)).all()), above
    sx, sy = fe.terrain.size  # a goal drawn beyond the field's edge is moved inside it
    edge = fe.on_terrain(torch.tensor([[-3.0, 2.0], [sx + 5.0, sy + 1.0], [4.0, 4.0]]))
    torch.testing.assert_close(edge, torch.tensor([[0.5, 2.0], [sx - 0.5, sy - 0.5], [4.0, 4.0]]))
    obs = fe.observations()
    assert obs["height_map"].shape == (4, 1024) and obs["task"].shape == (4, 3) and obs["proprio"].shape == (4, 358)


@pytest.fixture(scope="module")
def terrain_run(prior_setup, tmp_path_factory):
    """NaP far goal on the uneven terrain trained two iterations (tiny networks, the tests' tiny prior)."""
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    tmp = tmp_path_factory.mktemp("terrain_nap")
    cfg = tmp / "nap.yaml"
    cfg.write_text(
        f"base: {root / 'nap_terrain_goal.yaml'}\naction:\n  prior: {prior_setup['prior']}\n"
        f"  latent: {prior_setup['latent']}\n  schedule: full_sequence\nrunner:\n  num_steps_per_env: 4\n"
        "actor:\n  hidden_dims: [64, 32]\n  task_hidden_dims: [32, 16]\n"
        "critic:\n  hidden_dims: [64, 32]\n  task_hidden_dims: [32, 16]\n"
    )
    run = tmp / "run"
    args = ["--task", "goal", "--config", str(cfg), "--num-envs", "2", "--max-iterations", "2", "--run-dir", str(run)]
    assert train_main(args) == 0
    return {"cfg": cfg, "run": run, "tmp": tmp}


def test_two_iterations_of_terrain_nap_then_evaluation(terrain_run):
    import json

    from nap_newton.cli.play import main as play_main

    out = terrain_run["tmp"] / "eval.json"
    assert play_main(["--task", "goal", "--config", str(terrain_run["cfg"]), "--checkpoint", str(terrain_run["run"]),
                      "--episodes", "2", "--num-envs", "2", "--out", str(out)]) == 0  # fmt: skip
    stats = json.loads(out.read_text())
    assert stats["episodes"] == 2
    cells = [c for levels in stats["success_by_terrain"].values() for c in levels.values()]
    assert sum(c["episodes"] for c in cells) == 2
    # held on one tile, episode after episode: every episode is on level 4 of the stairs up (training would
    # have started at level 0 on random columns, and moved the worlds after each episode)
    held = ["--episodes", "4", "--num-envs", "2", "--tile", "stairs_up:4", "--out", str(out)]
    assert play_main(["--task", "goal", "--config", str(terrain_run["cfg"]), "--checkpoint", str(terrain_run["run"]),
                      *held]) == 0  # fmt: skip
    stats = json.loads(out.read_text())
    assert stats["tile"] == "stairs_up:4" and list(stats["success_by_terrain"]) == ["stairs_up"]
    assert {lv: c["episodes"] for lv, c in stats["success_by_terrain"]["stairs_up"].items()} == {"4": 4}
    # the results table gives it the paper's terrain row and a breakdown by tile
    from nap_newton.cli.results_table import main as table_main

    results = terrain_run["tmp"] / "results"
    results.mkdir(exist_ok=True)
    (results / "nap_terrain_goal.json").write_text(out.read_text())
    assert table_main(["--results", str(results), "--out", str(results / "results.md")]) == 0
    text = (results / "results.md").read_text()
    rate = stats["success_by_terrain"]["stairs_up"]["4"]["success_rate"]
    assert f"| far goal (terrain) | NaP | {stats['success_rate']:.3f} |" in text
    assert "| far goal (terrain) | raw PPO |" not in text  # no terrain baseline is listed before it exists
    assert "| far goal (terrain) | 1788 | 0.86 | — | 900M | PULSE 0.966 at jerk 2830 |" in text  # Table 4
    share = stats["success_by_terrain"]["stairs_up"]["4"]["on_start_tile"]
    assert 0.0 < share <= 1.0 and stats["metrics"]["on_start_tile"] == pytest.approx(share)  # all on one tile type
    assert f"| type | level 4 |\n|---|---|\n| stairs_up | {rate:.2f} (4, {share:.0%} on tile) |" in text


def test_a_terrain_controller_exports_and_walks_the_terrain(terrain_run, capsys):
    """The exported terrain controller reads proprioception, task inputs and the height map (358 + 3 + 1024
    numbers) in the layout's order and gives the training-time layer's latents for a terrain observation; the
    standalone player walks it on the run's terrain."""
    import json

    pytest.importorskip("onnxruntime")
    from nap_newton.cli.export_controller import main as export_main
    from nap_newton.cli.play_exported import main as play_exported_main
    from nap_newton.compose import load_policy, load_train_cfg
    from nap_newton.deploy.player import ExportedController, player_env

    out = terrain_run["tmp"] / "exported"
    assert export_main(["--task", "goal", "--config", str(terrain_run["cfg"]), "--checkpoint",
                        str(terrain_run["run"]), "--out", str(out)]) == 0  # fmt: skip
    layout = json.loads((out / "controller.json").read_text())
    assert layout["obs_dim"] == 1385 and layout["obs_groups"] == ["proprio", "task", "height_map"]
    assert layout["env"]["terrain"] == "terrains/nap_uneven.yaml"
    assert "height map (1024)" in layout["chunk.onnx"]["inputs"]["obs"]

    cfg, tcfg = load_train_cfg("goal", terrain_run["cfg"])
    cfg.num_envs = 1
    loaded = load_policy("goal", cfg, tcfg, "cpu", terrain_run["run"] / "model_1.pt")
    policy, env = loaded.policy, loaded.env
    # level 0 is flat: vary the heights, so that feeding the groups in another order changes the action
    obs = {k: v.clone() for k, v in env.observations().items()}
    bumps = torch.randn(obs["height_map"].shape, generator=torch.Generator().manual_seed(0))
    obs["height_map"] = obs["height_map"] + 0.3 * bumps
    with torch.inference_mode():
        env.layer.begin_chunk(policy(obs), env.frame_env)  # an episode's first chunk: no real frame yet
    ctrl = ExportedController(out)
    got = ctrl.chunk_graph.run(None, {"obs": ctrl.policy_input({g: obs[g] for g in ctrl.groups}),
                                      "history": ctrl.history, "real_frames": ctrl.real})[0]  # fmt: skip
    np.testing.assert_allclose(got, env.layer.latents.numpy(), atol=2e-5, rtol=0)
    assert player_env(ctrl, 0.3).terrain.cfg.name == "nap_uneven"  # the player walks the run's terrain
    # a held tile: nap_uneven's 20 columns are 5 smooth slopes, 3 rough, then stairs up (columns 8-12); level 3's
    # stairs-up tile centre is (4 + 3 x 8 + 4, 4 + 8 x 8 + 4) = (32, 72) m (border 4, tiles 8 m)
    fe = player_env(ctrl, 0.3, ("stairs_up", 3))
    np.testing.assert_allclose(fe.scene.root_pos[0, :2].numpy(), [32.0, 72.0], atol=1e-4)
    fe.end_episodes(torch.tensor([0]), torch.tensor([True]), torch.zeros(1))  # a fall would demote it in training
    np.testing.assert_allclose(fe.scene.root_pos[0, :2].numpy(), [32.0, 72.0], atol=1e-4)
    with pytest.raises(ValueError, match="'lava' is not in this terrain"):
        player_env(ctrl, 0.3, ("lava", 1))
    with pytest.raises(ValueError, match=r"level 5 is outside 0..4"):
        player_env(ctrl, 0.3, ("stairs_up", 5))
    capsys.readouterr()
    assert play_exported_main(["--controller", str(out), "--seconds", "0.3", "--waypoints", "1,0",
                               "--tile", "stairs_down:2"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "[play] goal: 9 frames in" in printed and "on stairs_down level 2" in printed  # 0.3 s at 30 frames/s
    assert play_exported_main(["--controller", str(out), "--seconds", "0.3", "--tile", "stairs_down"]) == 2
    assert "expected 'TYPE:LEVEL'" in capsys.readouterr().err


def test_the_share_of_an_episode_on_its_start_tile_counts_the_frames_it_lived():
    """Held on stairs up level 3 (world 0: x 28-36 m, y 68-76 m; world 1: y 76-84 m). World 0 is on its tile for
    frames 1 and 2 of 4, then on level 4's tile: 0.5. World 1 is off its tile for its two frames, then ends
    (alive false) and is carried back onto its tile, which must not count: 0.0. A new episode starts at zero."""
    from types import SimpleNamespace

    from nap_newton.eval.episodes import TileMeter
    from nap_newton.terrain.curriculum import TerrainCurriculum
    from nap_newton.terrain.generator import generate
    from nap_newton.terrain.spec import load_terrain_cfg

    root = Path(__file__).resolve().parents[1]
    cur = TerrainCurriculum(generate(load_terrain_cfg(root / "terrains/nap_uneven.yaml"), 0), 2, torch.device("cpu"))
    cur.hold(3, "stairs_up")
    fe = SimpleNamespace(num_envs=2, device=torch.device("cpu"), curriculum=cur, scene=SimpleNamespace())
    meter = TileMeter(fe)
    meter.start(torch.arange(2))
    for (x0, y0), (x1, y1), alive in (((32, 72), (32, 72), [1, 1]), ((33, 70), (32, 73), [1, 1]),
                                      ((37, 72), (32, 80), [1, 0]), ((37, 72), (32, 80), [1, 0])):  # fmt: skip
        fe.scene.root_pos = torch.tensor([[x0, y0, 0.9], [x1, y1, 0.9]], dtype=torch.float32)
        meter.observe(fe, torch.tensor(alive, dtype=torch.bool))
    assert meter.take(torch.arange(2)).tolist() == [0.5, 0.0]
    meter.start(torch.tensor([0]))
    meter.observe(fe, torch.tensor([True, False]))
    assert meter.take(torch.arange(2)).tolist() == [0.0, 0.0]  # world 0's new episode: one frame, off its tile


def test_success_is_broken_down_by_terrain_type_and_level():
    from nap_newton.eval.episodes import summarise_episodes

    def rec(i, ok, t, lv, on_tile):
        return {"world": i, "index": 0, "success": ok, "failed": not ok, "diverged": False, "length_s": 1.0,
                "return": 1.0, "jerk": 10.0, "fell_reference": not ok, "terrain_type": t,
                "terrain_level": lv, "on_start_tile": on_tile}  # fmt: skip

    out = summarise_episodes([rec(0, True, "stairs_up", 0, 1.0), rec(1, False, "stairs_up", 0, 0.5),
                              rec(2, True, "smooth_slope", 2, 0.25)], 3, 1.0)  # fmt: skip
    assert out["success_by_terrain"] == {
        "smooth_slope": {"2": {"success_rate": 1.0, "episodes": 1, "on_start_tile": 0.25}},
        "stairs_up": {"0": {"success_rate": 0.5, "episodes": 2, "on_start_tile": 0.75}},
    }
    assert out["metrics"] == {"on_start_tile": pytest.approx(0.5833333)}  # the tile is not averaged as a metric


@pytest.mark.parametrize("task", ["goal", "reach"])
def test_the_curriculum_moves_worlds_by_the_tasks_verdict_on_real_episodes(task):
    """Issue 27.2: world 0 reaches its target (its pelvis goal, or its right hand's, placed where they are) and is
    promoted; world 1's target is out of reach, its episode fails by the task's rule, and it is demoted. A hand
    target lies within a metre: by distance walked, neither world would ever move."""
    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.tasks.goal import GoalCfg, GoalTask
    from nap_newton.envs.tasks.reach import HAND, ReachCfg, ReachTask
    from nap_newton.sim.scene import SceneCfg

    torch.manual_seed(0)  # standing starts are drawn at random (some lurch 0.8 m in 20 frames): fix the draw
    # the zero pose, which zero PD targets hold (from the rest pose the arms would swing up and carry the hand away)
    cfg_cls = GoalCfg if task == "goal" else ReachCfg
    cls, tcfg = (GoalTask if task == "goal" else ReachTask), cfg_cls(height_map=True, pose="zero")
    fe = FrameEnv(EnvCfg(scene=SceneCfg(num_envs=2, device="cpu", use_graph=False), terrain="terrains/nap_uneven.yaml"),
                  cls, tcfg)  # fmt: skip
    cur, ids = fe.curriculum, torch.arange(2)
    cur.record_returns(torch.full((300,), 150.0))  # every level unlocked
    cur.levels[:] = 2
    fe.reset(ids)
    t = fe.task
    if task == "goal":
        t.goal[0] = fe.scene.root_pos[0]
        t.goal[1] = fe.scene.root_pos[1] + torch.tensor([5.0, 0.0, 0.0])
    else:
        t.target[0] = fe.scene.body_pos[0, HAND]
        t.target[1] = fe.scene.body_pos[1, HAND] + torch.tensor([0.0, 0.0, 3.0])
    zero = torch.zeros(2, 69)
    for _ in range(20):  # 0.67 s standing: longer than either hold (0.5 s, 0.2 s)
        fe.step_frame(zero)
    failed = torch.tensor([False, False])  # nobody fell: the verdict is the task's
    assert t.success(ids, failed).tolist() == [True, False]
    fe.end_episodes(ids, failed, torch.zeros(2))
    assert cur.levels.tolist() == [3, 1]
    if task == "goal":  # the far end of the goal distance follows the level: 6 x 4/5 and 6 x 2/5 m
        far = torch.zeros(2)
        for _ in range(30):
            fe.reset(ids)
            d = (t.goal[:, :2] - fe.scene.root_pos[:, :2]).norm(dim=-1)
            far = torch.maximum(far, d)
        assert float(far[0]) <= 4.8 + 1e-4 and float(far[1]) <= 2.4 + 1e-4
        assert float(far[0]) > 2.4  # level 3 draws beyond level 1's reach


def test_the_terrain_evaluation_plays_every_level_not_the_curriculums_first():
    """eval_terrain.yaml turns the curriculum off: 32 worlds start on all five levels of nap_uneven (with it, every
    world starts on level 0, which is flat) and draw a new level after each episode instead of being demoted."""
    from nap_newton.compose import load_train_cfg
    from nap_newton.envs.base import FrameEnv
    from nap_newton.envs.tasks.goal import GoalTask
    from nap_newton.sim.scene import SceneCfg

    cfg, tcfg = load_train_cfg("goal", "rsl_configs/nap_terrain_goal.yaml", ["rsl_configs/eval_terrain.yaml"])
    assert cfg.env.terrain_curriculum is False
    cfg.env.scene = SceneCfg(num_envs=32, device="cpu", use_graph=False)
    fe = FrameEnv(cfg.env, GoalTask, tcfg)
    ids = torch.arange(32)
    assert sorted(set(fe.curriculum.levels.tolist())) == [0, 1, 2, 3, 4]
    before = fe.curriculum.levels.clone()
    fe.end_episodes(ids, torch.ones(32, dtype=torch.bool), torch.zeros(32))  # every episode failed
    after = fe.curriculum.levels
    assert sorted(set(after.tolist())) == [0, 1, 2, 3, 4] and not torch.equal(after, before)
    np.testing.assert_allclose(fe.spawn_xy.numpy(), fe.curriculum.origins(ids)[:, :2].numpy())
