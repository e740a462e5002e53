"""``stand``: keep balance from randomised initial poses under random pushes.

Reward per frame: upright pelvis and chest, pelvis height near standing height, little root drift, calm
joints, alive bonus. Every term is a weighted value in [0, 1], so a frame survived always adds reward: with
an unbounded penalty (e.g. on joint speed) a flailing policy learns that falling early pays.
Observation groups: ``policy`` and ``critic`` both get the 358-d proprioception.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from nap_newton.config import ranged
from nap_newton.envs.base import Task
from nap_newton.envs.tasks.common import StartCfg, standing_start
from nap_newton.geometry.rotations import quat_rotate
from nap_newton.humanoid import spec

CHEST = spec.BODY_NAMES.index("Chest")


@dataclass
class StandCfg(StartCfg):
    push_interval_s: tuple[float, float] = ranged((2.0, 4.0), gt=0.0)
    push_velocity: float = ranged(0.5, ge=0.0)  # max horizontal root velocity change per push (m/s)
    target_height: float = ranged(0.92, gt=0.0)
    w_upright: float = ranged(0.3, ge=0.0)
    w_height: float = ranged(0.3, ge=0.0)
    w_still: float = ranged(0.2, ge=0.0)
    w_calm: float = ranged(0.1, ge=0.0)
    w_alive: float = ranged(0.1, ge=0.0)


class StandTask(Task):
    cfg: StandCfg

    def __init__(self, cfg: StandCfg, env) -> None:
        super().__init__(cfg, env)
        n, dev = env.num_envs, env.device
        self._next_push = torch.zeros(n, dtype=torch.long, device=dev)
        self._z = torch.tensor([0.0, 0.0, 1.0], device=dev)

    def _push_frames(self, count: int) -> torch.Tensor:
        lo, hi = self.cfg.push_interval_s
        dt = self.env.frame_dt
        return (torch.empty(count, device=self.env.device).uniform_(lo, hi) / dt).long()

    def reset(self, env_ids: torch.Tensor) -> None:
        standing_start(self, env_ids, self.cfg)
        self._next_push[env_ids] = self._push_frames(len(env_ids))

    def pre_frame(self) -> None:
        if self.cfg.push_velocity <= 0:
            return
        due = (self.env.frame_count >= self._next_push).nonzero(as_tuple=False).squeeze(-1)
        if due.numel() == 0:
            return
        dv = torch.empty(len(due), 2, device=self.env.device).uniform_(-self.cfg.push_velocity, self.cfg.push_velocity)
        self.scene.joint_qd[due, 0:2] += dv
        self._next_push[due] = self.env.frame_count[due] + self._push_frames(len(due))

    def observations(self) -> dict[str, torch.Tensor]:
        p = self.env.proprioception()
        obs = {"policy": p, "critic": p}
        if self.cfg.height_map:
            obs["height_map"] = self.env.height_map()
        return obs

    def reward(self) -> dict[str, torch.Tensor]:
        s, c = self.scene, self.cfg
        z = self._z.expand(self.env.num_envs, 3)
        up_pelvis = quat_rotate(s.body_rot[:, 0], z)[:, 2]
        up_chest = quat_rotate(s.body_rot[:, CHEST], z)[:, 2]
        height_err = s.root_pos[:, 2] - c.target_height
        return {
            "upright": c.w_upright * torch.exp(-3.0 * ((1.0 - up_pelvis) + (1.0 - up_chest))),
            "height": c.w_height * torch.exp(-((height_err / 0.1) ** 2)),
            "still": c.w_still * torch.exp(-2.0 * (s.root_lin_vel[:, :2] ** 2).sum(-1)),
            "calm": c.w_calm * torch.exp(-0.002 * (s.dof_vel**2).sum(-1)),
            "alive": torch.full_like(up_pelvis, c.w_alive),
        }
