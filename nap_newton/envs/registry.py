"""Task name -> (task class, task config dataclass). The one list of tasks the scripts accept."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from nap_newton.config import ConfigError, from_dict
from nap_newton.envs.base import Task
from nap_newton.envs.tasks.stand import StandCfg, StandTask
from nap_newton.envs.tasks.track import TrackCfg, TrackTask


@dataclass(frozen=True)
class TaskEntry:
    task_cls: type[Task]
    cfg_cls: type


TASKS: dict[str, TaskEntry] = {
    "stand": TaskEntry(StandTask, StandCfg),
    "track": TaskEntry(TrackTask, TrackCfg),
    "distill": TaskEntry(TrackTask, TrackCfg),  # tracking, trained by distillation (rsl_configs/distill.yaml)
}


def get_task(name: str) -> TaskEntry:
    if name not in TASKS:
        raise ConfigError(f"unknown task '{name}'; valid tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]


def task_config(name: str, data: dict[str, Any]) -> Any:
    """Validate a YAML ``task:`` mapping against the task's dataclass (unknown keys name themselves)."""
    return from_dict(get_task(name).cfg_cls, data, "task")
