"""PPO with the paper's bound loss: L = L_clip + b1 L_value + b2 L_bound (../shared/specs/prior_design.md s. 4).

The NaP policy's action is the prior's initial noise, which the layer clamps to +-1 (the range the prior saw in
training). Nothing else clips the action, so instead of a squashing function the loss pushes the policy *mean*
back into the box: L_bound = mean over the batch of sum over dims [max(mu - 1, 0)^2 + min(mu + 1, 0)^2].

rsl-rl 5.5's ``PPO.update`` has no loss hook, but it adds one auxiliary term to the loss, after the actor has run
on the mini-batch: the symmetry extension's ``compute_loss(actor, batch, n) * mirror_loss_coeff``. ``BoundLoss``
fills that slot (so symmetry augmentation and the bound loss are exclusive here), which keeps the parent's update
untouched: with a coefficient of 0 the update is the parent's, bit for bit (tests/test_nap.py).
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO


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
