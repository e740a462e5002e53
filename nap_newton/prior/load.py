"""Frozen pretrained prior modules loaded from their checkpoints (pure torch): the denoiser with the token
statistics it was trained with."""

from __future__ import annotations

from pathlib import Path

import torch

from nap_newton.config import from_dict
from nap_newton.paths import atomic_write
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


def export_compact_prior(src: str | Path, dst: str | Path) -> Path:
    """A prior checkpoint small enough to commit and carry: the weights that ``load_prior`` would use (EMA when
    present) as fp16 matrices, no optimizer state; config, step, token statistics and dataset record kept.
    ``scripts/train_prior.py --resume`` continues from it with fresh AdamW moments."""
    src, dst = Path(src), Path(dst)
    try:
        data = torch.load(str(src), map_location="cpu", weights_only=False)
    except Exception as e:
        raise ValueError(f"cannot read prior checkpoint {src}: {str(e).splitlines()[0]}") from e
    if not isinstance(data, dict) or "model_cfg" not in data or "stats" not in data:
        raise ValueError(f"{src} is not a prior checkpoint (scripts/train_prior.py): no model_cfg or stats")
    weights = data["ema"] if data.get("ema") is not None else data["model"]
    out = {
        **{k: v for k, v in data.items() if k not in ("model", "ema", "optimizer")},
        "model": {k: v.half() if v.is_floating_point() and v.dim() >= 2 else v for k, v in weights.items()},
        "ema": None,
        "compact_from": src.name,
    }
    dst.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(dst, lambda tmp: torch.save(out, tmp))


def is_prior_checkpoint(path: str | Path) -> bool:
    """True for a scripts/train_prior.py checkpoint (it has ``model_cfg`` and ``stats``; rsl-rl's have neither)."""
    try:
        data = torch.load(str(path), map_location="cpu", weights_only=False)
    except Exception:
        return False
    return isinstance(data, dict) and "model_cfg" in data and "stats" in data
