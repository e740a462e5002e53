"""The four NaP tasks: rewards worked out by hand from the paper's equations (constants in
../shared/specs/nap_method.md), success rules firing on exactly the frame the spec says, the sofa's placement and
collision. States are set directly (``scene.reset`` with chosen poses and velocities), no physics needed except
where a test says so."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from nap_newton.envs.base import EnvCfg, FrameEnv
from nap_newton.envs.registry import get_task
from nap_newton.envs.tasks.common import hold_frames
from nap_newton.geometry.rotations import yaw_quat
from nap_newton.humanoid import spec
from nap_newton.sim.scene import SceneCfg

N = 4


def frame_env(task: str, **task_kw) -> FrameEnv:
    entry = get_task(task)
    cfg = EnvCfg(scene=SceneCfg(num_envs=N, device="cpu", use_graph=False, nconmax=160))
    return FrameEnv(cfg, entry.task_cls, entry.cfg_cls(**task_kw))


@pytest.fixture(scope="module")
def goal_env():
    return frame_env("goal")


def place(fe: FrameEnv, yaw: list[float], lin_vel=None, ang_vel=None, height: float = 1.0) -> None:
    """Every world's pelvis at (0, 0, height) facing ``yaw``, zero pose, the given root velocities."""
    ids = torch.arange(N)
    root = torch.tensor([[0.0, 0.0, height]]).repeat(N, 1)
    rot = yaw_quat(torch.tensor(yaw))
    fe.scene.reset(ids, root, rot, torch.zeros(N, spec.NUM_DOFS), lin_vel, ang_vel)


def test_hold_lengths_in_frames():
    assert hold_frames(0.5, 1 / 30) == 15  # far goal, sofa
    assert hold_frames(0.2, 1 / 30) == 6  # hand reaching


def test_goal_reward_terms_by_hand(goal_env):
    fe, task = goal_env, goal_env.task
    yaw = [0.3, 0.0, math.pi / 2, 0.0]
    lin = torch.tensor([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ang = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.4], [0.0, 0.0, 2.0]])
    place(fe, yaw, lin, ang)
    task.hold.reset(torch.arange(N))
    task.goal[:] = torch.tensor(
        [
            [0.0, 0.0, 1.0],  # at the pelvis, moving at 0.5 m/s (below the 0.6 threshold)
            [7.0, 0.0, 1.0],  # 7 m straight ahead at 1 m/s: beyond 6 m, no stability penalty
            [0.0, -2.0, 1.0],  # 2 m behind (facing +y)
            [0.0, 1.0, 1.0],  # 1 m to the left, spinning at 2 rad/s
        ]
    )
    r = task.reward()
    # location (1 - 0.05 - 0.35) exp(-4 d) (alpha1 4.0, flat ground);
    # orientation 0.05 x (1 within 0.3 m, else exp(2 (cos - 1)));
    # stability -0.35 beta (0.05 v [v > 0.6] + 0.15 w [w > 0.5]), beta 2 inside 1.2 m, 1 inside 6 m
    expected_loc = [0.6, 0.6 * math.exp(-28.0), 0.6 * math.exp(-8.0), 0.6 * math.exp(-4.0)]
    expected_ori = [0.05, 0.05, 0.05 * math.exp(-4.0), 0.05 * math.exp(-2.0)]
    expected_stab = [0.0, 0.0, -0.35 * 1.0 * 0.05 * 1.0, -0.35 * 2.0 * 0.15 * 2.0]
    assert r["location"].tolist() == pytest.approx(expected_loc, abs=1e-6)
    assert r["orientation"].tolist() == pytest.approx(expected_ori, abs=1e-6)
    assert r["stability"].tolist() == pytest.approx(expected_stab, abs=1e-6)
    assert r["success"].tolist() == [0.0] * N
    assert [round(v, 6) for v in expected_stab] == [0.0, 0.0, -0.0175, -0.21]


def test_goal_success_fires_on_the_fifteenth_frame_held(goal_env):
    fe, task = goal_env, goal_env.task
    place(fe, [0.0] * N)
    task.hold.reset(torch.arange(N))
    task.done[:] = False
    task.goal[:] = torch.tensor([[0.0, 0.0, 1.0], [0.29, 0.0, 1.0], [0.31, 0.0, 1.0], [0.0, 0.0, 1.0]])
    fired = []
    for frame in range(1, 17):
        if frame == 8:  # world 3 steps out of the goal for one frame: its 0.5 s start again
            task.goal[3, 0] = 1.0
        elif frame == 9:
            task.goal[3, 0] = 0.0
        r = task.reward()
        fired.append((r["success"] / 100.0).tolist())
        if frame == 15:
            assert task.completed().tolist() == [True, True, False, False]
    assert [f[0] for f in fired].index(1.0) == 14  # the 15th frame (0.5 s at 30 Hz)
    assert sum(f[0] for f in fired) == 1.0  # once
    assert [f[1] for f in fired] == [f[0] for f in fired]  # 0.29 m is inside 0.3 m
    assert sum(f[2] for f in fired) == 0.0  # 0.31 m never
    assert sum(f[3] for f in fired) == 0.0  # broken at frame 8: would fire at frame 23
    assert task.success(torch.arange(N), torch.zeros(N, dtype=torch.bool)).tolist() == [True, True, False, False]


def test_goal_sampling_follows_the_config():
    fe = frame_env("goal", goal_distance=(5.0, 5.0), goal_angle_deg=45.0)
    task = fe.task
    for _ in range(3):
        fe.reset(torch.arange(N))
        offset = task.goal[:, :2] - fe.scene.root_pos[:, :2]
        assert offset.norm(dim=-1).tolist() == pytest.approx([5.0] * N, abs=1e-5)
        facing = task.task_obs()  # goal in the heading frame: x forward
        bearing = torch.atan2(facing[:, 1], facing[:, 0])
        assert bool((bearing.abs() <= math.radians(45.0) + 1e-4).all())
        assert bool(((task.goal[:, 2] >= 0.9) & (task.goal[:, 2] <= 0.92)).all())


def test_goal_progress_is_how_much_nearer_on_the_ground_the_pelvis_ended():
    """Goals 5 m ahead (the evaluation's distance): a pelvis moved 2 m toward its goal has progressed 2 m, one
    moved 1 m away -1 m, one moved 3 m sideways sqrt(25 + 9) - 5 farther, one left in place 0, whatever the goal's
    height. A waypoint set later (set_goals) counts from where the pelvis is then."""
    fe = frame_env("goal", goal_distance=(5.0, 5.0), goal_angle_deg=0.0)
    task = fe.task
    fe.reset(torch.arange(N))
    start, goal = fe.scene.root_pos.clone(), task.goal.clone()
    ahead = (goal[:, :2] - start[:, :2]) / 5.0  # unit vectors toward the goals
    side = torch.stack((-ahead[:, 1], ahead[:, 0]), dim=-1)
    moved = start.clone()
    moved[0, :2] += 2.0 * ahead[0]
    moved[1, :2] -= 1.0 * ahead[1]
    moved[2, :2] += 3.0 * side[2]
    moved[:, 2] = 0.5  # crouched: the height does not count
    fe.scene.reset(torch.arange(N), moved, fe.scene.root_rot.clone(), torch.zeros(N, spec.NUM_DOFS))
    progress = task.metrics(torch.arange(N))["goal_progress"]
    assert progress.tolist() == pytest.approx([2.0, -1.0, 5.0 - math.sqrt(34.0), 0.0], abs=1e-4)
    task.set_goals(torch.tensor([0]), moved[:1, :2] + torch.tensor([[0.0, 4.0]]))
    assert task.metrics(torch.tensor([0]))["goal_progress"].tolist() == pytest.approx([0.0], abs=1e-5)


def test_reach_reward_and_hold():
    fe = frame_env("reach", one_target=True)
    task = fe.task
    place(fe, [0.0] * N)
    task.hold.reset(torch.arange(N))
    task.hits[:] = 0
    hand = fe.scene.body_pos[:, spec.BODY_NAMES.index("R_Hand")].clone()
    task.target[:] = hand + torch.tensor([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.31]])
    r = task.reward()
    assert r["location"].tolist() == pytest.approx([1.0, math.exp(-1.0), math.exp(-0.6), math.exp(-0.62)], abs=1e-5)
    fired = [r["success"].tolist()]
    for _ in range(6):
        fired.append(task.reward()["success"].tolist())
    # 0.2 s = 6 frames: worlds 0 and 2 (0.3 m is inside) fire on the 6th frame, once; 0.31 m and 0.5 m never
    assert [f[0] for f in fired] == [0, 0, 0, 0, 0, 100.0, 0]
    assert [f[2] for f in fired] == [f[0] for f in fired]
    assert sum(f[1] + f[3] for f in fired) == 0.0
    assert task.success(torch.arange(N), torch.zeros(N, dtype=torch.bool)).tolist() == [True, False, True, False]


def test_reach_targets_are_replaced_when_reached_or_out_of_time():
    fe = frame_env("reach", target_interval_s=(0.1, 0.1))  # 3 frames
    task = fe.task
    fe.reset(torch.arange(N))
    first = task.target.clone()
    task.reached[:] = torch.tensor([True, False, False, False])
    fe.frame_count[:] = torch.tensor([1, 1, 3, 2])  # world 2's time is up
    task.pre_frame()
    moved = (task.target - first).norm(dim=-1) > 0
    assert moved.tolist() == [True, False, True, False]
    assert task.misses.tolist() == [0, 0, 1, 0]
    rel = task.target[:, :2] - fe.scene.root_pos[:, :2]
    assert bool((rel.norm(dim=-1) <= 1.0 + 1e-6).all())
    assert bool(((task.target[:, 2] >= 0.4) & (task.target[:, 2] <= 2.0)).all())


def test_velocity_reward_by_hand():
    fe = frame_env("velocity")
    task = fe.task
    lin = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.5], [0.0, 0.0, 0.0]])
    place(fe, [0.0, 0.0, 0.0, math.pi], lin)
    task.direction[:] = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    task.speed[:] = torch.tensor([2.0, 1.0, 2.0, 0.0])
    r = task.reward()
    total = (r["velocity"] + r["heading"]).tolist()
    # world 0: aligned (e = 0, lambda = 0), |gap| = 1: exp(-0.25)
    # world 1: target heading at 90 deg: align 0.5, e 0.5, lambda 0.5 / 0.55; |gap| = 1
    lam = 0.5 / 0.55
    # world 2: aligned, the vertical velocity does not count: gap 0 -> 1
    # world 3: facing away (align 0, e 1, lambda 1 / 1.05), target speed 0, at rest: (1 - lambda) x 1 + 0
    lam3 = 1.0 / 1.05
    expected = [math.exp(-0.25), (1 - lam) * math.exp(-0.25) + lam * 0.5, 1.0, 1.0 - lam3]
    assert total == pytest.approx(expected, abs=1e-5)
    assert [round(v, 5) for v in expected] == [0.7788, 0.52535, 1.0, 0.04762]


def test_velocity_error_counts_only_after_the_transition():
    fe = frame_env("velocity", transition_frames=2)
    task = fe.task
    place(fe, [0.0] * N, torch.tensor([[1.0, 0.0, 0.0]] * N))
    task.direction[:] = torch.tensor([[1.0, 0.0]] * N)
    task.speed[:] = torch.tensor([2.0, 1.0, 0.0, 3.0])
    task.err_sum[:] = 0.0
    task.err_frames[:] = 0
    for frame in range(1, 6):  # frames 1..5; 3, 4 and 5 count
        fe.frame_count[:] = frame
        if frame <= 2:
            task.speed[0] = 10.0  # the transition's error is left out
        else:
            task.speed[0] = 2.0
        task.reward()
    m = task.metrics(torch.arange(N))
    assert m["velocity_error"].tolist() == pytest.approx([1.0, 0.0, 1.0, 2.0], abs=1e-6)


def test_sofa_placement_reward_and_success_region():
    fe = frame_env("sit")
    task = fe.task
    for _ in range(3):
        fe.reset(torch.arange(N))
        obs = task.task_obs()
        # the seat centre in the heading frame: straight behind, 0.95-1.05 m (to within what the start's
        # 0.02 rad tilt noise does to the heading)
        sofa = obs[:, 3:6]
        assert bool(((sofa[:, 0] <= -0.95 + 5e-3) & (sofa[:, 0] >= -1.05 - 5e-3)).all())
        assert sofa[:, 1].abs().max().item() < 5e-3
        facing = obs[:, 6:8]  # the sofa's front in the heading frame: within +-30 deg of forward
        assert bool((torch.atan2(facing[:, 1], facing[:, 0]).abs() <= math.radians(30.0) + 1e-4).all())
    target = task.target[0]
    assert target[:2].tolist() == pytest.approx([-0.05, 0.0])
    ids = torch.arange(N)
    root = target.expand(N, 3) + torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.14, 0.0, 0.05], [0.16, 0.0, 0.0]])
    fe.scene.reset(ids, root, yaw_quat(torch.zeros(N)), torch.zeros(N, spec.NUM_DOFS))
    task.hold.reset(ids)
    task.done[:] = False
    r = task.reward()["location"].tolist()
    assert r == pytest.approx([1.0, math.exp(-1.5), math.exp(-15 * math.hypot(0.14, 0.05)), math.exp(-2.4)], abs=1e-5)
    for _ in range(14):
        task.reward()
    assert task.success(ids, torch.zeros(N, dtype=torch.bool)).tolist() == [True, True, True, False]


def test_sofa_is_solid_in_every_world():
    """A character dropped 0.3 m above the seat comes to rest on it, in every world."""
    fe = frame_env("sit")
    ids = torch.arange(N)
    root = torch.tensor([[0.0, 0.0, 0.42 + spec.PELVIS_HEIGHT + 0.3]]).repeat(N, 1)
    fe.scene.reset(ids, root, yaw_quat(torch.zeros(N)), torch.zeros(N, spec.NUM_DOFS))
    for _ in range(30):
        fe.scene.pd_targets.zero_()
        fe.scene.step()
    from nap_newton.humanoid.features import lowest_points

    low = lowest_points(fe.scene.body_pos, fe.scene.body_rot).amin(dim=1)
    assert bool((low > 0.40).all()), low  # on the cushion (0.42 m), not through it to the floor


@pytest.mark.parametrize("task", ["goal", "sit"])
def test_two_iterations_of_nap_training_then_evaluation(prior_setup, tmp_path, task):
    """The shipped NaP config (BoundPPO, LayerNorm MLPs, the nap layer) with the tests' tiny prior and latent
    model: two PPO iterations, then the generic evaluation of the checkpoint, end to end on the CPU."""
    import json

    from nap_newton.cli.play import main as play_main
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    cfg = tmp_path / "nap.yaml"
    cfg.write_text(
        f"base: {root / get_task(task).config}\naction:\n  prior: {prior_setup['prior']}\n"
        f"  latent: {prior_setup['latent']}\n  chunk: 4\nrunner:\n  num_steps_per_env: 4\n"
        "actor:\n  hidden_dims: [64, 32, 32]\ncritic:\n  hidden_dims: [64, 32, 32]\n"
        # 3 worlds x 4 steps = 2 mini-batches of 6 in training; the evaluation at 2 worlds (8 samples) makes no
        # update and must not be refused for it
        "algorithm:\n  mini_batch_size: 6\n"
    )
    run = tmp_path / "run"
    args = ["--task", task, "--config", str(cfg), "--num-envs", "3", "--max-iterations", "2", "--run-dir", str(run)]
    assert train_main(args) == 0
    ledger = json.loads((run / "training.json").read_text())
    assert ledger["iterations"] == 2 and ledger["env_frames"] == 2 * 3 * 4 * 4
    out = tmp_path / "eval.json"
    rc = play_main(["--task", task, "--config", str(cfg), "--checkpoint", str(run), "--episodes", "3",
                    "--num-envs", "2", "--out", str(out), "--fps-batches", "1,2"])  # fmt: skip
    assert rc == 0
    stats = json.loads(out.read_text())
    assert stats["episodes"] == 3 and stats["task"] == task and stats["num_envs"] == 2
    assert [row["num_envs"] for row in stats["speed"]] == [1, 2]
    assert stats["action"] == "nap" and stats["training"]["env_frames"] == 96
    # the results table reads it as NaP's row for the task, with the device, checkpoint and training samples
    from nap_newton.cli.results_table import main as table_main

    results = tmp_path / "results"
    results.mkdir()
    (results / f"nap_{task}.json").write_text(out.read_text())
    assert table_main(["--results", str(results), "--out", str(tmp_path / "results.md")]) == 0
    lines = (tmp_path / "results.md").read_text().splitlines()
    mine = next(line for line in lines if "| NaP |" in line and "not evaluated" not in line)
    fps1 = stats["speed"][0]["frames_per_s"]
    falls = f"| {stats['failed']} / {stats['fell_reference']} of 3 |"
    assert f"| {stats['success_rate']:.3f} {falls}" in mine
    # 2 iterations x 3 worlds x 4 decisions = 24 MDP steps (the paper's samples), of 4 frames each
    assert f"| {fps1:.1f} | cpu | model_1.pt | 96 frames (24 MDP steps of 4)" in mine


@pytest.mark.parametrize("method", ["raw", "latent"])
def test_baselines_train_two_iterations_and_evaluate_on_the_paper_distribution(prior_setup, tmp_path, method):
    """Raw PPO (identity layer) and latent PPO (residual on the learned prior's mean) on the far-goal task with
    the NaP PPO settings; evaluated with the paper's far-goal overlay (goals at 5 m)."""
    import json

    from nap_newton.cli.play import main as play_main
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    cfg = tmp_path / "b.yaml"
    action = f"  checkpoint: {prior_setup['latent']}\n" if method == "latent" else "  chunk: 1\n"
    base = root / f"{method}_goal.yaml"
    cfg.write_text(
        f"base: {base}\naction:\n{action}runner:\n  num_steps_per_env: 4\n"
        "actor:\n  hidden_dims: [32, 16]\ncritic:\n  hidden_dims: [32, 16]\n"
    )
    loaded, _ = load_train_cfg("goal", cfg)
    assert loaded.action["name"] == ("identity" if method == "raw" else "latent") and "prior" not in loaded.action
    run = tmp_path / "run"
    assert train_main(["--task", "goal", "--config", str(cfg), "--num-envs", "2", "--max-iterations", "2",
                       "--run-dir", str(run)]) == 0  # fmt: skip
    out = tmp_path / "eval.json"
    overlay = str(root / "eval_goal.yaml")
    assert play_main(["--task", "goal", "--config", str(cfg), "--overlay", overlay, "--checkpoint", str(run),
                      "--episodes", "2", "--num-envs", "2", "--out", str(out)]) == 0  # fmt: skip
    stats = json.loads(out.read_text())
    assert stats["episodes"] == 2


def test_overlay_sets_the_paper_goal_distribution():
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    _, tcfg = load_train_cfg("goal", root / "raw_goal.yaml", [root / "eval_goal.yaml"])
    assert tcfg.goal_distance == (5.0, 5.0) and tcfg.goal_angle_deg == 45.0
    cfg, tcfg = load_train_cfg("reach", None, [root / "eval_reach.yaml"])
    assert tcfg.one_target and cfg.env.episode_length_s == 2.0 and cfg.action["name"] == "nap"


def test_waypoints_advance_when_reached_and_the_episode_goes_on():
    from nap_newton.eval.commands import WaypointCommander, parse_points

    fe = frame_env("goal")
    task = fe.task
    start = fe.scene.root_pos[:, :2].clone()
    WaypointCommander(fe, parse_points("1,0 2,0.5"))
    torch.testing.assert_close(task.goal[:, :2], start + torch.tensor([1.0, 0.0]))
    fe.frame_count[:] = 5
    task.reached = torch.tensor([True, False, True, False])
    assert not bool(task.completed().any())  # waypoints: reaching one does not end the episode
    fe.frame_hooks[-1](fe)
    expected = start + torch.tensor([[2.0, 0.5], [1.0, 0.0], [2.0, 0.5], [1.0, 0.0]])
    torch.testing.assert_close(task.goal[:, :2], expected)
    fe.frame_hooks[-1](fe)  # the last waypoint stays
    torch.testing.assert_close(task.goal[:, :2], expected)
    with pytest.raises(ValueError, match="x,y x,y"):
        parse_points("1;2")


def test_velocity_commands_follow_their_times():
    from nap_newton.eval.commands import VelocityCommander, parse_velocities

    fe = frame_env("velocity")
    task = fe.task
    fe.frame_count[:] = 0
    VelocityCommander(fe, parse_velocities("0:1,0 0.5:0,2"))
    torch.testing.assert_close(task.target_velocity, torch.tensor([[1.0, 0.0]] * N))
    fe.frame_count[:] = torch.tensor([14, 15, 16, 300])  # 0.5 s is frame 15 at 30 Hz
    fe.frame_hooks[-1](fe)
    torch.testing.assert_close(task.target_velocity, torch.tensor([[1.0, 0.0], [0.0, 2.0], [0.0, 2.0], [0.0, 2.0]]))
    with pytest.raises(ValueError, match="increasing"):
        parse_velocities("1:0,0 0:1,1")


def _tiny_prior_for_latents_of(size: int, path):
    """A prior checkpoint in train_prior.py's format whose tokens carry latents of ``size`` numbers."""
    import dataclasses

    from nap_newton.humanoid.features import COMPACT_STATE_DIM
    from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser

    cfg = dataclasses.replace(DENOISER_PRESETS["tiny"], token_dim=size + COMPACT_STATE_DIM)
    dim = cfg.token_dim
    torch.save({"model": CausalDenoiser(cfg).state_dict(), "ema": None, "step": 0, "model_cfg": dataclasses.asdict(cfg),
                "stats": {"mean": torch.zeros(dim), "std": torch.ones(dim)}}, path)  # fmt: skip
    return path


@pytest.mark.parametrize("case", ["garbage", "policy as prior", "swapped", "latent size", "chunk too long"])
def test_nap_inputs_are_refused_by_name_before_the_scene_is_built(
    prior_setup, latent_setup, tmp_path, monkeypatch, case
):
    """Issue 28.3: every wrong NaP input names its file and what does not match, before any scene exists."""
    import nap_newton.compose as compose
    from nap_newton.compose import load_train_cfg

    def no_scene(*a, **k):
        raise AssertionError("the scene was built before the NaP inputs were checked")

    monkeypatch.setattr(compose, "FrameEnv", no_scene)
    prior, latent, chunk = str(prior_setup["prior"]), str(prior_setup["latent"]), 4
    if case == "garbage":
        (tmp_path / "model_1.pt").write_bytes(b"not a checkpoint")
        prior, want = str(tmp_path / "model_1.pt"), f"cannot read prior checkpoint {tmp_path / 'model_1.pt'}"
    elif case == "policy as prior":
        prior, want = str(latent_setup["teacher"]), "is not a prior checkpoint"
    elif case == "swapped":
        prior, latent, want = latent, prior, "is not a prior checkpoint"
    elif case == "latent size":
        prior = str(_tiny_prior_for_latents_of(16, tmp_path / "model_0.pt"))
        want = f"the prior {prior} was built for latents of 16 numbers and the latent model"
    else:
        chunk, want = 61, "history 4 + chunk 61 exceed the 64 frames the prior"
    cfg, tcfg = load_train_cfg("goal")
    cfg.num_envs = 2
    cfg.action = {"name": "nap", "prior": prior, "latent": latent, "chunk": chunk}
    with pytest.raises((ValueError, FileNotFoundError)) as err:
        compose.make_env("goal", cfg, tcfg, "cpu")
    assert want in str(err.value)


def test_a_nap_policy_is_refused_with_another_chunk_or_prior(prior_setup, tmp_path, capsys):
    """Issue 28.7: the checkpoint's stamp carries the chunk and the prior and latent model by content; playing it
    with another one is refused, naming what differs; the evaluation JSON records what it played with."""
    import json

    from nap_newton.cli.play import main as play_main
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg
    from nap_newton.paths import file_id, latest_checkpoint

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    prior = latest_checkpoint(prior_setup["prior"])
    body = (f"action:\n  prior: {prior}\n  latent: {prior_setup['latent']}\n  chunk: CHUNK\n"
            "runner:\n  num_steps_per_env: 2\nactor:\n  hidden_dims: [16]\ncritic:\n  hidden_dims: [16]\n")  # fmt: skip
    cfg = tmp_path / "nap.yaml"
    cfg.write_text(f"base: {root / 'nap_goal.yaml'}\n" + body.replace("CHUNK", "4"))
    run = tmp_path / "run"
    assert train_main(["--task", "goal", "--config", str(cfg), "--num-envs", "2", "--max-iterations", "1",
                       "--run-dir", str(run)]) == 0  # fmt: skip
    out = tmp_path / "eval.json"
    play = ["--task", "goal", "--checkpoint", str(run), "--episodes", "1", "--num-envs", "1", "--out", str(out)]
    assert play_main([*play, "--config", str(cfg)]) == 0
    made = json.loads(out.read_text())["action_inputs"]
    assert made == {
        "chunk": 4,
        "prior_id": file_id(prior),
        "latent_id": file_id(latest_checkpoint(prior_setup["latent"])),
    }
    other = tmp_path / "chunk2.yaml"
    other.write_text(f"base: {root / 'nap_goal.yaml'}\n" + body.replace("CHUNK", "2"))
    assert play_main([*play, "--config", str(other)]) == 2
    assert "differs in: chunk" in capsys.readouterr().err
    copy = tmp_path / "prior_copy" / "model_9.pt"  # the same weights saved again: another file, another identity
    copy.parent.mkdir()
    data = torch.load(prior, weights_only=False)
    data["step"] = 9
    torch.save(data, copy)
    moved = tmp_path / "other_prior.yaml"
    moved.write_text(f"base: {root / 'nap_goal.yaml'}\n" + body.replace("CHUNK", "4").replace(str(prior), str(copy)))
    assert play_main([*play, "--config", str(moved)]) == 2
    assert "differs in: prior_id" in capsys.readouterr().err


def test_velocity_targets_change_within_a_training_episode_and_stay_for_evaluation():
    """Issue 27.3: with change_every_s [0.1, 0.1] (3 frames at 30 Hz) every world draws a new speed and direction
    at frames 3, 6, ... of a real episode; the evaluation overlay keeps one target for all 200 frames."""
    from nap_newton.compose import load_train_cfg

    cfg, tcfg = load_train_cfg("velocity")
    assert tcfg.change_every_s == (2.0, 4.0)  # training: time-varying targets
    cfg, tcfg = load_train_cfg("velocity", None, ["rsl_configs/eval_velocity.yaml"])
    assert tcfg.change_every_s is None and tcfg.transition_frames == 90
    assert round(cfg.env.episode_length_s * 30) == 200
    fe = frame_env("velocity", change_every_s=(0.1, 0.1))
    task, zero = fe.task, torch.zeros(N, 69)
    fe.reset(torch.arange(N))
    torch.manual_seed(3)
    seen = [task.target_velocity.clone()]
    for _ in range(7):
        fe.step_frame(zero)
        seen.append(task.target_velocity.clone())
    # the target a frame was judged by is drawn in pre_frame: frames 1-3 by the first, 4-6 by a new one, ...
    changed = [not torch.equal(a, b) for a, b in itertools.pairwise(seen)]
    assert changed == [False, False, False, True, False, False, True]
    fixed = frame_env("velocity")
    fixed.reset(torch.arange(N))
    first = fixed.task.target_velocity.clone()
    for _ in range(7):
        fixed.step_frame(zero)
    assert torch.equal(fixed.task.target_velocity, first)
    # a steering script's command is kept: that world no longer draws its own
    task.set_command(torch.tensor([0]), torch.tensor([[1.5, 0.0]]))
    for _ in range(4):
        fe.step_frame(zero)
    torch.testing.assert_close(task.target_velocity[0], torch.tensor([1.5, 0.0]))


def test_the_guidance_sweep_keeps_the_best_setting(prior_setup, tmp_path):
    """Issue 27.6: every (schedule, candidates, scale) is evaluated on the task's evaluation overlay; the best by
    success and then jerk is kept, with what was chosen of how many, as the guidance row's evaluation."""
    import json

    from nap_newton.cli.sweep_guidance import main as sweep_main
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    cfg = tmp_path / "guidance.yaml"
    cfg.write_text(f"base: {root / 'guidance_goal.yaml'}\naction:\n  prior: {prior_setup['prior']}\n"
                   f"  latent: {prior_setup['latent']}\n  chunk: 4\n")  # fmt: skip
    out, best = tmp_path / "sweep.json", tmp_path / "guidance_goal.json"
    rc = sweep_main(["--task", "goal", "--config", str(cfg), "--scales", "0,1", "--candidates", "1,2", "--episodes",
                     "2", "--num-envs", "2", "--out", str(out), "--best-out", str(best)])  # fmt: skip
    assert rc == 0
    sweep, chosen = json.loads(out.read_text()), json.loads(best.read_text())
    settings = {(r["schedule"], r["candidates"], r["scale"]) for r in sweep["settings"]}
    assert settings == {(s, n, a) for s in ("full_sequence", "autoregressive") for n in (1, 2) for a in (0.0, 1.0)}
    assert sweep["overlays"] == [str(root / "eval_goal.yaml")]
    top = max(sweep["settings"], key=lambda r: (r["success_rate"], -(r["jerk"] if r["jerk"] is not None else 1e99)))
    assert chosen["sweep"]["chosen"] == {k: top[k] for k in ("schedule", "candidates", "scale")}
    assert chosen["sweep"]["of"] == 8 and chosen["action"] == "guidance" and chosen["episodes"] == 2
