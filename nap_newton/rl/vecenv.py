"""rsl-rl 5.5 VecEnv bridge over a ChunkedEnv.

Observations are cloned at this boundary: PPO keeps references to what ``step`` returns, while the env
overwrites its buffers (and the scene's zero-copy views) in place on the next step.
"""

from __future__ import annotations

from typing import Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from nap_newton.envs.chunked import ChunkedEnv


class RslRlVecEnv(VecEnv):
    """``unwrapped`` is the ChunkedEnv (what evaluation and scripted policies use); rsl-rl sees only this."""

    def __init__(self, env: ChunkedEnv, cfg: dict[str, Any] | None = None) -> None:
        self.unwrapped = env
        self.cfg = cfg or {}
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_length
        self.device = env.device

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Episode lengths in MDP steps (a copy; assign to set them, e.g. for random initial lengths)."""
        return self.unwrapped.episode_length

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        """rsl-rl's random initial lengths spread the time limits; tasks keep their own clocks (``track``)."""
        fe = self.unwrapped.frame_env
        fe.frame_count.copy_(value.to(fe.frame_count) * self.unwrapped.chunk)

    def _pack(self, obs: dict[str, torch.Tensor]) -> TensorDict:
        return TensorDict({k: v.clone() for k, v in obs.items()}, batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._pack(self.unwrapped.observations())

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        out = self.unwrapped.step(actions)
        extras: dict[str, Any] = {"time_outs": out.time_out.clone()}
        if out.log:
            extras["log"] = {k: v.detach().clone() for k, v in out.log.items()}
        return self._pack(out.observations), out.reward.clone(), out.done.long(), extras
