"""The tracking task: reward peaks on the reference, termination past the error threshold, training and
evaluation run end to end on a small library built from a synthetic AMASS clip."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from conftest import synthetic_library
from nap_newton.compose import build_env, load_train_cfg


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return synthetic_library(tmp_path_factory.mktemp("lib"))


@pytest.fixture(scope="module")
def env(library):
    cfg, tcfg = load_train_cfg("track")
    cfg.num_envs = 3
    tcfg = dataclasses.replace(tcfg, motion_library=str(library))
    return build_env("track", cfg, tcfg, "cpu")


def _to_reference(fe, offset=None):
    task = fe.task
    ref = task.reference()
    root = ref.root_pos.clone() if offset is None else ref.root_pos + offset
    fe.scene.reset(
        torch.arange(fe.num_envs),
        root,
        ref.root_rot,
        ref.dof_pos,
        root_lin_vel=ref.root_lin_vel,
        root_ang_vel=ref.root_ang_vel,
        dof_vel=ref.dof_vel,
    )


def test_reward_highest_on_reference_and_falls_with_error(env):
    fe = env.unwrapped.frame_env
    task = fe.task
    rewards = []
    for dx in (0.0, 0.05, 0.15):
        task.pre_frame()
        _to_reference(fe, torch.tensor([[dx, 0.0, 0.0]]).repeat(3, 1))
        rewards.append(torch.stack(list(task.reward().values())).sum(0))
    assert (rewards[0] > 0.99).all(), rewards[0]  # every term at its maximum on the reference
    assert (rewards[1] < rewards[0]).all() and (rewards[2] < rewards[1]).all()


def test_reward_terms_match_phc_computed_by_hand(env):
    """Known errors on every body: 5 cm along x, 0.2 rad about z, (0.3, 0.4, 0) m/s, (1, 2, 2) rad/s. PHC averages
    the squared components and the bodies, so (worked out by hand, weights 0.5/0.3/0.1/0.1, k 100/10/0.1/0.1):
    pos 0.5 exp(-100 * 0.0025 / 3), rot 0.3 exp(-10 * 0.04), vel 0.1 exp(-0.1 * 0.25 / 3), ang 0.1 exp(-0.1 * 9 / 3)."""
    from nap_newton.geometry.rotations import quat_mul
    from nap_newton.motion.library import MotionState

    fe = env.unwrapped.frame_env
    task, s = fe.task, fe.scene
    task.pre_frame()
    _to_reference(fe)
    n, b = fe.num_envs, 24
    half = 0.1  # half of the 0.2 rad rotation about z, xyzw
    qz = torch.tensor([0.0, 0.0, np.sin(half), np.cos(half)], dtype=torch.float32).expand(n, b, 4)
    task._ref = MotionState(
        root_pos=s.root_pos.clone(),
        root_rot=s.root_rot.clone(),
        dof_pos=s.dof_pos.clone(),
        dof_vel=s.dof_vel.clone(),
        body_pos=s.body_pos + torch.tensor([0.05, 0.0, 0.0]),
        body_rot=quat_mul(qz, s.body_rot.clone()),
        body_lin_vel=s.body_lin_vel + torch.tensor([0.3, 0.4, 0.0]),
        body_ang_vel=s.body_ang_vel + torch.tensor([1.0, 2.0, 2.0]),
    )
    terms = task.reward()
    expected = {"pos": 0.4600222, "rot": 0.2010960, "vel": 0.0991701, "ang_vel": 0.0740818}
    for key, value in expected.items():
        torch.testing.assert_close(terms[key], torch.full((n,), value), atol=2e-6, rtol=0, msg=f"{key}: {terms[key]}")
    torch.testing.assert_close(task.error, torch.full((n,), 0.05), atol=1e-6, rtol=0)
    task._ref = None


def test_tracking_observation_sign_and_frame(env):
    """The character faces +y (yaw 90 deg); the reference is the same pose 5 cm further along world +x, moving
    0.3 m/s faster along +x and turning 1 rad/s faster about z. In the heading frame (world +x -> -y) every body's
    reference-minus-current position is (0, -0.05, 0), velocity (0, -0.3, 0), angular velocity (0, 0, 1), the
    rotation difference is the identity (tan-norm 1 0 0 0 0 1), and the reference root sits at (0, -0.05, 0)."""
    from nap_newton.motion.library import MotionState

    fe = env.unwrapped.frame_env
    task, s = fe.task, fe.scene
    n = fe.num_envs
    yaw90 = torch.tensor([[0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]], dtype=torch.float32).repeat(n, 1)
    s.reset(torch.arange(n), torch.tensor([[0.5, -1.0, 0.95]]).repeat(n, 1), yaw90, torch.zeros(n, 69))
    shifted = MotionState(
        root_pos=s.root_pos + torch.tensor([0.05, 0.0, 0.0]),
        root_rot=s.root_rot.clone(),
        dof_pos=s.dof_pos.clone(),
        dof_vel=s.dof_vel.clone(),
        body_pos=s.body_pos + torch.tensor([0.05, 0.0, 0.0]),
        body_rot=s.body_rot.clone(),
        body_lin_vel=s.body_lin_vel + torch.tensor([0.3, 0.0, 0.0]),
        body_ang_vel=s.body_ang_vel + torch.tensor([0.0, 0.0, 1.0]),
    )
    task.reference = lambda offset_frames=0: shifted
    try:
        feats = task.observations()["policy"][:, 358:]
    finally:
        del task.reference
    per_body = lambda a, b, d: feats[:, a:b].reshape(n, 24, d)  # noqa: E731
    close = lambda x, v: torch.testing.assert_close(x, torch.tensor(v).expand_as(x), atol=1e-5, rtol=0)  # noqa: E731
    close(per_body(0, 72, 3), [0.0, -0.05, 0.0])
    close(per_body(72, 216, 6), [1.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    close(per_body(216, 288, 3), [0.0, -0.3, 0.0])
    close(per_body(288, 360, 3), [0.0, 0.0, 1.0])
    close(per_body(360, 432, 3)[:, 0], [0.0, -0.05, 0.0])


def test_first_step_of_a_fresh_run_fails_no_world(library):
    """rsl-rl's ``init_at_random_ep_len`` writes random lengths into the env's episode counter before the first
    rollout; the reference clock is the task's own, so every world still follows the state it was reset to."""
    cfg, tcfg = load_train_cfg("track")
    cfg.num_envs = 6
    vec = build_env("track", cfg, dataclasses.replace(tcfg, motion_library=str(library)), "cpu")
    task = vec.unwrapped.frame_env.task
    torch.manual_seed(0)
    # the statement OnPolicyRunner.learn runs (rsl-rl 5.5, on_policy_runner.py), then the worst case on top
    vec.episode_length_buf = torch.randint_like(vec.episode_length_buf, high=int(vec.max_episode_length))
    assert int(vec.episode_length_buf.max()) > 100  # the counter really moved
    rates = task.fail_rate.clone()
    _, _, done, extras = vec.step(torch.zeros(cfg.num_envs, vec.num_actions))
    assert not bool(done.any()), (task.error, extras["time_outs"])
    assert float(task.error.max()) < 0.05, task.error  # one frame of reference PD from the reference state
    torch.testing.assert_close(task.fail_rate, rates)  # no episode ended, so no clip's weight moved
    torch.testing.assert_close(task.ref_time(), task.t0 + 1 / 30)  # the reference advanced one frame


def test_termination_past_error_threshold(env):
    fe = env.unwrapped.frame_env
    task = fe.task
    for dx, expect in ((0.2, False), (0.3, True)):
        task.pre_frame()
        _to_reference(fe, torch.tensor([[dx, 0.0, 0.0]]).repeat(3, 1))
        task.reward()
        assert bool(task.terminated().all()) == expect, (dx, task.error)


def test_failing_clips_are_sampled_more_often(env):
    """Ended episodes move their clip's failure rate (an EMA per episode), and resets favour failing clips."""
    task = env.unwrapped.frame_env.task
    saved = task.fail_rate.clone()
    m = task.cfg.fail_weight_momentum
    try:
        task.fail_rate.fill_(0.5)
        task.clip[:] = torch.tensor([0, 0, 1])
        task.on_episode_end(torch.arange(3), torch.tensor([True, True, False]))
        # two failures of clip 0 are two EMA steps toward 1; one success of clip 1 one step toward 0
        torch.testing.assert_close(task.fail_rate, torch.tensor([m * (m * 0.5 + 1 - m) + 1 - m, m * 0.5]))
        for _ in range(40):
            task.clip[:] = torch.tensor([0, 0, 1])
            task.on_episode_end(torch.arange(3), torch.tensor([True, True, False]))
        assert task.fail_rate[0] > 0.99 and task.fail_rate[1] < 0.01
        picks = []
        for _ in range(40):
            task.reset(torch.arange(3))
            picks.append(task.clip.clone())
        share = (torch.cat(picks) == 0).float().mean()
        assert share > 0.85, share  # weights 1 + floor vs 0 + floor: about 95%
    finally:
        task.fail_rate.copy_(saved)


def test_observation_layout(env):
    obs = env.get_observations()
    assert obs["policy"].shape == (3, 358 + 576)


def test_train_two_iterations_then_evaluate(library, tmp_path):
    from nap_newton.cli.eval_track import main as eval_main
    from nap_newton.cli.train import main as train_main

    cfg_path = tmp_path / "track.yaml"
    text = (load_train_cfg.__globals__["CONFIG_DIR"] / "track.yaml").read_text()
    cfg_path.write_text(text.replace("motion_library: runs/motion/cmu.npz", f"motion_library: {library}"))
    run = tmp_path / "run"
    assert (
        train_main(
            [
                "--task",
                "track",
                "--config",
                str(cfg_path),
                "--num-envs",
                "4",
                "--max-iterations",
                "2",
                "--run-dir",
                str(run),
            ]
        )
        == 0
    )
    out = tmp_path / "eval.json"
    assert (
        eval_main(
            ["--checkpoint", str(run), "--config", str(cfg_path), "--out", str(out), "--record", str(tmp_path / "traj")]
        )
        == 0
    )
    res = json.loads(out.read_text())["library"]
    assert res["clips"] == 2 and 0.0 <= res["success_rate"] <= 1.0
    assert len(res["per_clip"]) == 2 and all(r["mpjpe_mm"] is not None for r in res["per_clip"])
    from nap_newton.render.trajectory import Trajectory

    sim = Trajectory.load(tmp_path / "traj/000_slow_poses_sim.npz")
    ref = Trajectory.load(tmp_path / "traj/000_slow_poses_ref.npz")
    assert (tmp_path / "traj/001_slow_poses_mirror_sim.npz").is_file()
    assert sim.num_frames == ref.num_frames == res["per_clip"][0]["tracked_frames"]


def test_reference_pd_baseline_and_argument_errors(library, tmp_path, capsys):
    from nap_newton.cli.eval_track import main as eval_main

    cfg_path = tmp_path / "track.yaml"
    text = (load_train_cfg.__globals__["CONFIG_DIR"] / "track.yaml").read_text()
    cfg_path.write_text(text.replace("motion_library: runs/motion/cmu.npz", f"motion_library: {library}"))
    assert eval_main(["--config", str(cfg_path)]) == 2
    assert "either --checkpoint or --baseline" in capsys.readouterr().err
    out = tmp_path / "ref.json"
    assert eval_main(["--baseline", "reference-pd", "--config", str(cfg_path), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["baseline"] == "reference-pd" and res["checkpoint"] is None
    rows = res["library"]["per_clip"]
    # open-loop PD on the reference follows it for a while (slow poses): the first frames track within 0.25 m
    assert len(rows) == 2 and all(r["tracked_frames"] >= 5 and r["mpjpe_mm"] < 250 for r in rows)


@pytest.mark.parametrize("residual", [False, True])
def test_action_zero_means_reference_pd_only_with_residual_actions(env, residual):
    """The frame env adds the task's offset to the layer's targets: with residual actions, action 0 applies the
    reference's next-frame joint angles; without, the standing pose (all zero)."""
    fe = env.unwrapped.frame_env
    old = fe.task.cfg.residual_actions
    fe.task.cfg.residual_actions = residual
    try:
        ids = torch.arange(fe.num_envs)
        fe.task.reset_to(ids, torch.zeros_like(ids), torch.full((fe.num_envs,), 2.0))  # forearm raised ~0.7 rad
        fe.frame_count.zero_()
        expected = fe.task.reference(1).dof_pos if residual else torch.zeros(fe.num_envs, 69)
        env.unwrapped.step(torch.zeros(fe.num_envs, 69))
        applied = fe.scene.pd_targets.clone()
        torch.testing.assert_close(applied, expected)
        assert residual == bool(applied.abs().max() > 0.5)
    finally:
        fe.task.cfg.residual_actions = old


def test_a_reset_after_the_observation_moves_the_shared_reference_with_it(env):
    """The reference one frame ahead is looked up once per frame and shared by the observation, the next frame's
    PD offset and that frame's reward. A reset after the observation (a world that ended) must replace it: reset
    to t = 2 s, the offset and the reward's reference are the forearm's angle at 2 s + 1/30 (the clip raises it
    linearly, 1 rad over 89 frames: 61/89 = 0.685 rad), not at 0.5 s + 1/30 (16/89); and every later frame
    moves it on one frame (62/89, 63/89), no memo outliving its frame."""
    fe = env.unwrapped.frame_env
    task, ids = fe.task, torch.arange(fe.num_envs)
    old = task.cfg.residual_actions
    task.cfg.residual_actions = True
    try:
        task.reset_to(ids, torch.zeros_like(ids), torch.full((fe.num_envs,), 0.5))
        fe.observations()  # looks the reference up at 0.5 s + one frame
        task.reset_to(ids, torch.zeros_like(ids), torch.full((fe.num_envs,), 2.0))
        fe.frame_count.zero_()
        for frames in (61, 62, 63):
            env.unwrapped.step(torch.zeros(fe.num_envs, 69))
            angle = torch.full((fe.num_envs,), frames / 89)
            torch.testing.assert_close(fe.scene.pd_targets.abs().amax(-1), angle, atol=1e-4, rtol=0)
            torch.testing.assert_close(task._current_ref().dof_pos.abs().amax(-1), angle, atol=1e-4, rtol=0)
    finally:
        task.cfg.residual_actions = old


def test_evaluation_keys_carry_their_units(library):
    """Issue 27: "mpjpe_mm" is millimetres. After every frame the character is put exactly 5 cm to the side of
    the reference (every body): the global MPJPE is 50.0 mm and the root-relative one 0.0 mm, per clip."""
    from nap_newton.compose import make_env
    from nap_newton.envs.clips import worlds_for_clips
    from nap_newton.eval.track import evaluate_clips

    cfg, tcfg = load_train_cfg("track")
    cfg, tcfg = worlds_for_clips(cfg, tcfg, str(library), [0, 1])
    env = make_env("track", cfg, tcfg, "cpu")
    fe, step = env.frame_env, env.step

    def step_then_shift(actions):
        out = step(actions)
        fe.scene.body_pos[:] = fe.task.reference().body_pos + torch.tensor([0.0, 0.05, 0.0])
        return out

    env.step = step_then_shift
    rows = evaluate_clips(env, lambda obs: torch.zeros(2, 69), [0, 1])
    assert all(r["tracked_frames"] > 0 for r in rows)
    assert [r["mpjpe_mm"] for r in rows] == pytest.approx([50.0, 50.0], abs=1e-3)
    assert [r["mpjpe_root_rel_mm"] for r in rows] == pytest.approx([0.0, 0.0], abs=1e-3)


def test_a_training_subset_samples_only_its_categories(env, tmp_path):
    """With ``categories``, resets draw only the clips of those categories (the library's two clips told apart
    here by their categories); an unknown category in the YAML is named with the valid ones."""
    from nap_newton.config import ConfigError
    from nap_newton.paths import CONFIG_DIR

    task = env.unwrapped.frame_env.task
    saved = (task.cfg, task.lib.categories, task.usable)
    try:
        task.lib.categories = ["walk", "sit"]
        task.cfg = dataclasses.replace(task.cfg, categories=["sit"])
        task.usable = task._usable_clips()
        assert task.usable.tolist() == [False, True]
        picks = []
        for _ in range(10):
            task.reset(torch.arange(3))
            picks.append(task.clip.clone())
        assert (torch.cat(picks) == 1).all()
    finally:
        task.cfg, task.lib.categories, task.usable = saved
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"base: {CONFIG_DIR / 'track.yaml'}\ntask:\n  categories: [walk, flying]\n")
    with pytest.raises(ConfigError, match=r"task.categories\[1\]: 'flying' is not one of: sit, turn, run"):
        load_train_cfg("track", bad)


def test_summary_by_category_and_of_the_subset_by_hand():
    """Four clips: walk 40 mm ok, walk 60 mm failed, run 80 mm ok, sit 100 mm failed. Subset walk+sit: 1 of 3
    tracked, MPJPE (40 + 60 + 100) / 3 = 66.67 mm; rest (the run): 1 of 1, 80 mm; walk alone 0.5, 50 mm. The
    run's largest error is 0.3 m: at the training's 0.25 m only the first walk (0.2 m) succeeds, 1 of 4; the
    successful clips' MPJPE is (40 + 80) / 2 = 60 mm."""
    from nap_newton.eval.track import summarise_by_category

    def row(cat, ok, mm, worst):
        return {"source": f"x/{cat}{mm}.amc", "category": cat, "success": ok, "mpjpe_mm": mm,
                "mpjpe_root_rel_mm": mm / 2, "jerk": 10.0 * mm, "max_error_m": worst}  # fmt: skip

    rows = [row("walk", True, 40.0, 0.2), row("walk", False, 60.0, 0.45), row("run", True, 80.0, 0.3),
            row("sit", False, 100.0, 0.1)]  # fmt: skip
    out = summarise_by_category(rows, ["walk", "sit"], training_error_m=0.25)
    assert out["clips"] == 4 and out["success_rate"] == 0.5 and out["mpjpe_mm"] == pytest.approx(70.0)
    assert out["success_rate_training_error"] == 0.25 and out["mpjpe_success_only_mm"] == pytest.approx(60.0)
    assert out["subset"]["success_rate_training_error"] == pytest.approx(1 / 3)
    assert out["rest"]["success_rate_training_error"] == 0.0 and out["by_category"]["run"]["success_rate"] == 1.0
    sub, rest = out["subset"], out["rest"]
    assert sub["categories"] == ["walk", "sit"] and sub["clips"] == 3
    assert sub["success_rate"] == pytest.approx(1 / 3) and sub["mpjpe_mm"] == pytest.approx(200 / 3)
    assert sub["failed"] == ["walk60.0", "sit100.0"] and sub["jerk_success_only"] == pytest.approx(400.0)
    assert (rest["clips"], rest["success_rate"], rest["mpjpe_mm"]) == (1, 1.0, 80.0)
    assert out["by_category"]["walk"]["success_rate"] == 0.5 and out["by_category"]["walk"]["mpjpe_mm"] == 50.0
    assert list(out["by_category"]) == ["run", "sit", "walk"] and "subset" not in summarise_by_category(rows, None)


def test_evaluation_fails_a_clip_at_phcs_half_metre_and_reports_the_training_threshold(library, tmp_path, monkeypatch):
    """PHC evaluates with a clip failing past 0.5 m of mean body error, the training terminates past 0.25 m. A
    policy pushing every joint 0.02 off the reference drifts slowly: ended at 0.25 m it fails within a second
    (22 frames here), ended at 0.5 m it runs on. The two runs are the same run up to there (same positions), and the
    longer one's first frame past 0.25 m is where the shorter one stopped: so the success at 0.25 m follows
    from the 0.5 m run. ``evaluate_tracking`` plays with the task's threshold at 0.5 m by default."""
    from nap_newton.compose import evaluate_tracking, make_env
    from nap_newton.envs.clips import worlds_for_clips
    from nap_newton.eval import track as T
    from nap_newton.render.trajectory import Trajectory

    runs = {}
    for limit in (0.25, 0.5):
        cfg, tcfg = load_train_cfg("track")
        cfg, tcfg = worlds_for_clips(cfg, tcfg, str(library), [0, 1], max_error=limit)
        env = make_env("track", cfg, tcfg, "cpu")
        rows = T.evaluate_clips(env, lambda obs: torch.full((2, 69), 0.02), [0, 1], tmp_path / str(limit))
        runs[limit] = rows
    short, long = runs[0.25], runs[0.5]
    for i, name in enumerate(("000_slow_poses", "001_slow_poses_mirror")):
        n = short[i]["tracked_frames"]
        # the largest error counts the frame that ended the clip (a time-out's last frame alike)
        assert 5 < n < 30 and not short[i]["success"] and short[i]["max_error_m"] > 0.25
        assert long[i]["tracked_frames"] > n + 3 and long[i]["max_error_m"] > 0.25
        a = Trajectory.load(tmp_path / "0.25" / f"{name}_sim.npz").body_pos
        b = Trajectory.load(tmp_path / "0.5" / f"{name}_sim.npz").body_pos
        ref = Trajectory.load(tmp_path / "0.5" / f"{name}_ref.npz").body_pos
        np.testing.assert_array_equal(a, b[:n])
        err = np.linalg.norm(b - ref, axis=-1).mean(-1)
        assert err[:n].max() <= 0.25 + 1e-5 and err[n] > 0.25 - 1e-5
    summary = T.summarise(long, training_error_m=0.25)
    assert summary["success_rate_training_error"] == 0.0

    seen = []
    original = T.evaluate_clips

    def spy(env, *args, **kwargs):
        seen.append(env.frame_env.task.cfg.max_error)
        return original(env, *args, **kwargs)

    monkeypatch.setattr(T, "evaluate_clips", spy)
    out = evaluate_tracking("track", None, library, None, "cpu")
    assert seen == [0.5] and (out["fail_error_m"], out["training_error_m"]) == (0.5, 0.25)
    assert out["success_rate"] == 1.0 and out["success_rate_training_error"] == 1.0  # reference PD: 22 mm off


def test_repeated_evaluation_reports_the_spread_under_perturbed_actions(library, tmp_path, capsys):
    """``--repeats 2``: the first run is the plain one (reference PD tracks both slow clips: success 1.0, as
    unrepeated), the second perturbs every action; noise of 3 (x the action scale: radians of PD target) throws
    the character off both clips, so the spread reads 1.0 and 0.0 and both clips change outcome."""
    from nap_newton.cli.eval_track import main as eval_main

    cfg_path = tmp_path / "track.yaml"
    text = (load_train_cfg.__globals__["CONFIG_DIR"] / "track.yaml").read_text()
    cfg_path.write_text(text.replace("motion_library: runs/motion/cmu.npz", f"motion_library: {library}"))
    out = tmp_path / "rep.json"
    argv = ["--baseline", "reference-pd", "--config", str(cfg_path), "--out", str(out), "--repeats", "2"]
    assert eval_main([*argv, "--action-noise", "3"]) == 0
    res = json.loads(out.read_text())["library"]
    rep = res["repeats"]
    assert res["success_rate"] == 1.0 and rep["success_rate"]["runs"] == [1.0, 0.0]
    assert rep["changing"] == ["slow_poses (clip 0)", "slow_poses (clip 1)"] and rep["action_noise"] == 3.0
    assert "over 2 runs (action noise 3): success 0.000 / 0.500 / 1.000" in capsys.readouterr().out


def _clips_of_lengths(folder, frames: list[int]):
    """A library of the slow-poses clip cut to these lengths (frames at 30 fps), in this order."""
    from nap_newton.motion.amass import load_amass
    from nap_newton.motion.library import save_library
    from nap_newton.motion.retarget import ground, resample

    clips = []
    for i, n in enumerate(frames):
        poses = np.zeros((n, 72))
        poses[:, 0:3] = [np.pi / 2, 0.0, 0.0]
        poses[:, 3 * 18 + 1] = np.linspace(0.0, n / 90, n)
        trans = np.tile([0.0, 0.0, 0.9], (n, 1))
        np.savez(folder / f"cut_{i}.npz", poses=poses, trans=trans, mocap_framerate=np.array(30.0))
        clips.append(ground(resample(load_amass(folder / f"cut_{i}.npz"))))
    save_library(clips, folder / "cuts.npz")
    return folder / "cuts.npz"


def test_fewer_worlds_take_the_clips_in_turn_longest_first(tmp_path):
    """Four clips of 16, 61, 91 and 46 frames (15, 60, 90 and 45 steps after the first) on two worlds: the
    longest two start (world 0 clip 2, world 1 clip 1); world 1 is free after 60 steps and takes clip 3 (the
    longest left), world 0 after 90 takes clip 0; both are done at 105 steps. Every clip is tracked for as many
    frames as when it has a world of its own and scores the same, under reference PD (every clip tracks) and
    under a policy pushing every joint 0.02 off the reference, which loses a clip within about 22 frames: the
    15-step clip ends first and passes, the others fail, whichever world played them."""
    from nap_newton.compose import make_env
    from nap_newton.envs.clips import run_clips, worlds_for_clips
    from nap_newton.eval.track import evaluate_clips

    lib = _clips_of_lengths(tmp_path, [16, 61, 91, 46])
    rows, jobs = {}, []
    for worlds in (4, 2):
        cfg, tcfg = load_train_cfg("track")
        cfg, tcfg = worlds_for_clips(cfg, tcfg, str(lib), [0, 1, 2, 3], worlds)
        env = make_env("track", cfg, tcfg, "cpu")
        for push in (0.0, 0.02):
            rows[worlds, push] = evaluate_clips(env, lambda obs, n=worlds, a=push: torch.full((n, 69), a), [0, 1, 2, 3])
    run = run_clips(env, [0, 1, 2, 3], lambda obs: torch.zeros(2, 69), lambda s, live, job: jobs.append(job.tolist()))
    assert run.lengths == [15, 60, 90, 45] and not bool(run.failed.any())
    assert len(jobs) == 105 and jobs[0] == jobs[59] == [2, 1] and jobs[60] == jobs[89] == [2, 3]
    assert jobs[90] == jobs[104] == [0, 3]
    for push, passed in ((0.0, [True] * 4), (0.02, [True, False, False, False])):
        for one, shared in zip(rows[4, push], rows[2, push], strict=True):
            assert shared["tracked_frames"] == one["tracked_frames"] and shared["success"] == one["success"]
            assert shared["mpjpe_mm"] == pytest.approx(one["mpjpe_mm"], abs=0.01)  # float-level: 0.003 mm apart
            assert shared["max_error_m"] == pytest.approx(one["max_error_m"], abs=1e-4)
        assert [r["success"] for r in rows[2, push]] == passed
    assert [r["tracked_frames"] for r in rows[2, 0.0]] == [14, 59, 89, 44]
    assert all(10 < r["tracked_frames"] < 30 and r["max_error_m"] > 0.25 for r in rows[2, 0.02][1:])
    assert all(0.005 < r["max_error_m"] < 0.1 for r in rows[2, 0.0])  # reference PD: 15-20 mm off on average
    with pytest.raises(ValueError, match="5 worlds for 4 clips"):
        worlds_for_clips(*load_train_cfg("track"), str(lib), [0, 1, 2, 3], 5)
