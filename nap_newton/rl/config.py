"""Typed training config (one YAML per task in rsl_configs/): env, task, action layer, runner, algorithm and
networks.

Field names under ``runner``, ``actor`` and ``critic`` are rsl-rl 5.5's own, so the dict handed to
``OnPolicyRunner`` is a plain ``to_dict`` of these dataclasses; ``algorithm.name`` picks the algorithm's own
dataclass from the registry (rl/registry.py), which also writes its part of that dict.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from nap_newton.config import one_of, ranged, section, to_dict
from nap_newton.envs.base import EnvCfg
from nap_newton.rl.algorithm import AlgorithmCfg
from nap_newton.rl.ppo import PPOCfg
from nap_newton.rl.registry import algorithm_config


@dataclass
class DistributionCfg:
    class_name: str = "GaussianDistribution"
    init_std: float = ranged(1.0, gt=0.0)
    std_type: str = "scalar"
    learn_std: bool = True


@dataclass
class ModelCfg:
    class_name: str = "MLPModel"
    hidden_dims: list[int] = ranged(ge=1, default_factory=lambda: [512, 256, 128])
    activation: str = "elu"
    obs_normalization: bool = True
    distribution_cfg: DistributionCfg | None = None
    # nap_newton.rl.models:TaskEncoderMLPModel only: the groups encoded by the task MLP, and its widths
    task_groups: list[str] | None = None
    task_hidden_dims: list[int] | None = ranged(None, ge=1)

    def rsl_dict(self) -> dict[str, Any]:
        """The network's config as its class takes it: the keys only some classes know left out where unset."""
        d = to_dict(self)
        for key in ("task_groups", "task_hidden_dims"):
            if d[key] is None:
                del d[key]
        return d


@dataclass
class RunnerCfg:
    num_steps_per_env: int = ranged(32, ge=1)
    save_interval: int = ranged(50, ge=1)  # iterations per chunk (each ends with a checkpoint)
    experiment_name: str = "default"
    obs_groups: dict[str, list[str]] = field(default_factory=lambda: {"actor": ["policy"], "critic": ["critic"]})
    logger: str = "tensorboard"
    check_for_nan: bool = True


@dataclass
class TrainCfg:
    seed: int = 1
    num_envs: int = ranged(16, ge=1)
    max_iterations: int = ranged(100, ge=1)
    # Scale of the actor's output layer at initialisation (None: rsl-rl's default). Small values start the
    # policy near action 0, which for PD targets is the standing pose rather than a random offset from it.
    actor_output_init_scale: float | None = ranged(None, gt=0.0)
    # divide rewards by the running std of the discounted return at the rsl-rl boundary (rl/vecenv.py)
    reward_normalization: bool = False
    # float32 matrix products on a GPU: "high" lets them use TF32 (the tracker's PPO update 0.31 -> 0.17 s an
    # iteration on an H100, docs/benchmarks.md); "highest" keeps full fp32. The CPU computes fp32 either way.
    matmul_precision: str = one_of("high", ("highest", "high", "medium"))
    env: EnvCfg = field(default_factory=EnvCfg)
    task: dict[str, Any] = field(default_factory=dict)  # validated against the task's own dataclass
    # the action layer: ``name`` (actions/registry.py), ``chunk`` (frames per MDP step) and the layer's own keys,
    # validated against its dataclass
    action: dict[str, Any] = field(default_factory=dict)
    runner: RunnerCfg = field(default_factory=RunnerCfg)
    # ``name`` picks the algorithm (rl/registry.py: ppo, bound_ppo, distill) and its keys
    algorithm: AlgorithmCfg = section(algorithm_config, PPOCfg)
    actor: ModelCfg = field(default_factory=lambda: ModelCfg(distribution_cfg=DistributionCfg()))
    # PPO's networks; distillation reads ``actor`` as its teacher's network (rl/distill.py)
    critic: ModelCfg = field(default_factory=ModelCfg)
