"""Shared fixtures. Everything runs on the Warp CPU device with a few worlds."""

from __future__ import annotations

import os

import pytest
import torch
import warp as wp

os.environ.setdefault("WARP_CACHE_PATH", os.path.expanduser("~/.cache/warp"))
wp.config.quiet = True
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def scene4():
    """Four free humanoid worlds on a ground plane (shared: tests that step it must reset what they use)."""
    from nap_newton.sim.scene import Scene, SceneCfg

    return Scene(SceneCfg(num_envs=4, device="cpu"))


def stand_cfg(num_envs: int = 4, **task_overrides):
    """The shipped stand config, shrunk for tests."""
    from nap_newton.rl.runner import load_train_cfg

    cfg, task_cfg = load_train_cfg("stand")
    cfg.num_envs = num_envs
    for k, v in task_overrides.items():
        setattr(task_cfg, k, v)
    return cfg, task_cfg
