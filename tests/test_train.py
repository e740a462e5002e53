"""A real 2-iteration rsl-rl training run of `stand` on the CPU: checkpoint, reload, identical actions, resume."""

from __future__ import annotations

import json

import torch

from conftest import stand_cfg
from nap_newton.cli.train import main as train_main
from nap_newton.compose import build_env
from nap_newton.paths import latest_checkpoint
from nap_newton.rl.runner import load_checkpoint, make_runner, train


def test_train_two_iterations_checkpoint_reloads_and_acts_identically(tmp_path):
    run = tmp_path / "run"
    rc = train_main(["--task", "stand", "--num-envs", "4", "--max-iterations", "2", "--run-dir", str(run)])
    assert rc == 0
    ckpt = latest_checkpoint(run)
    assert ckpt.name == "model_1.pt"
    assert list(run.glob("events.out.tfevents.*")), "tensorboard log missing"

    cfg, tcfg = stand_cfg(num_envs=4)
    cfg.runner.num_steps_per_env = 4
    env = build_env("stand", cfg, tcfg, "cpu")
    obs = env.get_observations()
    policies = []
    for _ in range(2):
        runner = make_runner(env, cfg, None, "cpu")
        runner.load(str(ckpt))
        policies.append(runner.get_inference_policy("cpu"))
    with torch.inference_mode():
        a0, a1 = policies[0](obs), policies[1](obs)
    assert a0.shape == (4, 69)
    torch.testing.assert_close(a0, a1, rtol=0, atol=0)
    saved = torch.load(ckpt, weights_only=False)
    w = next(v for k, v in saved["actor_state_dict"].items() if k.endswith("weight"))
    torch.testing.assert_close(next(p for n, p in policies[0].named_parameters() if n.endswith("weight")), w)

    # resume: continues the iteration count in the same run directory
    rc = train_main(["--task", "stand", "--num-envs", "4", "--max-iterations", "1", "--resume", str(run)])
    assert rc == 0
    assert latest_checkpoint(run).name == "model_2.pt"
    # the ledger adds the resumed session: stand.yaml collects 32 steps of 1 frame per world per iteration
    ledger = json.loads((run / "training.json").read_text())
    assert [(s["start_iteration"], s["iterations"]) for s in ledger["sessions"]] == [(0, 2), (2, 1)]
    assert [s["env_frames"] for s in ledger["sessions"]] == [2 * 4 * 32, 4 * 32]
    assert ledger["iterations"] == 3 and ledger["env_frames"] == 384 and ledger["devices"] == ["cpu"]


def test_compact_checkpoint_acts_like_the_full_one_and_resumes(tmp_path):
    """export_compact drops the optimizer and halves the weights: the policy's actions move by fp16 rounding only
    (far less than the exploration noise), and training resumes from it at the next iteration."""
    from nap_newton.cli.export import main as export_main

    run = tmp_path / "run"
    assert train_main(["--task", "stand", "--num-envs", "4", "--max-iterations", "2", "--run-dir", str(run)]) == 0
    full = latest_checkpoint(run)
    compact = tmp_path / "compact" / "model_1.pt"
    assert export_main([str(run), "--out", str(compact)]) == 0
    assert compact.stat().st_size < 0.2 * full.stat().st_size  # no Adam moments (2x), fp16 weights (0.5x)
    cfg, tcfg = stand_cfg(num_envs=4)
    env = build_env("stand", cfg, tcfg, "cpu")
    obs = env.get_observations()
    actions = []
    for path in (full, compact):
        runner = make_runner(env, cfg, None, "cpu")
        load_checkpoint(runner, path)
        assert runner.current_learning_iteration == 2
        with torch.inference_mode():
            actions.append(runner.get_inference_policy("cpu")(obs))
    assert 0 < float((actions[0] - actions[1]).abs().max()) < 1e-3
    rc = train_main(["--task", "stand", "--num-envs", "4", "--max-iterations", "1", "--resume", str(compact)])
    assert rc == 0 and latest_checkpoint(compact.parent).name == "model_2.pt"


def test_chunked_training_keeps_one_checkpoint_per_chunk(tmp_path):
    """Chunks of save_interval iterations each end with one checkpoint (not a second at the next chunk's start)."""
    cfg, tcfg = stand_cfg(num_envs=2)
    cfg.runner.num_steps_per_env, cfg.runner.save_interval = 2, 2
    runner = make_runner(build_env("stand", cfg, tcfg, "cpu"), cfg, tmp_path, "cpu")
    assert train(runner, 6, cfg.runner.save_interval, None, tmp_path) == 6
    saved = sorted(int(p.stem.split("_")[1]) for p in tmp_path.glob("model_*.pt"))
    assert saved == [0, 1, 3, 5], saved  # iteration 0, then each chunk's last


def test_actor_output_init_scale_starts_near_zero_action():
    cfg, tcfg = stand_cfg(num_envs=2)
    env = build_env("stand", cfg, tcfg, "cpu")
    obs = env.get_observations()
    out = {}
    for scale in (None, 0.01):
        cfg.actor_output_init_scale = scale
        torch.manual_seed(0)
        runner = make_runner(env, cfg, None, "cpu")
        with torch.inference_mode():
            out[scale] = runner.get_inference_policy("cpu")(obs).abs().mean()
    assert out[0.01] < 0.05 * out[None]


def test_a_time_capped_runs_progress_line_counts_down_the_cap():
    """A window's command gives train.py a bound of a million iterations and a time cap: the line says what is left
    of the cap (9 - 5 = 4 min, 20 iterations at 0.2 min) instead of an ETA of 200 000 minutes; an uncapped run, or
    one the cap does not cut, gets its ETA (10 iterations left at 0.2 min)."""
    from nap_newton.rl.runner import _progress

    assert _progress(34, 25, 1_000_064, 5.0, 0.2, 9.0) == (
        "iteration 59: 5.0 min elapsed, 4.0 min left of the 9-min cap (about 20 iterations more)"
    )
    eta = "iteration 10/20: 2.0 min elapsed, ETA 2.0 min for the whole run"
    assert _progress(0, 10, 20, 2.0, 0.2, None) == eta and _progress(0, 10, 20, 2.0, 0.2, 10.0) == eta
