"""What every training algorithm shares: the YAML ``algorithm:`` section's common keys, what it reads of the
training config, and the entry the registry (rl/registry.py) keeps for it. ``algorithm.name`` picks the section's
dataclass, as ``action.name`` picks an action layer's and the task name a task's (docs/extending.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from nap_newton.config import ranged


@dataclass
class AlgorithmCfg:
    """The keys every algorithm has: its registry name, and the discount per MDP step, which the chunked env
    also uses to weight the frames inside a chunk (envs/chunked.py)."""

    name: str = "ppo"
    # The discount per MDP step (one chunk of k frames); frame i of a chunk is weighted gamma ** (i / k) in the
    # chunk's reward, i.e. gamma ** (1 / k) per frame throughout (envs/chunked.py).
    gamma: float = ranged(0.99, gt=0.0, le=1.0)

    def teacher_checkpoint(self) -> str | None:
        """The checkpoint an algorithm that learns from a teacher reads (``--teacher`` overrides); None: none."""
        return None


class TrainConfig(Protocol):
    """What an algorithm's ``rsl_sections`` reads of the training config (rl/config.TrainCfg)."""

    num_envs: int
    algorithm: Any  # the algorithm's own dataclass
    actor: Any  # rl.config.ModelCfg: ``rsl_dict()`` gives rsl-rl's network section
    critic: Any
    runner: Any  # rl.config.RunnerCfg


@dataclass(frozen=True)
class AlgorithmEntry:
    """One registered algorithm: its config dataclass, and the sections of rsl-rl's runner dict it fills (its
    ``algorithm`` and the networks it trains: ``actor``/``critic`` for PPO, ``student``/``teacher`` for
    distillation)."""

    cfg_cls: type[AlgorithmCfg]
    rsl_sections: Callable[[TrainConfig], dict[str, Any]]
    reinforcement: bool = True  # rewards and a stochastic actor (PPO); False: imitation of a teacher
    # loads the teacher checkpoint into a fresh run (runner, checkpoint path); None: the algorithm has no teacher
    load_teacher: Callable[[Any, Path], None] | None = None
