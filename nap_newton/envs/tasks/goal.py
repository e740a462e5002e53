"""``goal``: far goal reaching (paper Eq. 3-6; constants in docs/method.md section 7).

A pelvis goal is drawn at reset: at a distance in ``goal_distance`` and a bearing within ``goal_angle_deg`` of
the initial heading (training: anywhere within 6 m; the paper's evaluation: 5 m within +-45 deg), at a height in
``goal_height``. Per frame, with d the pelvis-goal distance (3-D):

    R = (1 - l1 - l2) exp(-a1 d) + l1 R_ori + l2 R_stab
    R_ori  = 1 if d <= 0.3 m else exp(a2 (d_fwd . d_goal - 1))       (horizontal unit vectors)
    R_stab = -b (c1 v [v > v_th] + c2 w [w > w_th]),  b = b1 (d < 1.2 m), b2 (d < 6 m), else 0

v and w are the pelvis' linear and angular speeds. Success: d <= 0.3 m for 0.5 s; that frame adds the sparse
reward (100) and ends the episode as accomplished. Observation: proprioception, then the goal relative to the
pelvis in the heading frame (3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from nap_newton.config import ranged
from nap_newton.envs.base import PredictedMotion, SteerableByGoals
from nap_newton.envs.tasks.common import (
    ControlTask,
    HoldTimer,
    StartCfg,
    heading,
    hold_frames,
    standing_start,
    to_heading_frame,
    unit_xy,
)
from nap_newton.geometry.rotations import heading_angle


@dataclass
class GoalCfg(StartCfg):
    goal_distance: tuple[float, float] = ranged((0.0, 6.0), ge=0.0)  # from the start, uniform
    # on a terrain curriculum the far end grows with the level: lo + (hi - lo) (level + 1) / levels
    distance_grows_with_level: bool = True
    goal_angle_deg: float = ranged(180.0, ge=0.0, le=180.0)  # bearing within +- this of the initial heading
    goal_height: tuple[float, float] = ranged((0.9, 0.92), ge=0.0)
    success_radius: float = ranged(0.3, gt=0.0)
    hold_s: float = ranged(0.5, gt=0.0)
    alpha1: float = ranged(4.0, ge=0.0)  # 2.0 on uneven terrain (paper's table: "4.0 / 2.0 (uneven)")
    alpha2: float = ranged(2.0, ge=0.0)
    lambda1: float = ranged(0.05, ge=0.0, le=1.0)  # orientation weight (0.35 uneven)
    lambda2: float = ranged(0.35, ge=0.0, le=1.0)  # stability weight
    c1: float = ranged(0.05, ge=0.0)
    c2: float = ranged(0.15, ge=0.0)
    beta1: float = ranged(2.0, ge=0.0)
    beta2: float = ranged(1.0, ge=0.0)
    near_radius: float = ranged(1.2, gt=0.0)  # beta1 inside, beta2 outside
    far_radius: float = ranged(6.0, gt=0.0)  # no stability penalty beyond
    v_threshold: float = ranged(0.6, ge=0.0)
    w_threshold: float = ranged(0.5, ge=0.0)
    sparse_reward: float = ranged(100.0, ge=0.0)
    end_on_success: bool = True  # false: the episode goes on (a waypoint list feeds the next goal)

    def __post_init__(self) -> None:
        if self.lambda1 + self.lambda2 > 1.0:
            raise ValueError(f"task: lambda1 + lambda2 must be <= 1, got {self.lambda1} + {self.lambda2}")
        for key in ("goal_distance", "goal_height"):
            lo, hi = getattr(self, key)
            if lo > hi:
                raise ValueError(f"task.{key}: the low end {lo} exceeds the high end {hi}")


class GoalTask(ControlTask, SteerableByGoals):
    cfg: GoalCfg
    obs_words = ("the pelvis goal minus the pelvis in the heading frame (3)", 3)

    def __init__(self, cfg: GoalCfg, env) -> None:
        super().__init__(cfg, env)
        n, dev = env.num_envs, env.device
        self.goal = torch.zeros(n, 3, device=dev)
        self.hold = HoldTimer(n, hold_frames(cfg.hold_s, env.frame_dt), dev)
        self.end_on_success = cfg.end_on_success  # a waypoint commander turns it off (keep_going_after_goals)
        self.reached = torch.zeros(n, dtype=torch.bool, device=dev)  # held long enough this frame
        self.done = torch.zeros(n, dtype=torch.bool, device=dev)  # succeeded this episode
        self.start_distance = torch.zeros(n, device=dev)  # on the ground, when the goal was set (goal_progress)

    def reset(self, env_ids: torch.Tensor) -> None:
        standing_start(self, env_ids, self.cfg)
        n, dev, c = len(env_ids), self.env.device, self.cfg
        start = self.scene.root_pos[env_ids]
        lo, hi = c.goal_distance
        dist = torch.rand(n, device=dev)
        cur = self.env.curriculum
        if cur is not None and cur.enabled and c.distance_grows_with_level:
            dist = dist * cur.level_fraction(env_ids)
        dist = lo + (hi - lo) * dist
        half = math.radians(c.goal_angle_deg)
        bearing = heading_angle(self.scene.root_rot[env_ids]) + torch.empty(n, device=dev).uniform_(-half, half)
        self.goal[env_ids, :2] = self.env.on_terrain(start[:, :2] + dist[:, None] * unit_xy(bearing))
        ground = self.env.ground_height(self.goal[env_ids, :2])
        self.goal[env_ids, 2] = ground + torch.empty(n, device=dev).uniform_(*c.goal_height)
        self.start_distance[env_ids] = self._ground_distance(env_ids)
        self.hold.reset(env_ids)
        self.reached[env_ids] = False
        self.done[env_ids] = False

    def task_obs(self) -> torch.Tensor:
        s = self.scene
        return to_heading_frame(self.goal - s.root_pos, s.root_rot)

    def reward(self) -> dict[str, torch.Tensor]:
        s, c = self.scene, self.cfg
        offset = self.goal - s.root_pos
        d = offset.norm(dim=-1)
        to_goal = offset[:, :2] / offset[:, :2].norm(dim=-1, keepdim=True).clamp_min(1e-6)
        facing = (heading(s.root_rot) * to_goal).sum(-1)
        ori = torch.where(d <= c.success_radius, 1.0, torch.exp(c.alpha2 * (facing - 1.0)))
        v, w = s.root_lin_vel.norm(dim=-1), s.root_ang_vel.norm(dim=-1)
        motion = c.c1 * torch.where(v > c.v_threshold, v, 0.0) + c.c2 * torch.where(w > c.w_threshold, w, 0.0)
        beta = torch.where(d < c.near_radius, c.beta1, torch.where(d < c.far_radius, c.beta2, 0.0))
        self.reached = self.hold.update(d <= c.success_radius)
        self.done |= self.reached
        return {
            "location": (1.0 - c.lambda1 - c.lambda2) * torch.exp(-c.alpha1 * d),
            "orientation": c.lambda1 * ori,
            "stability": -c.lambda2 * beta * motion,
            "success": c.sparse_reward * self.reached.float(),
        }

    def guidance_cost(self, env_ids: torch.Tensor, motion: PredictedMotion) -> torch.Tensor:
        """Mean pelvis-goal distance over the forecast frames."""
        return (motion.root_pos - self.goal[env_ids, None]).norm(dim=-1).mean(-1)

    def completed(self) -> torch.Tensor:
        return self.reached if self.end_on_success else torch.zeros_like(self.reached)

    def keep_going_after_goals(self) -> None:
        """A reached goal no longer ends the episode: a waypoint commander moves the goal on instead."""
        self.end_on_success = False

    def set_goals(self, env_ids: torch.Tensor, xy: torch.Tensor, height: float = 0.91) -> None:
        """Put the goal of worlds ``env_ids`` at ``xy`` (m, 2), ``height`` above the ground there (a steering
        script's waypoint); the hold timer starts again."""
        self.goal[env_ids, :2] = xy
        self.goal[env_ids, 2] = self.env.ground_height(xy) + height
        self.start_distance[env_ids] = self._ground_distance(env_ids)
        self.hold.reset(env_ids)

    def success(self, env_ids: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        return self.done[env_ids]

    def metrics(self, env_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        """The pelvis-goal distance at the end, and how much nearer on the ground than at the start the pelvis
        ended (m; negative: farther): a policy that stands still scores 0 whatever the goals' distances, so the
        training log shows walking toward the goals before any far goal is reached."""
        return {
            "goal_distance": (self.goal[env_ids] - self.scene.root_pos[env_ids]).norm(dim=-1),
            "goal_progress": self.start_distance[env_ids] - self._ground_distance(env_ids),
        }

    def _ground_distance(self, env_ids: torch.Tensor) -> torch.Tensor:
        return (self.goal[env_ids, :2] - self.scene.root_pos[env_ids, :2]).norm(dim=-1)

    def markers(self) -> dict[str, torch.Tensor]:
        return {"goal": self.goal}
