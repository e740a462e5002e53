"""``reach``: agile hand reaching (paper: location reward only, Eq. 4 with alpha1 2.0, plus the sparse reward).

Right-hand targets are drawn around the pelvis (horizontally within ``target_radius``, at a height in
``target_height``) and changed often: when reached (hand within 0.3 m for 0.2 s, which adds the sparse reward)
or when their time (``target_interval_s``) runs out. Per frame R = exp(-a1 |p_target - p_hand|) + 100 [reached].
With ``one_target`` (the evaluation setting) an episode has a single target and ends when it is reached: the
success rate is then the rate of targets reached. Otherwise an episode succeeds when every target whose time ran
out in it was reached (the log's ``reach_rate`` is the fraction). Observation: proprioception, then the target
relative to the pelvis in the heading frame (3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from nap_newton.config import ranged
from nap_newton.envs.base import PredictedMotion
from nap_newton.envs.tasks.common import (
    ControlTask,
    HoldTimer,
    StartCfg,
    hold_frames,
    standing_start,
    to_heading_frame,
    unit_xy,
)
from nap_newton.humanoid import spec

HAND = spec.BODY_NAMES.index("R_Hand")


@dataclass
class ReachCfg(StartCfg):
    target_radius: float = ranged(1.0, gt=0.0)  # horizontal, around the pelvis when the target is drawn
    target_height: tuple[float, float] = ranged((0.4, 2.0), ge=0.0)
    target_interval_s: tuple[float, float] = ranged((1.0, 2.0), gt=0.0)  # a target's time, uniform
    success_radius: float = ranged(0.3, gt=0.0)
    hold_s: float = ranged(0.2, gt=0.0)
    alpha1: float = ranged(2.0, ge=0.0)
    sparse_reward: float = ranged(100.0, ge=0.0)
    one_target: bool = False  # evaluation: one target per episode, which ends when it is reached


class ReachTask(ControlTask):
    cfg: ReachCfg
    obs_words = ("the right-hand target minus the pelvis in the heading frame (3)", 3)

    def __init__(self, cfg: ReachCfg, env) -> None:
        super().__init__(cfg, env)
        n, dev = env.num_envs, env.device
        self.target = torch.zeros(n, 3, device=dev)
        self.deadline = torch.zeros(n, dtype=torch.long, device=dev)  # frame at which the target's time is up
        self.hold = HoldTimer(n, hold_frames(cfg.hold_s, env.frame_dt), dev)
        self.reached = torch.zeros(n, dtype=torch.bool, device=dev)
        self.hits = torch.zeros(n, dtype=torch.long, device=dev)  # targets reached this episode
        self.misses = torch.zeros(n, dtype=torch.long, device=dev)  # targets whose time ran out unreached

    def _new_targets(self, env_ids: torch.Tensor) -> None:
        n, dev, c = len(env_ids), self.env.device, self.cfg
        r = c.target_radius * torch.rand(n, device=dev).sqrt()  # uniform over the disc
        angle = torch.empty(n, device=dev).uniform_(-math.pi, math.pi)
        xy = self.env.on_terrain(self.scene.root_pos[env_ids, :2] + r[:, None] * unit_xy(angle))
        self.target[env_ids, :2] = xy
        self.target[env_ids, 2] = self.env.ground_height(xy) + torch.empty(n, device=dev).uniform_(*c.target_height)
        lo, hi = c.target_interval_s
        frames = (torch.empty(n, device=dev).uniform_(lo, hi) / self.env.frame_dt).round().long().clamp_min(1)
        self.deadline[env_ids] = self.env.frame_count[env_ids] + frames
        self.hold.reset(env_ids)

    def reset(self, env_ids: torch.Tensor) -> None:
        standing_start(self, env_ids, self.cfg)
        self.env.frame_count[env_ids] = 0  # the deadline counts from the episode's first frame
        self._new_targets(env_ids)
        self.reached[env_ids] = False
        self.hits[env_ids] = 0
        self.misses[env_ids] = 0

    def pre_frame(self) -> None:
        """Targets reached last frame, or out of time, are replaced (one_target: only an episode's end does)."""
        if self.cfg.one_target:
            return
        due = self.reached | (self.env.frame_count >= self.deadline)
        self.misses += (due & ~self.reached).long()
        ids = due.nonzero(as_tuple=False).squeeze(-1)
        if ids.numel():
            self._new_targets(ids)
        self.reached = torch.zeros_like(self.reached)

    def task_obs(self) -> torch.Tensor:
        s = self.scene
        return to_heading_frame(self.target - s.root_pos, s.root_rot)

    def hand_distance(self) -> torch.Tensor:
        return (self.target - self.scene.body_pos[:, HAND]).norm(dim=-1)

    def reward(self) -> dict[str, torch.Tensor]:
        c = self.cfg
        d = self.hand_distance()
        self.reached = self.hold.update(d <= c.success_radius)
        self.hits += self.reached.long()
        return {
            "location": torch.exp(-c.alpha1 * d),
            "success": c.sparse_reward * self.reached.float(),
        }

    def guidance_cost(self, env_ids: torch.Tensor, motion: PredictedMotion) -> torch.Tensor:
        """Mean right-hand-target distance over the forecast frames (the forecast's pose through FK)."""
        return (motion.body_pos[..., HAND, :] - self.target[env_ids, None]).norm(dim=-1).mean(-1)

    def completed(self) -> torch.Tensor:
        return self.reached if self.cfg.one_target else torch.zeros_like(self.reached)

    def success(self, env_ids: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        if self.cfg.one_target:
            return self.hits[env_ids] > 0
        return ~failed & (self.misses[env_ids] == 0) & (self.hits[env_ids] > 0)

    def metrics(self, env_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        hits, misses = self.hits[env_ids].float(), self.misses[env_ids].float()
        return {"reach_rate": hits / (hits + misses).clamp_min(1.0), "targets_reached": hits}

    def markers(self) -> dict[str, torch.Tensor]:
        return {"hand_target": self.target}
