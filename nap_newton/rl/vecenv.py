"""rsl-rl 5.5 VecEnv bridge over a ChunkedEnv.

Observations are cloned at this boundary: PPO keeps references to what ``step`` returns, while the env
overwrites its buffers (and the scene's zero-copy views) in place on the next step.

Optionally (``reward_normalization`` in the training config) rewards are divided here by the running standard
deviation of the discounted return, the value normalisation rsl-rl lacks and rl_games (the paper's PPO) has in
effect: NaP's sparse +100 makes raw returns large. The env's own episode log keeps raw rewards.
"""

from __future__ import annotations

from typing import Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from nap_newton.envs.chunked import ChunkedEnv


class ReturnNormalizer:
    """Scales rewards by 1 / std of the per-world discounted return r_t + gamma R_{t-1} (reset at episode ends),
    the std taken over every return seen so far (Chan's parallel update, float64). Until ``warmup`` returns
    have been seen the scale is 1."""

    def __init__(self, num_envs: int, gamma: float, device: torch.device | str, warmup: int = 1000,
                 eps: float = 1e-8) -> None:  # fmt: skip
        self.gamma, self.warmup, self.eps = gamma, warmup, eps
        self.ret = torch.zeros(num_envs, dtype=torch.float64, device=device)
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    @property
    def std(self) -> float:
        return (self.m2 / self.count) ** 0.5 if self.count else 1.0

    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        self.ret = self.ret * self.gamma + reward.double()
        n, mean = self.ret.numel(), float(self.ret.mean())
        m2 = float(((self.ret - mean) ** 2).sum())
        total = self.count + n
        delta = mean - self.mean
        self.mean += delta * n / total
        self.m2 += m2 + delta**2 * self.count * n / total
        self.count = total
        self.ret = torch.where(done.bool(), 0.0, self.ret)
        if self.count < self.warmup:
            return reward
        return reward / (self.std + self.eps)


class RslRlVecEnv(VecEnv):
    """``unwrapped`` is the ChunkedEnv (what evaluation and scripted policies use); rsl-rl sees only this."""

    def __init__(self, env: ChunkedEnv, cfg: dict[str, Any] | None = None, normalize_rewards: bool = False) -> None:
        self.unwrapped = env
        self.reward_normalizer = ReturnNormalizer(env.num_envs, env.gamma, env.device) if normalize_rewards else None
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
        reward = out.reward.clone()
        if self.reward_normalizer is not None:
            reward = self.reward_normalizer(reward, out.done).to(reward.dtype)
            extras.setdefault("log", {})["/reward_normalizer/return_std"] = torch.tensor(self.reward_normalizer.std)
        return self._pack(out.observations), reward, out.done.long(), extras
