"""Typed training config (one YAML per task in rsl_configs/): env, task, runner, PPO and networks.

Field names under ``runner``, ``algorithm``, ``actor`` and ``critic`` are rsl-rl 5.5's own, so the dict handed to
``OnPolicyRunner`` is a plain ``to_dict`` of these dataclasses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from nap_newton.config import one_of, ranged
from nap_newton.envs.base import EnvCfg
from nap_newton.rl.distill import DistillCfg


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


@dataclass
class AlgorithmCfg:
    """rsl-rl PPO arguments, passed through unchanged."""

    class_name: str = "PPO"
    num_learning_epochs: int = ranged(5, ge=1)
    num_mini_batches: int = ranged(4, ge=1)
    clip_param: float = ranged(0.2, gt=0.0)
    # The discount per MDP step (one chunk of k frames); frame i of a chunk is weighted gamma ** (i / k) in the
    # chunk's reward, i.e. gamma ** (1 / k) per frame throughout (envs/chunked.py).
    gamma: float = ranged(0.99, gt=0.0, le=1.0)
    lam: float = ranged(0.95, ge=0.0, le=1.0)
    value_loss_coef: float = ranged(1.0, ge=0.0)
    entropy_coef: float = ranged(0.0, ge=0.0)
    learning_rate: float = ranged(3e-4, gt=0.0)
    max_grad_norm: float = ranged(1.0, gt=0.0)
    use_clipped_value_loss: bool = True
    schedule: str = "adaptive"
    desired_kl: float = ranged(0.01, gt=0.0)
    normalize_advantage_per_mini_batch: bool = False
    # nap_newton.rl.ppo:BoundPPO only: coef x the bound loss on the policy mean beyond +-action_bound (paper: 10, 1)
    bound_loss_coef: float | None = ranged(None, ge=0.0)
    action_bound: float | None = ranged(None, gt=0.0)
    # Samples per mini-batch (paper: 4096). Set, it decides num_mini_batches = num_envs x num_steps_per_env / it,
    # so the mini-batch stays the same size whatever --num-envs is; it must divide that product (a smaller
    # product is one mini-batch).
    mini_batch_size: int | None = ranged(None, ge=1)

    def __post_init__(self) -> None:
        bound = self.bound_loss_coef is not None or self.action_bound is not None
        if bound and not self.class_name.endswith("BoundPPO"):
            raise ValueError(
                f"algorithm: bound_loss_coef/action_bound need class_name nap_newton.rl.ppo:BoundPPO, "
                f"not {self.class_name}"
            )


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
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)
    actor: ModelCfg = field(default_factory=lambda: ModelCfg(distribution_cfg=DistributionCfg()))
    critic: ModelCfg = field(default_factory=ModelCfg)
    # Present: the run distils the tracker (its ``actor`` section is the teacher's network) into the latent action
    # model instead of running PPO (rl/distill.py).
    distill: DistillCfg | None = None
