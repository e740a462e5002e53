"""PPO with the paper's bound loss: L = L_clip + b1 L_value + b2 L_bound (paper Eq. 8; docs/method.md section 6).

The NaP policy's action is the prior's initial noise, which the layer clamps to +-1 (the range the prior saw in
training). Nothing else clips the action, so instead of a squashing function the loss pushes the policy *mean*
back into the box: L_bound = mean over the batch of sum over dims [max(mu - 1, 0)^2 + min(mu + 1, 0)^2].

rsl-rl 5.5's ``PPO.update`` has no loss hook, but it adds one auxiliary term to the loss, after the actor has run
on the mini-batch: the symmetry extension's ``compute_loss(actor, batch, n) * mirror_loss_coeff``. ``BoundLoss``
fills that slot (so symmetry augmentation and the bound loss are exclusive here), which keeps the parent's update
untouched: with a coefficient of 0 the update is the parent's, bit for bit (tests/test_nap.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from rsl_rl.algorithms import PPO

from nap_newton.config import ConfigError, ranged, to_dict
from nap_newton.rl.algorithm import AlgorithmCfg, TrainConfig


def bound_loss(mean: torch.Tensor, bound: float = 1.0) -> torch.Tensor:
    """Mean over the batch of sum over action dims of the squared excess of ``mean`` beyond +-``bound``."""
    over = (mean - bound).clamp(min=0.0)
    under = (mean + bound).clamp(max=0.0)
    return (over.square() + under.square()).sum(dim=-1).mean()


class BoundLoss:
    """Occupies PPO's auxiliary-loss slot (``alg.symmetry``): no batch augmentation, loss on the current mean."""

    use_data_augmentation = False
    use_mirror_loss = True  # PPO adds ``mirror_loss_coeff * compute_loss(...)`` to its loss

    def __init__(self, coef: float, bound: float = 1.0) -> None:
        self.mirror_loss_coeff = coef
        self.bound = bound

    def augment_batch(self, batch, original_batch_size: int) -> None:
        """Nothing to add to the batch."""

    def compute_loss(self, actor, batch, original_batch_size: int) -> torch.Tensor:
        return bound_loss(actor.output_mean[:original_batch_size], self.bound)


class BoundPPO(PPO):
    """rsl-rl's PPO plus ``bound_loss_coef`` x the bound loss on the policy mean (paper: 10 with a bound of 1).
    The training log shows it as ``Mean bound loss``."""

    def __init__(self, *args, bound_loss_coef: float = 10.0, action_bound: float = 1.0, **kwargs) -> None:
        if kwargs.get("symmetry_cfg"):
            raise ValueError("algorithm: BoundPPO uses PPO's auxiliary-loss slot; symmetry_cfg cannot be combined")
        if bound_loss_coef < 0 or action_bound <= 0:
            raise ValueError(
                f"algorithm: bound_loss_coef must be >= 0 and action_bound > 0, got "
                f"{bound_loss_coef} and {action_bound}"
            )
        super().__init__(*args, **kwargs)
        self.symmetry = BoundLoss(bound_loss_coef, action_bound)

    def update(self) -> dict[str, float]:
        losses = super().update()
        losses["bound"] = losses.pop("symmetry")
        return losses


@dataclass
class PPOCfg(AlgorithmCfg):
    """rsl-rl PPO's arguments, passed through unchanged (``mini_batch_size`` resolved)."""

    name: str = "ppo"
    num_learning_epochs: int = ranged(5, ge=1)
    num_mini_batches: int = ranged(4, ge=1)
    clip_param: float = ranged(0.2, gt=0.0)
    lam: float = ranged(0.95, ge=0.0, le=1.0)
    value_loss_coef: float = ranged(1.0, ge=0.0)
    entropy_coef: float = ranged(0.0, ge=0.0)
    learning_rate: float = ranged(3e-4, gt=0.0)
    max_grad_norm: float = ranged(1.0, gt=0.0)
    use_clipped_value_loss: bool = True
    schedule: str = "adaptive"
    desired_kl: float = ranged(0.01, gt=0.0)
    normalize_advantage_per_mini_batch: bool = False
    # Samples per mini-batch (paper: 4096). Set, it decides num_mini_batches = num_envs x num_steps_per_env / it,
    # so the mini-batch stays the same size whatever --num-envs is; it must divide that product (a smaller
    # product is one mini-batch).
    mini_batch_size: int | None = ranged(None, ge=1)


@dataclass
class BoundPPOCfg(PPOCfg):
    """PPO with the paper's bound loss (``BoundPPO``): coef x the loss on the policy mean beyond +-action_bound."""

    name: str = "bound_ppo"
    bound_loss_coef: float = ranged(10.0, ge=0.0)  # the paper's b2
    action_bound: float = ranged(1.0, gt=0.0)


RSL_CLASSES = {PPOCfg: "PPO", BoundPPOCfg: "nap_newton.rl.ppo:BoundPPO"}


def ppo_sections(cfg: TrainConfig) -> dict[str, Any]:
    """rsl-rl's ``algorithm``, ``actor`` and ``critic`` sections: our keys resolved (``mini_batch_size`` into
    ``num_mini_batches``, which must then divide the samples of an iteration)."""
    alg = cfg.algorithm
    d = to_dict(alg)
    del d["name"]
    d["class_name"] = RSL_CLASSES[type(alg)]
    size = d.pop("mini_batch_size")
    if size is not None:
        batch = cfg.num_envs * cfg.runner.num_steps_per_env
        if batch > size and batch % size:
            raise ConfigError(
                f"algorithm.mini_batch_size {size} must divide num_envs x runner.num_steps_per_env = "
                f"{cfg.num_envs} x {cfg.runner.num_steps_per_env} = {batch}"
            )
        d["num_mini_batches"] = max(batch // size, 1)  # a smaller batch (a CPU run) is one mini-batch
    critic = cfg.critic.rsl_dict()
    if critic.get("distribution_cfg") is None:
        critic.pop("distribution_cfg", None)
    return {"algorithm": d, "actor": cfg.actor.rsl_dict(), "critic": critic}
