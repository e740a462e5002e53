"""Scripted policies for evaluation and for checking an MDP (mjlab's `play` with a zero or random agent): each
is ``make(env) -> policy`` where ``policy(obs) -> actions`` on a ChunkedEnv, like a trained one."""

from __future__ import annotations

from collections.abc import Callable

import torch

from nap_newton.envs.base import PlaysClips
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.humanoid.pd import unscale_targets

Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]


def zero_policy(env: ChunkedEnv) -> Policy:
    """Action 0 every step: the standing pose with the identity layer, open-loop reference PD with a residual
    task (``track``'s ``residual_actions``)."""
    zeros = torch.zeros(env.num_envs, env.num_actions, device=env.device)
    return lambda obs: zeros


def random_policy(env: ChunkedEnv, scale: float = 1.0, seed: int = 0) -> Policy:
    """Uniform actions in [-scale, scale], seeded (a soak test of the simulator and the divergence guard)."""
    gen = torch.Generator(device=env.device).manual_seed(seed)

    def policy(obs):
        return (torch.rand(env.num_envs, env.num_actions, generator=gen, device=env.device) * 2 - 1) * scale

    return policy


def reference_pd_policy(env: ChunkedEnv) -> Policy:
    """PD targets = the tracking reference's joint angles one frame ahead (open loop: no feedback, no learning),
    the floor a tracker has to beat. With residual actions the env already adds the reference: action 0."""
    task = env.task
    if not isinstance(task, PlaysClips):
        raise ValueError(f"the reference-PD baseline needs a task that plays clips, not {type(task).__name__}")
    if task.residual_actions:
        return zero_policy(env)
    return lambda obs: unscale_targets(task.reference_targets())


SCRIPTED: dict[str, Callable[[ChunkedEnv], Policy]] = {
    "zero": zero_policy,
    "random": random_policy,
    "reference-pd": reference_pd_policy,
}
