"""Algorithm name -> (config dataclass, rsl-rl sections): the one list of training algorithms a config's
``algorithm.name`` may name, like the task and action-layer registries. Adding one is a module with its config
dataclass and its ``rsl_sections``, a line here, and a YAML ``algorithm:`` section (docs/extending.md)."""

from __future__ import annotations

from typing import Any

from nap_newton.config import ConfigError, from_dict
from nap_newton.rl.algorithm import AlgorithmCfg, AlgorithmEntry
from nap_newton.rl.distill import DistillCfg, distill_sections, load_teacher
from nap_newton.rl.ppo import BoundPPOCfg, PPOCfg, ppo_sections

ALGORITHMS: dict[str, AlgorithmEntry] = {
    "ppo": AlgorithmEntry(PPOCfg, ppo_sections),  # rsl-rl's PPO
    "bound_ppo": AlgorithmEntry(BoundPPOCfg, ppo_sections),  # NaP's: PPO with the bound loss (rl/ppo.py)
    "distill": AlgorithmEntry(DistillCfg, distill_sections, reinforcement=False, load_teacher=load_teacher),
}


def get_algorithm(name: str) -> AlgorithmEntry:
    if name not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm '{name}'; valid algorithms: {', '.join(sorted(ALGORITHMS))}")
    return ALGORITHMS[name]


def algorithm_config(data: dict[str, Any] | None, where: str = "algorithm") -> AlgorithmCfg:
    """Validate a YAML ``algorithm:`` mapping against its algorithm's dataclass (``name`` picks it, default
    ppo); unknown keys and bad values are errors naming ``algorithm.<key>``."""
    data = dict(data or {})
    name = data.get("name", "ppo")
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name: expected an algorithm name, got {name!r}")
    return from_dict(get_algorithm(name).cfg_cls, data, where)
