"""TorchScript export of the denoiser and of the whole chunk sampler (fixed history length, chunk length, DDIM
steps and schedule: the shapes NaP runs at), for deployment without this package."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from nap_newton.prior.diffusion import CausalDenoiser, sample_chunk
from nap_newton.prior.tokens import TOKEN_DIM


class ChunkSampler(nn.Module):
    """history (B, h, 254) normalised real tokens, noise (B, k, 254) -> the denoised chunk (B, k, 254)."""

    def __init__(self, model: CausalDenoiser, ddim_steps: int = 5, schedule: str = "full_sequence") -> None:
        super().__init__()
        self.model, self.ddim_steps, self.schedule = model, ddim_steps, schedule

    def forward(self, history: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        return sample_chunk(self.model, history, noise, self.ddim_steps, self.schedule)


def export_sampler(
    model: CausalDenoiser,
    path: str | Path,
    history: int = 4,
    chunk: int = 8,
    ddim_steps: int = 5,
    schedule: str = "full_sequence",
    batch: int = 1,
) -> Path:
    """Trace the sampler at these shapes (any batch size runs; the frame counts are fixed) and save it."""
    model = model.eval()
    device = next(model.parameters()).device
    example = (
        torch.zeros(batch, history, TOKEN_DIM, device=device),
        torch.zeros(batch, chunk, TOKEN_DIM, device=device),
    )
    with torch.no_grad():
        traced = torch.jit.trace(ChunkSampler(model, ddim_steps, schedule), example, check_trace=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    traced.save(str(path))
    return path
