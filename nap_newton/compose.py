"""The composition root: a task name and a training config -> the chunked environment, without rsl-rl.

Evaluation, play, rendering and baselines build their environment here; ``rl/`` wraps the result for rsl-rl's
runner. The objects have one name each: ``frame_env`` (a ``FrameEnv``: scene + task, one frame per step),
``env`` (a ``ChunkedEnv``: the action layer on top, one MDP step per chunk) and, in ``rl/``, ``vec`` (the
rsl-rl ``VecEnv``).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from nap_newton.actions.registry import get_layer, layer_config
from nap_newton.envs.base import FrameEnv
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.envs.registry import get_task

if TYPE_CHECKING:
    from nap_newton.rl.config import TrainCfg


def make_env(task: str, cfg: TrainCfg, task_cfg: Any, device: str) -> ChunkedEnv:
    """``cfg.num_envs`` worlds of ``task`` on ``device`` with the config's action layer (``action.name``); frames
    inside a chunk are discounted with PPO's ``algorithm.gamma`` (envs/chunked.py states how)."""
    import torch

    action_cfg = layer_config(cfg.action)
    # the layer first: its checkpoints (prior, latent model) are read and checked before the scene is built, so
    # a wrong file is named in seconds rather than after a scene build of a minute
    layer = get_layer(action_cfg.name).layer_cls(action_cfg, cfg.num_envs, torch.device(device))
    scene_cfg = dataclasses.replace(cfg.env.scene, num_envs=cfg.num_envs, device=device)
    frame_env = FrameEnv(dataclasses.replace(cfg.env, scene=scene_cfg), get_task(task).task_cls, task_cfg)
    return ChunkedEnv(frame_env, layer, gamma=cfg.algorithm.gamma)
