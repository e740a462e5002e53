"""The chunked action interface: one policy action -> k open-loop frames -> one MDP step.

An ``ActionLayer`` turns the policy's action into PD targets frame by frame (identity, a latent decoder, or NaP's
noise -> diffusion prior -> decoder). The chunk's reward is sum_i gamma^i r_{t+i} over the frames the world
lived through; a world that terminates or times out mid-chunk stops accumulating there, and is reset at the end
of the chunk, so every new episode starts from a reset state. Each frame's state is handed back to the layer
(``observe_frame``), which is how a prior's history window is filled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import torch

from nap_newton.envs.base import FrameEnv


class ActionLayer(Protocol):
    """Between the policy and the frame step."""

    action_dim: int
    chunk: int

    def begin_chunk(self, actions: torch.Tensor, env: FrameEnv) -> None:
        """Receive the policy's actions for the chunk about to run."""

    def frame_targets(self, frame: int, env: FrameEnv) -> torch.Tensor:
        """PD targets (num_envs, 69) for frame ``frame`` of the chunk (0-based)."""

    def observe_frame(self, env: FrameEnv, alive: torch.Tensor) -> None:
        """The state after a frame; ``alive`` marks worlds still inside their chunk."""

    def reset(self, env_ids: torch.Tensor, env: FrameEnv) -> None:
        """Worlds ``env_ids`` start new episodes (clear histories)."""


@dataclass
class ChunkOutput:
    observations: dict[str, torch.Tensor]
    reward: torch.Tensor
    done: torch.Tensor
    time_out: torch.Tensor
    log: dict[str, torch.Tensor]


class ChunkedEnv:
    """Runs ``layer.chunk`` frames per step with discounted reward, early stop and auto-reset."""

    def __init__(self, env: FrameEnv, layer: ActionLayer, gamma: float = 0.99) -> None:
        self.env = env
        self.layer = layer
        self.gamma = gamma
        self.num_envs = env.num_envs
        self.device = env.device
        self.num_actions = layer.action_dim
        self.chunk = layer.chunk
        self.max_episode_length = math.ceil(env.max_episode_frames / layer.chunk)
        # Buffers are allocated here, never lazily inside step(): rsl-rl steps under torch.inference_mode(),
        # and a tensor created there cannot be updated in place outside it (play, evaluation, tests).
        self._ep_terms = {k: torch.zeros(self.num_envs, device=self.device) for k in env.task.reward()}
        self._ep_return = torch.zeros(self.num_envs, device=self.device)
        layer.reset(torch.arange(self.num_envs, device=self.device), env)

    @property
    def episode_length(self) -> torch.Tensor:
        """Current episode lengths in MDP steps (frames // chunk)."""
        return torch.div(self.env.frame_count, self.chunk, rounding_mode="floor")

    def observations(self) -> dict[str, torch.Tensor]:
        return self.env.observations()

    def step(self, actions: torch.Tensor) -> ChunkOutput:
        n, dev = self.num_envs, self.device
        reward = torch.zeros(n, device=dev)
        done = torch.zeros(n, dtype=torch.bool, device=dev)
        time_out = torch.zeros(n, dtype=torch.bool, device=dev)
        fell = torch.zeros(n, dtype=torch.bool, device=dev)
        diverged = torch.zeros(n, dtype=torch.bool, device=dev)
        alive = torch.ones(n, dtype=torch.bool, device=dev)
        end_frame = self.env.frame_count.clone()  # frame at which each world's episode ended (if it did)
        self.layer.begin_chunk(actions, self.env)
        for i in range(self.chunk):
            out = self.env.step_frame(self.layer.frame_targets(i, self.env))
            live = alive.float()
            reward += (self.gamma**i) * live * out.reward
            self._ep_return += live * out.reward
            for key, val in out.reward_terms.items():
                self._ep_terms[key] += live * val
            ended = alive & (out.terminated | out.truncated)
            fell |= alive & out.terminated
            diverged |= alive & out.diverged
            time_out |= alive & out.truncated & ~out.terminated
            done |= ended
            end_frame = torch.where(ended, self.env.frame_count, end_frame)
            self.layer.observe_frame(self.env, alive)
            alive &= ~ended
            if not bool(alive.any()):
                break
        log = self._episode_log(done, fell, diverged, end_frame)
        log.update(self.env.task.log())
        ids = done.nonzero(as_tuple=False).squeeze(-1)
        if ids.numel() > 0:
            self.env.task.on_episode_end(ids, fell[ids])
            self.env.reset(ids)
            self.layer.reset(ids, self.env)
        return ChunkOutput(self.env.observations(), reward, done, time_out, log)

    def _episode_log(
        self, done: torch.Tensor, fell: torch.Tensor, diverged: torch.Tensor, end_frame: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Means over the episodes that ended in this step (per-frame reward terms summed over each episode)."""
        if not bool(done.any()):
            return {}
        frames = end_frame[done].float().clamp_min(1.0)
        log = {
            "/episode/return": self._ep_return[done].mean(),
            "/episode/length_s": (frames * self.env.frame_dt).mean(),
            "/episode/fell": fell[done].float().mean(),
            "/episode/diverged": diverged[done].float().mean(),  # lost by the solver (counted in fell too)
            "/episode/time_out": (~fell[done]).float().mean(),
        }
        for key, val in self._ep_terms.items():
            log[f"/episode_reward/{key}"] = val[done].mean()
            val[done] = 0.0
        if self.env.curriculum is not None:
            self.env.curriculum.record_returns(self._ep_return[done])
            log.update(self.env.curriculum.log())
        self._ep_return[done] = 0.0
        return log
