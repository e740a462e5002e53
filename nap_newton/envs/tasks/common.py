"""What the character-control tasks share: a standing start, heading-frame geometry, a hold timer, and one
observation layout (proprioception followed by the task's own inputs, for actor and critic alike).

The NaP tasks (docs/method.md section 7) follow one pattern: sample a target at reset, observe it in
the character's heading frame, reward by the paper's equations, and judge success by a distance held for a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch

from nap_newton.config import one_of, ranged
from nap_newton.envs.base import Task
from nap_newton.geometry.rotations import euler_xyz_to_quat, heading_angle, quat_mul, yaw_quat
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import humanoid_fk, lowest_points


@dataclass
class StartCfg:
    """What the control tasks' configs share: a standing start (a pose with small hinge and tilt noise, dropped
    5 mm above the ground) and the opt-in terrain height map."""

    # rest: arms down (``spec.REST_POSE``); zero: every hinge at 0, arms out (what policies trained before
    # 2026-12-22 evening started from; their committed configs say so)
    pose: str = one_of("rest", ("rest", "zero"))
    pose_noise: float = ranged(0.05, ge=0.0)  # std of the initial hinge angles (rad), clipped at 2 std
    tilt_noise: float = ranged(0.02, ge=0.0)  # std of the initial root roll/pitch (rad)
    height_map: bool = False  # add the terrain height map (1024) as observation group "height_map"


def standing_start(
    task: Task, env_ids: torch.Tensor, cfg: StartCfg, yaw: torch.Tensor | None = None, xy: torch.Tensor | None = None
) -> None:
    """Reset ``env_ids`` standing at ``xy`` (default: the world's spawn point) facing ``yaw`` (default: uniform),
    lowest geom point 5 mm above the ground there."""
    env = task.env
    n, dev = len(env_ids), env.device
    dof = (torch.randn(n, spec.NUM_DOFS, device=dev) * cfg.pose_noise).clamp(-2 * cfg.pose_noise, 2 * cfg.pose_noise)
    if cfg.pose == "rest":
        dof = dof + torch.as_tensor(spec.rest_pose(), dtype=dof.dtype, device=dev)
    tilt = torch.randn(n, 2, device=dev) * cfg.tilt_noise
    if yaw is None:
        yaw = torch.empty(n, device=dev).uniform_(-math.pi, math.pi)
    rot = quat_mul(yaw_quat(yaw), euler_xyz_to_quat(torch.stack((tilt[:, 0], tilt[:, 1], torch.zeros_like(yaw)), -1)))
    root = env.spawn_points(env_ids).clone()
    if xy is not None:
        root[:, :2] = xy
        root[:, 2] = env.ground_height(xy)
    pos, brot = humanoid_fk(torch.zeros(n, 3, device=dev), rot, dof)
    root[:, 2] += 0.005 - lowest_points(pos, brot).min(dim=1).values
    task.scene.reset(env_ids, root, rot, dof)


def heading(root_rot: torch.Tensor) -> torch.Tensor:
    """(n, 2) unit vector of the character's facing direction on the ground (the pelvis x axis, as in PHC)."""
    a = heading_angle(root_rot)
    return torch.stack((torch.cos(a), torch.sin(a)), dim=-1)


def to_heading_frame(vec: torch.Tensor, root_rot: torch.Tensor) -> torch.Tensor:
    """World vectors (n, 3) or (n, 2) -> the character's heading frame (x forward, y left, z up)."""
    a = -heading_angle(root_rot)
    c, s = torch.cos(a), torch.sin(a)
    x, y = vec[:, 0], vec[:, 1]
    out = torch.stack((c * x - s * y, s * x + c * y), dim=-1)
    return torch.cat((out, vec[:, 2:]), dim=-1)


def unit_xy(angle: torch.Tensor) -> torch.Tensor:
    return torch.stack((torch.cos(angle), torch.sin(angle)), dim=-1)


class HoldTimer:
    """Frames a condition has held without a break, per world; ``update`` says where it has just held long enough
    (once per stretch: it fires on the frame the count reaches ``frames``)."""

    def __init__(self, num_envs: int, frames: int, device: torch.device) -> None:
        self.frames = max(int(frames), 1)
        self.count = torch.zeros(num_envs, dtype=torch.long, device=device)

    def update(self, condition: torch.Tensor) -> torch.Tensor:
        self.count = torch.where(condition, self.count + 1, torch.zeros_like(self.count))
        return self.count == self.frames

    def reset(self, env_ids: torch.Tensor) -> None:
        self.count[env_ids] = 0


def hold_frames(seconds: float, frame_dt: float) -> int:
    """A hold of ``seconds`` in whole frames (0.5 s at 30 Hz: 15)."""
    return max(round(seconds / frame_dt), 1)


class ControlTask(Task):
    """A task of steering the character: observations are proprioception then ``task_obs()`` (both groups);
    each adds its target markers for rendering. ``obs_words`` says what ``task_obs`` holds and how many numbers,
    for layouts read outside the training stack (an exported controller's controller.json)."""

    obs_words: ClassVar[tuple[str, int] | None] = None

    def task_obs(self) -> torch.Tensor:
        """(n, d) the task's inputs in the character's heading frame."""
        raise NotImplementedError

    def observations(self) -> dict[str, torch.Tensor]:
        """``policy`` and ``critic``: proprioception then the task's inputs. With ``height_map`` (terrain), the
        parts as their own groups as well, for a model that encodes them separately (rl/models.py's
        ``TaskEncoderMLPModel``): ``proprio``, ``task`` and ``height_map`` (1024)."""
        proprio, task = self.env.proprioception(), self.task_obs()
        obs = torch.cat((proprio, task), dim=-1)
        groups = {"policy": obs, "critic": obs}
        if self.cfg.height_map:
            groups.update(proprio=proprio, task=task, height_map=self.env.height_map())
        return groups
