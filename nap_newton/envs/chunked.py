"""The chunked action interface: one policy action -> k open-loop frames -> one MDP step.

An ``ActionLayer`` turns the policy's action into PD targets frame by frame (identity, a latent decoder, or NaP's
noise -> diffusion prior -> decoder); the frame env adds the task's offset. Each frame's state is handed back to
the layer (``observe_frame``), which is how a prior's history window is filled.

Discounting, stated once: ``gamma`` is the discount per MDP step (PPO's ``algorithm.gamma``, one chunk of k
frames). Frame i of a chunk (0-based) is weighted ``gamma ** (i / k)``, so every frame is discounted by
``gamma ** (1 / k)`` relative to the one before it, inside a chunk and across chunks alike, and the chunk reward
times PPO's per-step ``gamma`` gives the per-frame discounted return exactly. (The paper weights frames inside
a chunk by 0.99 ** i and chunks by 0.99; with k = 4 our weights are 1, 0.9975, 0.9950, 0.9925 instead of
1, 0.99, 0.98, 0.97, and the horizon across chunks is the same.) A world that terminates or times out
mid-chunk stops accumulating there and is reset at the end of the chunk, so every new episode starts from a
reset state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import torch

from nap_newton.envs.base import FrameEnv


class ActionLayer(Protocol):
    """Between the policy and the frame step; built as ``layer_cls(cfg, num_envs, device)``."""

    action_dim: int
    chunk: int

    def begin_chunk(self, actions: torch.Tensor, env: FrameEnv) -> None:
        """Receive the policy's actions for the chunk about to run."""

    def frame_targets(self, frame: int, env: FrameEnv) -> torch.Tensor:
        """PD targets (num_envs, 69) for frame ``frame`` of the chunk (0-based), relative to the task's offset."""

    def observe_frame(self, env: FrameEnv, alive: torch.Tensor) -> None:
        """The state after a frame; ``alive`` marks worlds still inside their chunk."""

    def reset(self, env_ids: torch.Tensor, env: FrameEnv) -> None:
        """Worlds ``env_ids`` start new episodes (clear histories)."""


@dataclass
class EpisodeEnds:
    """The episodes that ended in one MDP step, judged before their worlds were reset."""

    env_ids: torch.Tensor  # (m,) worlds
    success: torch.Tensor  # (m,) bool, by the task's rule
    failed: torch.Tensor  # (m,) bool: terminated (fell, lost the reference, diverged) rather than timed out
    diverged: torch.Tensor  # (m,) bool: the divergence guard's share of ``failed``
    frames: torch.Tensor  # (m,) frames lived
    returns: torch.Tensor  # (m,) undiscounted sum of frame rewards
    metrics: dict[str, torch.Tensor] = field(default_factory=dict)  # the task's, (m,) each
    # on a terrain: each world's tile when its episode ended, (level, column) (m,) each; None on flat ground
    terrain: tuple[torch.Tensor, torch.Tensor] | None = None


@dataclass
class ChunkOutput:
    observations: dict[str, torch.Tensor]
    reward: torch.Tensor
    done: torch.Tensor
    time_out: torch.Tensor
    log: dict[str, torch.Tensor]
    episodes: EpisodeEnds | None = None  # None when no episode ended


def chunk_weights(gamma: float, chunk: int) -> list[float]:
    """The weight of each frame of a chunk in its reward: ``gamma ** (i / chunk)`` (see the module docstring)."""
    return [gamma ** (i / chunk) for i in range(chunk)]


class ChunkedEnv:
    """Runs ``layer.chunk`` frames per step with discounted reward, early stop and auto-reset."""

    def __init__(self, env: FrameEnv, layer: ActionLayer, gamma: float = 0.99) -> None:
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.frame_env = env
        self.layer = layer
        self.gamma = gamma
        self.num_envs = env.num_envs
        self.device = env.device
        self.num_actions = layer.action_dim
        self.chunk = layer.chunk
        self.frame_weights = chunk_weights(gamma, layer.chunk)
        self.max_episode_length = math.ceil(env.max_episode_frames / layer.chunk)
        # Buffers are allocated here, never lazily inside step(): rsl-rl steps under torch.inference_mode(),
        # and a tensor created there cannot be updated in place outside it (play, evaluation, tests).
        self._ep_terms = {k: torch.zeros(self.num_envs, device=self.device) for k in env.task.reward()}
        self._ep_return = torch.zeros(self.num_envs, device=self.device)
        # called after every frame with the worlds that lived through it (evaluation meters, recorders)
        self.frame_observers: list[Callable[[FrameEnv, torch.Tensor], None]] = []
        layer.reset(torch.arange(self.num_envs, device=self.device), env)

    @property
    def task(self):
        return self.frame_env.task

    @property
    def episode_length(self) -> torch.Tensor:
        """Current episode lengths in MDP steps (frames // chunk)."""
        return torch.div(self.frame_env.frame_count, self.chunk, rounding_mode="floor")

    def observations(self) -> dict[str, torch.Tensor]:
        return self.frame_env.observations()

    def step(self, actions: torch.Tensor) -> ChunkOutput:
        fe = self.frame_env
        n, dev = self.num_envs, self.device
        reward = torch.zeros(n, device=dev)
        done = torch.zeros(n, dtype=torch.bool, device=dev)
        time_out = torch.zeros(n, dtype=torch.bool, device=dev)
        fell = torch.zeros(n, dtype=torch.bool, device=dev)
        diverged = torch.zeros(n, dtype=torch.bool, device=dev)
        alive = torch.ones(n, dtype=torch.bool, device=dev)
        end_frame = fe.frame_count.clone()  # frame at which each world's episode ended (if it did)
        self.layer.begin_chunk(actions, fe)
        for i in range(self.chunk):
            out = fe.step_frame(self.layer.frame_targets(i, fe))
            live = alive.float()
            reward += self.frame_weights[i] * live * out.reward
            self._ep_return += live * out.reward
            for key, val in out.reward_terms.items():
                self._ep_terms[key] += live * val
            ended = alive & (out.terminated | out.truncated | out.completed)
            fell |= alive & out.terminated
            diverged |= alive & out.diverged
            # a time-out is bootstrapped by PPO; a completed task is a terminal state like a fall, without failing
            time_out |= alive & out.truncated & ~out.terminated & ~out.completed
            done |= ended
            end_frame = torch.where(ended, fe.frame_count, end_frame)
            self.layer.observe_frame(fe, alive)
            for observe in self.frame_observers:
                observe(fe, alive)
            alive &= ~ended
            if not bool(alive.any()):
                break
        log = fe.task.log()
        episodes = None
        ids = done.nonzero(as_tuple=False).squeeze(-1)
        if ids.numel() > 0:
            episodes = EpisodeEnds(
                env_ids=ids,
                success=fe.task.success(ids, fell[ids]),
                failed=fell[ids],
                diverged=diverged[ids],
                frames=end_frame[ids],
                returns=self._ep_return[ids].clone(),
                metrics=fe.task.metrics(ids),
                terrain=None if fe.curriculum is None else (fe.curriculum.levels[ids], fe.curriculum.columns[ids]),
            )
            log.update(self._episode_log(episodes))
            fe.end_episodes(ids, fell[ids], episodes.returns)
            self.layer.reset(ids, fe)
            if fe.curriculum is not None:
                log.update(fe.curriculum.log())
        return ChunkOutput(fe.observations(), reward, done, time_out, log, episodes)

    def _episode_log(self, ends: EpisodeEnds) -> dict[str, torch.Tensor]:
        """Means over the episodes that ended in this step (per-frame reward terms summed over each episode)."""
        ids = ends.env_ids
        log = {
            "/episode/return": ends.returns.mean(),
            "/episode/length_s": (ends.frames.float().clamp_min(1.0) * self.frame_env.frame_dt).mean(),
            "/episode/fell": ends.failed.float().mean(),
            "/episode/diverged": ends.diverged.float().mean(),  # lost by the solver (counted in fell too)
            "/episode/time_out": (~ends.failed).float().mean(),
            "/episode/success": ends.success.float().mean(),
        }
        for key, val in self._ep_terms.items():
            log[f"/episode_reward/{key}"] = val[ids].mean()
            val[ids] = 0.0
        for key, val in ends.metrics.items():
            log[f"/episode_metric/{key}"] = val.float().mean()
        if ends.terrain is not None:  # success per level and per terrain type, where episodes ended
            levels, columns = ends.terrain
            types = self.frame_env.terrain.column_types
            for lv in levels.unique().tolist():
                log[f"/terrain_success/level_{lv}"] = ends.success[levels == lv].float().mean()
            for col in columns.unique().tolist():
                log[f"/terrain_success/{types[col]}"] = ends.success[columns == col].float().mean()
        self._ep_return[ids] = 0.0
        return log
