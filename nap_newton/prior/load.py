"""Frozen pretrained prior modules loaded from their checkpoints (pure torch): the denoiser with the token
statistics it was trained with."""

from __future__ import annotations

from pathlib import Path

import torch

from nap_newton.config import from_dict
from nap_newton.prior.diffusion import CausalDenoiser, DenoiserCfg
from nap_newton.prior.tokens import TokenStats


def load_prior(
    path: str | Path, device: str | torch.device = "cpu", ema: bool = True
) -> tuple[CausalDenoiser, TokenStats]:
    """The denoiser of a scripts/train_prior.py checkpoint (its EMA weights when it has them and ``ema``) and its
    token statistics; evaluation mode, no gradients."""
    path = Path(path)
    try:
        data = torch.load(str(path), map_location=device, weights_only=False)
    except Exception as e:  # truncated or foreign files raise several types
        raise ValueError(f"cannot read prior checkpoint {path}: {str(e).splitlines()[0]}") from e
    if not isinstance(data, dict) or "model_cfg" not in data or "stats" not in data:
        raise ValueError(f"{path} is not a prior checkpoint (scripts/train_prior.py): no model_cfg or stats")
    model = CausalDenoiser(from_dict(DenoiserCfg, data["model_cfg"], "model_cfg"))
    weights = data["ema"] if ema and data.get("ema") is not None else data["model"]
    model.load_state_dict(weights)
    stats = TokenStats(data["stats"]["mean"], data["stats"]["std"])
    return model.to(device).eval().requires_grad_(False), stats.to(device)
