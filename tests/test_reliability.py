"""Long runs survive bad input and interruptions: unreadable or foreign checkpoints are named (and skipped when
resuming), SIGINT stops at an iteration boundary with a checkpoint, tensorboard steps never repeat after a kill,
and random actions never put NaN into observations."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from conftest import stand_cfg
from nap_newton.cli.train import main as train_main
from nap_newton.compose import build_env
from nap_newton.eval.policies import random_policy
from nap_newton.paths import latest_checkpoint
from nap_newton.rl.checkpoints import CheckpointError, UnreadableCheckpoint
from nap_newton.rl.runner import load_checkpoint, make_runner

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--task", "stand", "--num-envs", "2"]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """A stand run of 4 iterations in chunks of 2: checkpoints model_0, model_1, model_3."""
    cfg = tmp_path_factory.mktemp("cfg") / "stand.yaml"
    cfg.write_text(f"base: {ROOT / 'rsl_configs/stand.yaml'}\nrunner:\n  num_steps_per_env: 4\n  save_interval: 2\n")
    out = tmp_path_factory.mktemp("run") / "run"
    assert train_main([*ARGS, "--config", str(cfg), "--max-iterations", "4", "--run-dir", str(out)]) == 0
    (out / "config.yaml").write_text(cfg.read_text())
    return out


def _runner(num_envs=2, **cfg_changes):
    cfg, tcfg = stand_cfg(num_envs=num_envs)
    cfg.runner.num_steps_per_env = 4
    for k, v in cfg_changes.items():
        setattr(cfg, k, v)
    return make_runner(build_env("stand", cfg, tcfg, "cpu"), cfg, None, "cpu")


def test_saves_are_atomic_and_leave_no_partial_files(run):
    assert sorted(p.name for p in run.glob("model_*")) == ["model_0.pt", "model_1.pt", "model_3.pt"]
    assert not list(run.glob("*.tmp"))


def test_truncated_newest_checkpoint_is_named_and_resume_falls_back(run, tmp_path, capsys):
    copy = tmp_path / "run"
    copy.mkdir()
    for p in (*run.glob("model_*.pt"), run / "training.json"):
        (copy / p.name).write_bytes(p.read_bytes())
    assert json.loads((copy / "training.json").read_text())["iterations"] == 4
    newest = copy / "model_3.pt"
    newest.write_bytes(newest.read_bytes()[:1000])  # what a kill during a non-atomic save leaves
    with pytest.raises(UnreadableCheckpoint, match=r"cannot read checkpoint .*model_3\.pt"):
        load_checkpoint(_runner(), newest)
    cfg = run / "config.yaml"
    rc = train_main([*ARGS, "--config", str(cfg), "--max-iterations", "1", "--resume", str(copy)])
    out = capsys.readouterr().out
    assert rc == 0 and "model_3.pt" in out and "falling back to model_1.pt" in out
    assert "resumed from" in out and "at iteration 2" in out
    # issue 28.9: the unreadable file is moved aside, iteration 2 is redone and saved, and the ledger counts the
    # iterations 0-1 that model_1 holds plus the one just run: 3, not 4 + 1
    assert latest_checkpoint(copy).name == "model_2.pt" and (copy / "model_3.pt.unreadable").is_file()
    ledger = json.loads((copy / "training.json").read_text())
    assert ledger["iterations"] == 3 and [s["iterations"] for s in ledger["sessions"]] == [2, 1]
    assert ledger["env_frames"] == 3 * 2 * 4


def test_yaml_passed_as_checkpoint_is_named(tmp_path, capsys):
    from nap_newton.cli.export import main as export_main

    bad = tmp_path / "model_5.pt"
    bad.write_text("seed: 1\nnum_envs: 4\n")
    with pytest.raises(UnreadableCheckpoint) as e:
        load_checkpoint(_runner(), bad)
    assert str(bad) in str(e.value) and "Traceback" not in str(e.value)
    # and a script given it ends with that one line and exit code 2 (cli/errors.py), not a traceback
    assert export_main([str(bad), "--out", str(tmp_path / "c.pt")]) == 2
    assert capsys.readouterr().err == f"error: {e.value}\n"


def test_checkpoint_of_another_network_says_what_it_was_made_for(run):
    runner = _runner()
    runner.cfg["actor"]["hidden_dims"] = [64, 64]  # what the run expects now differs from the checkpoint
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(runner, latest_checkpoint(run))
    msg = str(e.value)
    assert "was made for task stand" in msg and "actor [512, 256, 128]" in msg and "actor [64, 64]" in msg
    assert "differs in: actor" in msg and msg.count("\n") == 0  # one line, not a wall of size mismatches


def _scalars(run_dir: Path, tag: str) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    return [e.step for e in acc.Scalars(tag)]


def test_tensorboard_steps_do_not_repeat_after_a_kill_and_resume(run, tmp_path):
    """Iterations 2 and 3 were logged, but the run was 'killed' before model_3.pt was written: resuming from
    model_1 logs 2 and 3 again, and tensorboard keeps each step once."""
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    (copy / "model_3.pt").unlink()
    tag = "Loss/value"
    assert _scalars(copy, tag) == [0, 1, 2, 3]
    rc = train_main([*ARGS, "--config", str(copy / "config.yaml"), "--max-iterations", "2", "--resume", str(copy)])
    assert rc == 0
    assert _scalars(copy, tag) == [0, 1, 2, 3]


def test_a_time_limit_stops_inside_a_chunk_with_a_checkpoint(tmp_path, capsys):
    """A limit shorter than one iteration, with checkpoints every 1000 iterations (one chunk of all 200):
    training stops after its first iteration with model_0.pt saved and the ledger at 1 iteration. Before, the
    limit was read only at a chunk's end, so it ran all 200 iterations past the limit (on a device: past the
    command's, bringing back no checkpoint)."""
    import json

    cfg = tmp_path / "stand.yaml"
    cfg.write_text(f"base: {ROOT / 'rsl_configs/stand.yaml'}\nrunner:\n  num_steps_per_env: 4\n  save_interval: 1000\n")
    run = tmp_path / "run"
    rc = train_main([*ARGS, "--config", str(cfg), "--max-iterations", "200", "--max-minutes", "0.0001",
                     "--run-dir", str(run)])  # fmt: skip
    assert rc == 0
    assert "stopped by the time limit (the next iteration would pass it) after iteration 0" in capsys.readouterr().out
    assert latest_checkpoint(run).name == "model_0.pt"
    assert json.loads((run / "training.json").read_text())["iterations"] == 1


def test_sigint_stops_after_an_iteration_with_a_checkpoint(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "scripts/train.py", *ARGS, "--max-iterations", "100000", "--run-dir", str(run)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + 240
    while not (run / "model_0.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.5)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped by SIGINT after iteration" in out
    stopped = int(out.split("stopped by SIGINT after iteration ")[1].split()[0])
    assert latest_checkpoint(run).name == f"model_{stopped}.pt" and stopped >= 1
    ledger = __import__("json").loads((run / "training.json").read_text())
    assert ledger["iterations"] == stopped + 1


def test_random_actions_soak_keeps_every_observation_finite():
    """Uniform random PD targets over the whole nominal range (the load that made one of four worlds NaN after
    about 1 100 steps before the divergence guard): every observation handed on stays finite."""
    cfg, tcfg = stand_cfg(num_envs=4, push_velocity=0.0)
    env = build_env("stand", cfg, tcfg, "cpu").unwrapped
    policy = random_policy(env, scale=1.0, seed=3)
    obs = env.observations()
    diverged = 0
    with torch.inference_mode():
        for _ in range(1500):
            out = env.step(policy(obs))
            obs = out.observations
            assert all(torch.isfinite(v).all() for v in obs.values())
            assert torch.isfinite(out.reward).all()
            if out.episodes is not None:
                diverged += int(out.episodes.diverged.sum())
    print(f"diverged worlds in the soak: {diverged}")


def test_a_world_reset_after_diverging_steps_cleanly_again():
    """MuJoCo warm-starts each step from the last one's accelerations: a world reset after its hinges spun at
    1000 rad/s must also lose that solver state, or it diverges again from its fresh pose (measured before the
    fix: 2 of 40 seeded starting poses, from the zero pose; from the rest pose none of these 40 shows it). Every
    one of 40 must step cleanly after its reset."""
    cfg, tcfg = stand_cfg(num_envs=4, pose="zero")
    vec = build_env("stand", cfg, tcfg, "cpu")
    fe = vec.unwrapped.frame_env
    failed = []
    for seed in range(40):
        torch.manual_seed(seed)
        fe.reset(torch.arange(4))
        fe.scene.joint_qd[2, 6:] = 1000.0
        _, _, done, _ = vec.step(torch.zeros(4, 69))
        assert done.tolist() == [0, 0, 1, 0]
        _, rew, done, _ = vec.step(torch.zeros(4, 69))
        if done.any() or not torch.isfinite(rew).all():
            failed.append(seed)
    assert failed == []


def test_a_fresh_run_into_a_folder_holding_a_run_is_refused(run, tmp_path, capsys):
    """Issue 28.1: a fresh training into a folder that holds a run would mix two lineages (and `play DIR` would
    later evaluate the old run's newest checkpoint): refused, naming the folder and --resume; nothing written."""
    before = sorted(p.name for p in run.iterdir())
    assert (
        train_main([*ARGS, "--config", str(run / "config.yaml"), "--max-iterations", "2", "--run-dir", str(run)]) == 2
    )
    err = capsys.readouterr().err
    assert f"{run} already holds a run (newest: model_3.pt)" in err and f"--resume {run}" in err
    assert sorted(p.name for p in run.iterdir()) == before
    # resuming another run's checkpoint into it is refused too; into an empty folder it is fine (scripts/chain.py)
    other = tmp_path / "other"
    assert (
        train_main([*ARGS, "--resume", str(run / "model_1.pt"), "--run-dir", str(other), "--max-iterations", "1"]) == 0
    )
    assert (
        train_main([*ARGS, "--resume", str(run / "model_1.pt"), "--run-dir", str(other), "--max-iterations", "1"]) == 2
    )
    assert "would mix two lineages" in capsys.readouterr().err
    # a folder holding only the ledger carried over for the resumed run (what scripts/chain.py does) takes it
    carried = tmp_path / "carried"
    carried.mkdir()
    (carried / "training.json").write_text((run / "training.json").read_text())
    resumed = [*ARGS, "--resume", str(run / "model_1.pt"), "--run-dir", str(carried), "--max-iterations", "1"]
    assert train_main(resumed) == 0


def test_a_folder_being_written_is_locked_and_a_stale_lock_taken_over(tmp_path, capsys):
    """Issue 28.2: a second training into a folder another process is writing is refused by name; a lock whose
    process is gone (a killed run) is taken over."""
    import socket

    from nap_newton.rl.rundir import RunDirError, RunLock

    folder = tmp_path / "r"
    folder.mkdir()
    writer = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (folder / ".lock").write_text(f"{socket.gethostname()} {writer.pid}\n")
        with pytest.raises(RunDirError, match=rf"being written by another training \(process {writer.pid}"):
            RunLock(folder).__enter__()
        assert train_main([*ARGS, "--max-iterations", "1", "--run-dir", str(folder)]) == 2
        assert "being written by another training" in capsys.readouterr().err
    finally:
        writer.kill()
        writer.wait()
    assert train_main([*ARGS, "--max-iterations", "1", "--run-dir", str(folder)]) == 0  # the writer is gone
    assert (
        f"taking over the stale lock {folder / '.lock'} (its process {writer.pid} is gone)" in capsys.readouterr().out
    )
    assert not (folder / ".lock").exists()  # released at the end


@pytest.mark.parametrize("kind", ["text", "truncated"])
def test_a_file_that_is_not_a_motion_library_is_one_named_line_everywhere(tmp_path, capsys, kind):
    """Issue 28.4: a renamed text file or a truncated .npz, in play, train, eval_track and motion_report alike."""
    import numpy as np

    from nap_newton.cli.eval_track import main as eval_track_main
    from nap_newton.cli.motion_report import main as report_main
    from nap_newton.cli.play import main as play_main
    from nap_newton.motion.library import LibraryError, MotionLibrary

    lib = tmp_path / "lib.npz"
    if kind == "text":
        lib.write_text("clip,frames\n02_01,300\n")
        reason = "not an .npz archive"
    else:
        np.savez(lib, root_pos=np.zeros((100, 3)))
        lib.write_bytes(lib.read_bytes()[:300])
        reason = "File is not a zip file"
    with pytest.raises(LibraryError, match=rf"{lib} is not a readable motion library \({reason}"):
        MotionLibrary(lib)
    cfg = tmp_path / "track.yaml"
    cfg.write_text(f"base: {ROOT / 'rsl_configs/track.yaml'}\ntask:\n  motion_library: {lib}\n")
    runs = [
        lambda: play_main(["--task", "track", "--policy", "zero", "--config", str(cfg), "--episodes", "1"]),
        lambda: train_main(
            ["--task", "track", "--config", str(cfg), "--num-envs", "2", "--run-dir", str(tmp_path / "r")]
        ),
        lambda: eval_track_main(["--baseline", "reference-pd", "--library", str(lib)]),
        lambda: report_main([str(lib)]),
    ]
    for run in runs:
        assert run() == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith(f"error: {lib} is not a readable motion library"), err
    assert not (tmp_path / "r").exists()  # a run that could not start leaves no folder


def test_a_gpu_this_machine_lacks_and_an_unwritable_out_end_before_anything_runs(tmp_path, capsys):
    """Issue 28.5 and 28.6: one line from the argument parser, before a config is read or a scene built."""
    from nap_newton.cli.args import device_arg
    from nap_newton.cli.play import main as play_main

    if not torch.cuda.is_available():
        with pytest.raises(SystemExit):
            train_main(["--task", "stand", "--device", "cuda:0"])
        assert (
            "argument --device: cuda:0: this machine has no CUDA device (use --device cpu)" in capsys.readouterr().err
        )
    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match=f"cuda:{n + 3}"):
        device_arg(f"cuda:{n + 3}")
    with pytest.raises(argparse.ArgumentTypeError, match="expected cpu, cuda or cuda:N"):
        device_arg("gpu0")
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    t0 = time.monotonic()
    with pytest.raises(SystemExit):
        play_main(["--task", "stand", "--policy", "zero", "--episodes", "1000", "--out", str(blocker / "e.json")])
    assert f"argument --out: {blocker / 'e.json'}: {blocker} is not a folder" in capsys.readouterr().err
    assert time.monotonic() - t0 < 5  # refused by the parser: no scene, no 1000 episodes
