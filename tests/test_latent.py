"""The latent action model: closed-form KL, the reparameterised sample, PULSE's beta schedule and AR1 term (values
worked out by hand), online distillation through rsl-rl that learns, the latent action layer, and checkpoints."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from nap_newton.prior.latent import BetaSchedule, ar1_loss, kl_diag, reparameterize


def test_kl_is_zero_for_equal_gaussians_and_known_otherwise():
    """KL(N(1, 1) || N(0, 1)) = 0.5 per dimension; KL(N(0, e^-2) || N(0, 1)) = 0.5 (2 + e^-2 - 1) = 0.5677."""
    mu, lv = torch.randn(5, 32), torch.randn(5, 32).clamp(-2, 2)
    torch.testing.assert_close(kl_diag(mu, lv, mu, lv), torch.zeros(5), atol=1e-6, rtol=0)
    one, zero = torch.ones(1, 32), torch.zeros(1, 32)
    torch.testing.assert_close(kl_diag(one, zero, zero, zero), torch.tensor([16.0]))
    assert kl_diag(zero[:, :1], torch.full((1, 1), -2.0), zero[:, :1], zero[:, :1]).item() == pytest.approx(
        0.5 * (2 + math.exp(-2) - 1), rel=1e-6
    )


def test_reparameterised_sample_has_the_right_moments():
    g = torch.Generator().manual_seed(0)
    mu = torch.full((400_000, 1), 2.0)
    z = reparameterize(mu, torch.full_like(mu, math.log(0.25)), g)  # std 0.5
    assert z.mean().item() == pytest.approx(2.0, abs=0.005) and z.var().item() == pytest.approx(0.25, abs=0.005)


def test_beta_schedule_is_pulses():
    b = BetaSchedule()
    assert [b(i) for i in (0, 2500, 3750, 5000, 9000)] == pytest.approx([0.01, 0.01, 0.0055, 0.001, 0.001])


def test_ar1_term_skips_pairs_across_resets():
    """Two worlds, three frames; world 1 starts a new episode at frame 2. Pairs: world 0 (1,2) and (2,3) in one
    dimension with rho 0.5: |2 - 0.5| = 1.5 and |3 - 1| = 2; world 1: (0 -> 4) only (the reset pair is left
    out): |4 - 0| = 4. Mean (1.5 + 2 + 4) / 3 = 2.5."""
    mu = torch.tensor([[[1.0], [0.0]], [[2.0], [4.0]], [[3.0], [9.0]]])
    new = torch.tensor([[True, True], [False, False], [False, True]])
    assert ar1_loss(mu, new, rho=0.5).item() == pytest.approx(2.5)


def _distill_runner(latent_setup, num_envs=8):
    from nap_newton.compose import build_env, load_train_cfg
    from nap_newton.rl.distill import load_teacher
    from nap_newton.rl.runner import make_runner

    cfg, tcfg = load_train_cfg("distill", latent_setup["distill"])
    cfg.num_envs = num_envs
    vec = build_env("distill", cfg, tcfg, "cpu")
    runner = make_runner(vec, cfg, None, "cpu")
    load_teacher(runner, latent_setup["teacher"] / "model_0.pt")
    return vec, runner, cfg


def test_distillation_from_a_fixed_random_teacher_halves_the_action_error(latent_setup):
    from nap_newton.rl.runner import train

    vec, runner, cfg = _distill_runner(latent_setup)
    obs = vec.get_observations()
    with torch.inference_mode():
        for _ in range(10):  # a fixed batch of visited states
            obs, *_ = vec.step(runner.alg.teacher(obs))
    student, teacher = runner.alg.student, runner.alg.teacher

    def error() -> float:
        with torch.no_grad():
            return float((student(obs) - teacher(obs)).norm(dim=-1).mean())

    before = error()
    train(runner, 40, cfg.runner.save_interval)
    after = error()
    assert after < 0.5 * before, (before, after)


def test_teacher_of_another_layout_is_named(latent_setup, tmp_path):
    """A stand checkpoint (358 observations, another task) offered as the teacher: refused, saying why."""
    from nap_newton.cli.train import main as train_main
    from nap_newton.rl.checkpoints import CheckpointError
    from nap_newton.rl.distill import load_teacher

    stand = tmp_path / "stand"
    assert train_main(["--task", "stand", "--num-envs", "2", "--max-iterations", "1", "--run-dir", str(stand)]) == 0
    _, runner, _ = _distill_runner(latent_setup, num_envs=4)
    with pytest.raises(CheckpointError, match="was made for task stand"):
        load_teacher(runner, stand / "model_0.pt")


def test_latent_layer_targets_are_the_decoder_output_times_the_action_scale(latent_setup):
    """After a short distillation run the latent layer loads its checkpoint and acts in a real scene (the rule
    z = prior mean + action and the scale by hand: test_prior_math.py)."""
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg, make_env

    run = latent_setup["tmp"] / "distilled"
    args = ["--task", "distill", "--config", str(latent_setup["distill"]), "--num-envs", "4", "--max-iterations", "2"]
    assert train_main([*args, "--run-dir", str(run), "--teacher", str(latent_setup["teacher"])]) == 0
    cfg, tcfg = load_train_cfg("stand")
    cfg.num_envs = 2
    cfg.action = {"name": "latent", "checkpoint": str(run), "chunk": 2}
    env = make_env("stand", cfg, tcfg, "cpu")
    layer, fe = env.layer, env.frame_env
    assert env.num_actions == 32 and env.chunk == 2
    action = torch.randn(2, 32) * 0.3
    layer.begin_chunk(action, fe)
    assert torch.isfinite(layer.frame_targets(0, fe)).all()  # the targets by hand: test_prior_math.py
    out = env.step(action)
    assert torch.isfinite(out.reward).all()


def test_save_load_resume_give_identical_outputs(latent_setup, tmp_path):
    from nap_newton.cli.train import main as train_main
    from nap_newton.paths import latest_checkpoint
    from nap_newton.rl.runner import load_checkpoint

    run = tmp_path / "run"
    args = ["--task", "distill", "--config", str(latent_setup["distill"]), "--num-envs", "4"]
    assert (
        train_main([*args, "--max-iterations", "2", "--run-dir", str(run), "--teacher", str(latent_setup["teacher"])])
        == 0
    )
    vec, a, _ = _distill_runner(latent_setup, num_envs=4)
    _, b, _ = _distill_runner(latent_setup, num_envs=4)
    load_checkpoint(a, latest_checkpoint(run))
    load_checkpoint(b, latest_checkpoint(run))
    obs = vec.get_observations()
    with torch.no_grad():
        torch.testing.assert_close(a.alg.student(obs), b.alg.student(obs), rtol=0, atol=0)
        torch.testing.assert_close(a.alg.teacher(obs), b.alg.teacher(obs), rtol=0, atol=0)
    assert a.current_learning_iteration == 2
    assert train_main([*args, "--max-iterations", "1", "--resume", str(run)]) == 0  # the teacher comes along
    assert latest_checkpoint(run).name == "model_2.pt"
    assert dataclasses.is_dataclass(a.alg.student.cfg)


def test_a_resumed_distillation_goes_on_with_betas_schedule(latent_setup, tmp_path, capsys):
    """beta = 0.01 up to iteration 1, linearly to 0.001 at 3 (a schedule 1000 times shorter than PULSE's):
    iterations 0 and 1 run with beta(1) = 0.01 and beta(2) = 0.0055; the run resumed after them runs iteration 2
    with beta(3) = 0.001, not beta(1) again as a run that starts its schedule afresh would."""
    from nap_newton.cli.train import main as train_main

    cfg = tmp_path / "distill.yaml"
    cfg.write_text(f"base: {latent_setup['distill']}\n"
                   "algorithm:\n  loss:\n    beta: {start: 0.01, end: 0.001, hold: 1, until: 3}\n")  # fmt: skip
    run = tmp_path / "run"
    args = ["--task", "distill", "--config", str(cfg), "--num-envs", "4", "--run-dir", str(run)]
    capsys.readouterr()
    assert train_main([*args, "--max-iterations", "2", "--teacher", str(latent_setup["teacher"])]) == 0
    assert train_main([*args, "--max-iterations", "1", "--resume", str(run)]) == 0
    betas = [line.split(":")[-1].strip() for line in capsys.readouterr().out.splitlines() if "Mean beta loss" in line]
    assert betas == ["0.0100", "0.0055", "0.0010"]


def test_eval_latent_writes_all_three_parts(latent_setup, tmp_path):
    import json

    from nap_newton.cli.eval_latent import main as eval_main
    from nap_newton.cli.train import main as train_main

    run = tmp_path / "run"
    args = ["--task", "distill", "--config", str(latent_setup["distill"]), "--num-envs", "4", "--max-iterations", "1"]
    assert train_main([*args, "--run-dir", str(run), "--teacher", str(latent_setup["teacher"])]) == 0
    out = tmp_path / "latent_eval.json"
    rc = eval_main([str(run), "--config", str(latent_setup["distill"]), "--episodes", "2", "--seconds", "0.5",
                    "--out", str(out)])  # fmt: skip
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["tracking"]["student"]["clips"] == 2 and res["tracking"]["teacher"]["clips"] == 2
    assert res["prior_rollouts"]["episodes"] == 2 and len(res["kl_per_dim"]) == 32
    assert res["training"]["iterations"] == 1 and res["device"] == "cpu"


def test_the_students_logged_std_moves_with_the_student():
    """rsl-rl logs ``output_std`` as the policy's noise; before the first forward pass it is the student's
    zeros, which must follow the student to its device and dtype (``double()`` stands in for ``cuda()`` here)."""
    import torch
    from tensordict import TensorDict

    from nap_newton.rl.distill import LatentStudent

    obs = TensorDict({"policy": torch.zeros(2, 358 + 10)}, batch_size=[2])
    tiny = {"encoder_dims": [16], "encoder_out": 8, "prior_dims": [16], "decoder_dims": [16]}
    student = LatentStudent(obs, {"actor": ["policy"]}, "actor", 69, tiny).double()
    assert student.output_std.dtype == torch.float64 and student.output_std.shape == (32,)
    assert "_std" not in student.state_dict()  # not a weight: checkpoints are unchanged
