"""Task name -> (task class, task config dataclass). The one list of tasks the scripts accept."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from nap_newton.config import ConfigError, from_dict
from nap_newton.envs.base import Task
from nap_newton.envs.tasks.goal import GoalCfg, GoalTask
from nap_newton.envs.tasks.reach import ReachCfg, ReachTask
from nap_newton.envs.tasks.sit import SitCfg, SitTask
from nap_newton.envs.tasks.stand import StandCfg, StandTask
from nap_newton.envs.tasks.track import TrackCfg, TrackTask
from nap_newton.envs.tasks.velocity import VelocityCfg, VelocityTask


@dataclass(frozen=True)
class TaskEntry:
    task_cls: type[Task]
    cfg_cls: type
    config: str  # the default training config in rsl_configs/


TASKS: dict[str, TaskEntry] = {
    "stand": TaskEntry(StandTask, StandCfg, "stand.yaml"),
    "track": TaskEntry(TrackTask, TrackCfg, "track.yaml"),
    "distill": TaskEntry(TrackTask, TrackCfg, "distill.yaml"),  # tracking, trained by distillation
    # the NaP tasks (docs/method.md section 7); their configs share rsl_configs/nap_base.yaml
    "goal": TaskEntry(GoalTask, GoalCfg, "nap_goal.yaml"),
    "reach": TaskEntry(ReachTask, ReachCfg, "nap_reach.yaml"),
    "velocity": TaskEntry(VelocityTask, VelocityCfg, "nap_velocity.yaml"),
    "sit": TaskEntry(SitTask, SitCfg, "nap_sit.yaml"),
}


def get_task(name: str) -> TaskEntry:
    if name not in TASKS:
        raise ConfigError(f"unknown task '{name}'; valid tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]


def task_config(name: str, data: dict[str, Any]) -> Any:
    """Validate a YAML ``task:`` mapping against the task's dataclass (unknown keys name themselves)."""
    return from_dict(get_task(name).cfg_cls, data, "task")
