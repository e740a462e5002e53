"""Shared fixtures. Everything runs on the Warp CPU device with a few worlds."""

from __future__ import annotations

import os

import pytest
import torch
import warp as wp

os.environ.setdefault("WARP_CACHE_PATH", os.path.expanduser("~/.cache/warp"))
wp.config.log_level = wp.LOG_WARNING  # Warp 1.19: no banner, no module-load lines (its old `quiet` is gone)
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def scene4():
    """Four free humanoid worlds on a ground plane (shared: tests that step it must reset what they use)."""
    from nap_newton.sim.scene import Scene, SceneCfg

    return Scene(SceneCfg(num_envs=4, device="cpu"))


def stand_cfg(num_envs: int = 4, **task_overrides):
    """The shipped stand config, shrunk for tests."""
    from nap_newton.compose import load_train_cfg

    cfg, task_cfg = load_train_cfg("stand")
    cfg.num_envs = num_envs
    for k, v in task_overrides.items():
        setattr(task_cfg, k, v)
    return cfg, task_cfg


def synthetic_library(folder):
    """A two-clip library (one clip and its mirror) on every machine: 90 frames at 30 fps of a T-pose raising the
    left forearm slowly (SMPL joint 18 about its y axis, 0 to 1 rad), 0.9 m up; returns its path."""
    import numpy as np

    from nap_newton.motion.amass import load_amass
    from nap_newton.motion.library import save_library
    from nap_newton.motion.retarget import ground, mirror, resample

    frames = 90
    poses = np.zeros((frames, 72))
    poses[:, 0:3] = [np.pi / 2, 0.0, 0.0]
    poses[:, 3 * 18 + 1] = np.linspace(0.0, 1.0, frames)
    trans = np.zeros((frames, 3))
    trans[:, 2] = 0.9
    np.savez(folder / "slow_poses.npz", poses=poses, trans=trans, mocap_framerate=np.array(30.0))
    clip = ground(resample(load_amass(folder / "slow_poses.npz")))
    path = folder / "lib.npz"
    save_library([clip, mirror(clip)], path)
    return path


@pytest.fixture(scope="session")
def latent_setup(tmp_path_factory):
    """A synthetic two-clip library, a randomly initialised tracker checkpoint as the fixed teacher, and the
    distillation config over them (small model, 8 worlds)."""
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg

    tmp = tmp_path_factory.mktemp("latent")
    lib = synthetic_library(tmp)
    root = load_train_cfg.__globals__["CONFIG_DIR"]
    track = tmp / "track.yaml"
    track.write_text(f"base: {root / 'track.yaml'}\ntask:\n  motion_library: {lib}\n")
    teacher = tmp / "teacher"
    args = ["--task", "track", "--config", str(track), "--num-envs", "2", "--max-iterations", "1"]
    assert train_main([*args, "--run-dir", str(teacher)]) == 0
    distill = tmp / "distill.yaml"
    distill.write_text(
        f"base: {root / 'distill.yaml'}\nnum_envs: 8\ntask:\n  motion_library: {lib}\n  perturb_fraction: 0.0\n"
        "runner:\n  num_steps_per_env: 16\n  save_interval: 10\nalgorithm:\n  learning_rate: 1.0e-3\n"
    )
    return {"tmp": tmp, "teacher": teacher, "distill": distill, "lib": lib}


@pytest.fixture(scope="session")
def prior_setup(latent_setup, tmp_path_factory):
    """A distilled latent model (1 iteration), a dataset it collected on the synthetic library (termination
    relaxed), and a tiny prior trained 4 steps on it."""
    from nap_newton.cli.collect_latent_dataset import main as collect_main
    from nap_newton.cli.train import main as train_main
    from nap_newton.cli.train_prior import main as prior_main

    tmp = tmp_path_factory.mktemp("prior")
    latent = tmp / "distill"
    args = ["--task", "distill", "--config", str(latent_setup["distill"]), "--num-envs", "4", "--max-iterations", "1"]
    assert train_main([*args, "--run-dir", str(latent), "--teacher", str(latent_setup["teacher"])]) == 0
    relaxed = tmp / "collect.yaml"
    relaxed.write_text(
        f"base: {latent_setup['distill']}\ntask:\n  max_error: 10.0\nenv:\n  termination:\n    fall_height: 0.0\n"
    )
    data = tmp / "data"
    rc = collect_main(
        ["--latent", str(latent), "--out", str(data), "--config", str(relaxed), "--passes", "clean,noisy"]
    )
    assert rc == 0
    prior_cfg = tmp / "prior.yaml"
    prior_cfg.write_text(
        "preset: tiny\nwindow: 16\nstride: 8\nbatch_size: 8\nwarmup_steps: 2\nsave_every: 2\nlog_every: 1\n"
    )
    prior = tmp / "prior"
    assert prior_main(["--data", str(data), "--config", str(prior_cfg), "--steps", "4", "--run-dir", str(prior)]) == 0
    return {"latent": latent, "data": data, "prior": prior, "prior_cfg": prior_cfg}
