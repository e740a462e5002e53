"""``velocity``: velocity control (paper Eq. 7; constants in docs/method.md section 7).

Each episode draws a target horizontal velocity: a speed uniform in [0, ``max_speed``] and a direction uniform
over the circle (d_target; also the heading to hold at speed 0). Per frame, with v the pelvis velocity on the
ground plane and d_fwd the facing direction,

    e = 1 - (d_fwd . d_target + 1) / 2,   lambda = e / (e + 0.05)
    R = (1 - lambda) exp(-a3 |v_target - v|^2) + lambda (d_fwd . d_target + 1) / 2

Training follows time-varying targets (the paper: "track time-varying target speeds and headings"): with
``change_every_s`` set, a world draws a new speed and direction after a time uniform in that range, within the
episode (rsl_configs/nap_velocity.yaml: every 2-4 s). Evaluation keeps the paper's protocol, one target per
200-frame episode (rsl_configs/eval_velocity.yaml sets ``change_every_s: null``): velocity error = mean
|v_target - v| over the frames after a 90-frame transition, success = no fall. Observation: proprioception, then
v_target and d_target in the heading frame (4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from nap_newton.config import ranged
from nap_newton.envs.base import PredictedMotion, SteerableByVelocity
from nap_newton.envs.tasks.common import ControlTask, StartCfg, heading, standing_start, to_heading_frame, unit_xy


@dataclass
class VelocityCfg(StartCfg):
    max_speed: float = ranged(3.0, ge=0.0)
    alpha3: float = ranged(0.25, ge=0.0)
    heading_eps: float = ranged(0.05, gt=0.0)  # lambda = e / (e + heading_eps)
    transition_frames: int = ranged(90, ge=0)  # frames left out of the velocity error
    change_every_s: tuple[float, float] | None = ranged(None, gt=0.0)  # None: one target per episode

    def __post_init__(self) -> None:
        if self.change_every_s is not None and self.change_every_s[0] > self.change_every_s[1]:
            raise ValueError(f"task.change_every_s: the low end {self.change_every_s[0]} exceeds the high end")


class VelocityTask(ControlTask, SteerableByVelocity):
    cfg: VelocityCfg
    obs_words = ("the target velocity (2) and direction (2) in the heading frame", 4)

    def __init__(self, cfg: VelocityCfg, env) -> None:
        super().__init__(cfg, env)
        n, dev = env.num_envs, env.device
        self.direction = torch.zeros(n, 2, device=dev)
        self.speed = torch.zeros(n, device=dev)
        self.err_sum = torch.zeros(n, device=dev)
        self.err_frames = torch.zeros(n, dtype=torch.long, device=dev)
        self.next_change = torch.full((n,), torch.iinfo(torch.long).max, dtype=torch.long, device=dev)

    @property
    def target_velocity(self) -> torch.Tensor:
        return self.speed[:, None] * self.direction

    def reset(self, env_ids: torch.Tensor) -> None:
        standing_start(self, env_ids, self.cfg)
        self.env.frame_count[env_ids] = 0  # the next change counts from the episode's first frame
        self._new_targets(env_ids)
        self.err_sum[env_ids] = 0.0
        self.err_frames[env_ids] = 0

    def _new_targets(self, env_ids: torch.Tensor) -> None:
        n, dev, c = len(env_ids), self.env.device, self.cfg
        self.direction[env_ids] = unit_xy(torch.empty(n, device=dev).uniform_(-math.pi, math.pi))
        self.speed[env_ids] = torch.empty(n, device=dev).uniform_(0.0, c.max_speed)
        if c.change_every_s is not None:
            lo, hi = c.change_every_s
            frames = (torch.empty(n, device=dev).uniform_(lo, hi) / self.env.frame_dt).round().long().clamp_min(1)
            self.next_change[env_ids] = self.env.frame_count[env_ids] + frames

    def pre_frame(self) -> None:
        """Worlds whose target has run its time draw a new one (training with ``change_every_s``)."""
        if self.cfg.change_every_s is None:
            return
        ids = (self.env.frame_count >= self.next_change).nonzero(as_tuple=False).squeeze(-1)
        if ids.numel():
            self._new_targets(ids)

    def set_command(self, env_ids: torch.Tensor, velocity: torch.Tensor) -> None:
        """A steering script's command: target velocity (m, 2) on the ground plane; at speed 0 the heading target
        stays as it was."""
        speed = velocity.norm(dim=-1)
        self.speed[env_ids] = speed
        self.next_change[env_ids] = torch.iinfo(torch.long).max  # a commanded world no longer draws its own
        moving = speed > 1e-6
        self.direction[env_ids[moving]] = velocity[moving] / speed[moving, None]

    def task_obs(self) -> torch.Tensor:
        rot = self.scene.root_rot
        return torch.cat((to_heading_frame(self.target_velocity, rot), to_heading_frame(self.direction, rot)), -1)

    def reward(self) -> dict[str, torch.Tensor]:
        s, c = self.scene, self.cfg
        gap = self.target_velocity - s.root_lin_vel[:, :2]
        align = ((heading(s.root_rot) * self.direction).sum(-1) + 1.0) / 2.0
        e = 1.0 - align
        lam = e / (e + c.heading_eps)
        after = self.env.frame_count > c.transition_frames  # frame_count is 1 after the first frame
        self.err_sum += torch.where(after, gap.norm(dim=-1), 0.0)
        self.err_frames += after.long()
        return {
            "velocity": (1.0 - lam) * torch.exp(-c.alpha3 * gap.square().sum(-1)),
            "heading": lam * align,
        }

    def guidance_cost(self, env_ids: torch.Tensor, motion: PredictedMotion) -> torch.Tensor:
        """Mean squared horizontal velocity error over the forecast frames."""
        gap = motion.root_lin_vel[..., :2] - self.target_velocity[env_ids, None]
        return gap.square().sum(-1).mean(-1)

    def metrics(self, env_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        frames = self.err_frames[env_ids]
        err = torch.where(frames > 0, self.err_sum[env_ids] / frames.clamp_min(1), float("nan"))
        return {"velocity_error": err, "target_speed": self.speed[env_ids]}

    def markers(self) -> dict[str, torch.Tensor]:
        """A point 1 m ahead of the pelvis along the target velocity (scaled by speed / max speed)."""
        s = self.scene
        p = s.root_pos.clone()
        p[:, :2] += self.target_velocity / max(self.cfg.max_speed, 1e-6)
        return {"velocity_target": p}
