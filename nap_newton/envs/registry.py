"""Task name -> (task class, task config dataclass). The one list of tasks the scripts accept.

The shipped tasks are named by "module:Name" and imported on first use, so that listing them (every script's
``--help`` and its refusal of an unknown task) imports no simulator; a task of your own may give its classes
directly (docs/extending.md)."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from nap_newton.config import ConfigError, from_dict

if TYPE_CHECKING:
    from nap_newton.envs.base import Task


def _resolve(ref: type | str) -> Any:
    if not isinstance(ref, str):
        return ref
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class TaskEntry:
    task: type | str  # the Task subclass, or "module:Name"
    cfg: type | str  # its config dataclass, or "module:Name"
    config: str  # the default training config in rsl_configs/

    @property
    def task_cls(self) -> type[Task]:
        return _resolve(self.task)

    @property
    def cfg_cls(self) -> type:
        return _resolve(self.cfg)


def _shipped(module: str, name: str, config: str) -> TaskEntry:
    return TaskEntry(f"nap_newton.envs.tasks.{module}:{name}Task", f"nap_newton.envs.tasks.{module}:{name}Cfg", config)


TASKS: dict[str, TaskEntry] = {
    "stand": _shipped("stand", "Stand", "stand.yaml"),
    "track": _shipped("track", "Track", "track.yaml"),
    "distill": _shipped("track", "Track", "distill.yaml"),  # tracking, trained by distillation
    # the NaP tasks (docs/method.md section 7); their configs share rsl_configs/nap_base.yaml
    "goal": _shipped("goal", "Goal", "nap_goal.yaml"),
    "reach": _shipped("reach", "Reach", "nap_reach.yaml"),
    "velocity": _shipped("velocity", "Velocity", "nap_velocity.yaml"),
    "sit": _shipped("sit", "Sit", "nap_sit.yaml"),
}


def get_task(name: str) -> TaskEntry:
    if name not in TASKS:
        raise ConfigError(f"unknown task '{name}'; valid tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]


def task_config(name: str, data: dict[str, Any]) -> Any:
    """Validate a YAML ``task:`` mapping against the task's dataclass (unknown keys name themselves)."""
    return from_dict(get_task(name).cfg_cls, data, "task")
