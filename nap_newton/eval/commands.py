"""Steering scripts for play: a list of waypoints for the far-goal task, a timed list of velocity commands for
velocity control, fed to every world while the policy runs (what a user steering a character wants to see).

Waypoints: "x,y x,y ..." in metres, relative to each world's start; the next goal is set when the current one is
reached (the task's own success rule: pelvis within 0.3 m for 0.5 s) and the episode does not end there; after
the last, the goal stays. Velocities: "t:vx,vy ..." (seconds since the episode began: m/s), each held until the
next one's time.
"""

from __future__ import annotations

import torch

from nap_newton.envs.base import FrameEnv, SteerableByGoals, SteerableByVelocity


def parse_points(text: str) -> list[tuple[float, float]]:
    try:
        pts = [tuple(float(v) for v in p.split(",")) for p in text.split()]
    except ValueError:
        raise ValueError(f"waypoints: expected 'x,y x,y ...' in metres, got {text!r}") from None
    if not pts or any(len(p) != 2 for p in pts):
        raise ValueError(f"waypoints: expected 'x,y x,y ...' in metres, got {text!r}")
    return pts  # type: ignore[return-value]


def parse_tile(text: str) -> tuple[str, int]:
    """'stairs_up:3' -> ('stairs_up', 3): a terrain type (a sub-terrain's name) and a curriculum level."""
    name, sep, level = text.partition(":")
    if not sep or not name or not level.strip().isdigit():
        raise ValueError(f"tile: expected 'TYPE:LEVEL' (e.g. 'stairs_up:3'), got {text!r}")
    return name, int(level)


def hold_tile(fe: FrameEnv, tile: tuple[str, int]) -> None:
    """Restart every world of ``fe`` on one terrain tile (type, level) and keep it there for good, episode after
    episode (``TerrainCurriculum.hold``): a play on stairs, or a policy's success on one tile."""
    if fe.curriculum is None:
        raise ValueError("a terrain tile was asked for, but this environment is flat ground (no env.terrain)")
    fe.curriculum.hold(tile[1], tile[0])
    fe.reset(torch.arange(fe.num_envs, device=fe.device))


def parse_velocities(text: str) -> list[tuple[float, float, float]]:
    out = []
    try:
        for item in text.split():
            t, v = item.split(":")
            vx, vy = (float(x) for x in v.split(","))
            out.append((float(t), vx, vy))
    except ValueError:
        raise ValueError(f"velocities: expected 't:vx,vy ...' (s: m/s), got {text!r}") from None
    if not out or [c[0] for c in out] != sorted(c[0] for c in out):
        raise ValueError(f"velocities: expected times in increasing order, got {text!r}")
    return out


class WaypointCommander:
    """A frame hook (``FrameEnv.frame_hooks``) walking every world through the same waypoints."""

    def __init__(self, env: FrameEnv, points: list[tuple[float, float]]) -> None:
        task = env.task
        if not isinstance(task, SteerableByGoals):
            raise ValueError(f"waypoints need a task steerable by goals (the far-goal task), not {type(task).__name__}")
        task.keep_going_after_goals()
        self.env, self.task = env, task
        self.points = torch.tensor(points, dtype=torch.float32, device=env.device)
        n = env.num_envs
        self.index = torch.zeros(n, dtype=torch.long, device=env.device)
        self.start = env.scene.root_pos[:, :2].clone()
        self._apply(torch.arange(n, device=env.device))
        env.frame_hooks.append(self)

    def _apply(self, ids: torch.Tensor) -> None:
        self.task.set_goals(ids, self.start[ids] + self.points[self.index[ids]])

    def __call__(self, env: FrameEnv) -> None:
        new = env.frame_count == 1  # an episode just began: its own start, the first waypoint
        if bool(new.any()):
            ids = new.nonzero(as_tuple=False).squeeze(-1)
            self.start[ids] = env.scene.root_pos[ids, :2]
            self.index[ids] = 0
            self._apply(ids)
        hit = self.task.reached & (self.index < len(self.points) - 1)
        if bool(hit.any()):
            ids = hit.nonzero(as_tuple=False).squeeze(-1)
            self.index[ids] += 1
            self._apply(ids)


class VelocityCommander:
    """A frame hook setting every world's target velocity from a timed list."""

    def __init__(self, env: FrameEnv, commands: list[tuple[float, float, float]]) -> None:
        if not isinstance(env.task, SteerableByVelocity):
            raise ValueError(f"velocity commands need a task steerable by velocity, not {type(env.task).__name__}")
        self.env = env
        self.times = torch.tensor([c[0] for c in commands], device=env.device)
        self.values = torch.tensor([c[1:] for c in commands], dtype=torch.float32, device=env.device)
        self(env)
        env.frame_hooks.append(self)

    def __call__(self, env: FrameEnv) -> None:
        t = env.frame_count.float() * env.frame_dt
        k = (torch.searchsorted(self.times, t, right=True) - 1).clamp(min=0)
        env.task.set_command(torch.arange(env.num_envs, device=env.device), self.values[k])
