"""``sit``: sofa sitting (paper: location reward, Eq. 4 with alpha1 15, on the pelvis and the seat target).

The sofa is static boxes (a seat, a backrest, two armrests) at the origin of every world, its front facing +x;
the character starts in front of it with the sofa 0.95-1.05 m behind it (``sofa_distance``, pelvis to seat
centre) and the sofa turned within +-30 deg of the character's heading (``sofa_yaw_deg``). The seat target is the
pelvis position of a person seated at the middle of the seat: ``target_depth`` behind the seat's centre, at the
seat's height plus the pelvis origin's height above its own lowest point in the zero pose.

Per frame R = exp(-a1 |p_target - p_pelvis|). Success (the spec sets the region, this project the time): pelvis
within 0.15 m horizontally and 0.1 m vertically of the target for ``hold_s`` at some point of the episode; the
episode is not cut short (the reward has no sparse bonus, so staying seated keeps paying). Observation:
proprioception, then the target (3), the sofa centre (3) and the sofa's facing direction (2), all in the
heading frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import newton
import torch
import warp as wp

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
from nap_newton.humanoid.features import humanoid_fk, lowest_points


@dataclass
class SitCfg(StartCfg):
    sofa_distance: tuple[float, float] = ranged((0.95, 1.05), gt=0.0)
    sofa_yaw_deg: float = ranged(30.0, ge=0.0, le=180.0)  # sofa yaw relative to the character, uniform +-
    seat_height: float = ranged(0.42, gt=0.0)  # top of the seat cushion
    seat_depth: float = ranged(0.6, gt=0.0)
    seat_width: float = ranged(1.8, gt=0.0)
    back_height: float = ranged(0.85, gt=0.0)  # top of the backrest above the ground
    back_thickness: float = ranged(0.2, gt=0.0)
    arm_height: float = ranged(0.62, gt=0.0)
    arm_width: float = ranged(0.15, gt=0.0)
    target_depth: float = ranged(0.05, ge=0.0)  # seat target behind the seat centre
    success_xy: float = ranged(0.15, gt=0.0)
    success_z: float = ranged(0.1, gt=0.0)
    hold_s: float = ranged(0.5, gt=0.0)
    alpha1: float = ranged(15.0, ge=0.0)
    friction: float = ranged(1.0, ge=0.0)


def sofa_boxes(c: SitCfg) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre, half extents) of the sofa's boxes in its own frame (seat centre on the ground at the origin,
    front towards +x)."""
    d, w = c.seat_depth / 2, c.seat_width / 2
    t, a = c.back_thickness / 2, c.arm_width / 2
    return [
        ((0.0, 0.0, c.seat_height / 2), (d, w, c.seat_height / 2)),  # seat
        ((-d - t, 0.0, c.back_height / 2), (t, w + 2 * a, c.back_height / 2)),  # backrest
        ((0.0, w + a, c.arm_height / 2), (d, a, c.arm_height / 2)),  # left arm
        ((0.0, -w - a, c.arm_height / 2), (d, a, c.arm_height / 2)),  # right arm
    ]


def seated_pelvis_height(c: SitCfg) -> float:
    """The seat's height plus how far the pelvis origin sits above the pelvis' lowest point in the zero pose."""
    pos, rot = humanoid_fk(torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 0.0, 1.0]]), torch.zeros(1, spec.NUM_DOFS))
    pelvis_low = lowest_points(pos, rot)[0, 0].item()  # root at height 0: the pelvis geom's lowest point
    return c.seat_height - pelvis_low


class SitTask(ControlTask):
    cfg: SitCfg
    obs_words = ("the seat target minus the pelvis (3), the sofa centre minus the pelvis (3) and the sofa's facing "
                 "direction (2), in the heading frame", 8)  # fmt: skip

    @classmethod
    def add_static(cls, cfg: SitCfg, builder: newton.ModelBuilder, num_envs: int) -> None:
        shape = newton.ModelBuilder.ShapeConfig(mu=cfg.friction, restitution=0.0)
        for i, (centre, half) in enumerate(sofa_boxes(cfg)):
            builder.add_shape_box(
                -1,
                xform=wp.transform(centre, wp.quat_identity()),
                hx=half[0],
                hy=half[1],
                hz=half[2],
                cfg=shape,
                label=f"sofa_{i}",
            )

    def scenery(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        return sofa_boxes(self.cfg)

    def __init__(self, cfg: SitCfg, env) -> None:
        n, dev = env.num_envs, env.device
        self.target = torch.tensor([-cfg.target_depth, 0.0, seated_pelvis_height(cfg)], device=dev).expand(n, 3)
        self.sofa_centre = torch.zeros(n, 3, device=dev)
        self.sofa_dir = torch.tensor([1.0, 0.0], device=dev).expand(n, 2)
        self.hold = HoldTimer(n, hold_frames(cfg.hold_s, env.frame_dt), dev)
        self.done = torch.zeros(n, dtype=torch.bool, device=dev)
        super().__init__(cfg, env)

    def reset(self, env_ids: torch.Tensor) -> None:
        """The sofa is fixed, so the character is placed around it: facing yaw = -(sofa yaw relative to the
        character), standing ``sofa_distance`` in front of the seat centre along its own heading."""
        n, dev, c = len(env_ids), self.env.device, self.cfg
        half = math.radians(c.sofa_yaw_deg)
        yaw = torch.empty(n, device=dev).uniform_(-half, half)
        dist = torch.empty(n, device=dev).uniform_(*c.sofa_distance)
        standing_start(self, env_ids, c, yaw=yaw, xy=dist[:, None] * unit_xy(yaw))
        self.hold.reset(env_ids)
        self.done[env_ids] = False

    def task_obs(self) -> torch.Tensor:
        s = self.scene
        rot = s.root_rot
        return torch.cat(
            (
                to_heading_frame(self.target - s.root_pos, rot),
                to_heading_frame(self.sofa_centre - s.root_pos, rot),
                to_heading_frame(self.sofa_dir, rot),
            ),
            dim=-1,
        )

    def reward(self) -> dict[str, torch.Tensor]:
        c, p = self.cfg, self.scene.root_pos
        off = self.target - p
        inside = (off[:, :2].norm(dim=-1) <= c.success_xy) & (off[:, 2].abs() <= c.success_z)
        self.done |= self.hold.update(inside)
        return {"location": torch.exp(-c.alpha1 * off.norm(dim=-1))}

    def guidance_cost(self, env_ids: torch.Tensor, motion: PredictedMotion) -> torch.Tensor:
        """Mean pelvis-seat-target distance over the forecast frames."""
        return (motion.root_pos - self.target[env_ids, None]).norm(dim=-1).mean(-1)

    def success(self, env_ids: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        return self.done[env_ids]

    def metrics(self, env_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        off = self.target[env_ids] - self.scene.root_pos[env_ids]
        return {"seat_distance_xy": off[:, :2].norm(dim=-1), "seat_distance_z": off[:, 2].abs()}

    def markers(self) -> dict[str, torch.Tensor]:
        return {"seat_target": self.target}
