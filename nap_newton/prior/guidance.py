"""Cost-guided DDIM (UniPhys-style test-time guidance; ../shared/specs/prior_design.md section 3): the baseline
NaP replaces. At every denoising step the denoiser's clean prediction x0 is pushed down the gradient of a
differentiable task cost, x0' = x0 - scale * d cost / d x_k, and the DDIM update continues from x0'. With
``candidates`` > 1 each world samples several noises and keeps the chunk whose final cost is lowest.

Pure torch, like the rest of ``prior/``: the cost is a callable on normalised tokens (B, k, 254) -> (B,); the
caller (actions/guidance.py) turns them into world-frame quantities for the task.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import torch

from nap_newton.prior.diffusion import CausalDenoiser

Cost = Callable[[torch.Tensor], torch.Tensor]


def guided_chunk(
    model: CausalDenoiser,
    history: torch.Tensor,
    noise: torch.Tensor,
    cost: Cost,
    scale: float,
    ddim_steps: int = 5,
) -> torch.Tensor:
    """All-k-together DDIM (eta 0) from ``noise`` (B, k, D) after ``history`` (B, h, D), guided by ``cost``; the
    clean chunk (B, k, D). ``scale`` 0 is ``sample_chunk(..., "full_sequence")`` exactly."""
    sch = model.schedule
    b, h = history.shape[:2]
    stab = model.cfg.stabilisation_level
    context = history * sch.alpha_bar(torch.tensor(stab, device=noise.device)).sqrt()
    ctx_levels = torch.full((b, h), stab, dtype=torch.long, device=noise.device)
    x = noise
    for cur, nxt in itertools.pairwise(sch.ddim_levels(ddim_steps)):
        k = torch.full(x.shape[:2], cur, dtype=torch.long, device=x.device)
        # evaluation rolls out under inference mode, where autograd records nothing: leave it for the gradient,
        # on clones (inference tensors cannot enter a recorded graph)
        with torch.inference_mode(False), torch.enable_grad():
            xk = x.clone().requires_grad_(scale > 0)
            x0 = model(torch.cat((context.clone(), xk), 1), torch.cat((ctx_levels.clone(), k.clone()), 1))[:, h:]
            if scale > 0:
                (grad,) = torch.autograd.grad(cost(x0).sum(), xk)
                x0 = x0 - scale * grad
            x0 = x0.detach()
        ab, ab_next = sch.alpha_bar(k)[..., None], sch.alpha_bar(torch.full_like(k, nxt))[..., None]
        eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()
        x = ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps
    return x


def best_of(chunks: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
    """(B, C, k, D) candidate chunks and their (B, C) costs -> (B, k, D) the cheapest per world."""
    pick = costs.argmin(dim=1)
    return chunks[torch.arange(len(chunks), device=chunks.device), pick]
