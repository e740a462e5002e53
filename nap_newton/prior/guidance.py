"""Cost-guided DDIM (UniPhys-style test-time guidance; docs/method.md section 8): the baseline
NaP replaces. At every denoising step the denoiser's clean prediction x0 is pushed down the gradient of a
differentiable task cost, x0' = x0 - scale * d cost / d x_k, and the DDIM update continues from x0'. With
``candidates`` > 1 each world samples several noises and keeps the chunk whose final cost is lowest.

Pure torch, like the rest of ``prior/``: the cost is a callable on normalised tokens (B, k, 254) -> (B,); the
caller (actions/guidance.py) turns them into world-frame quantities for the task.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from nap_newton.prior.diffusion import CausalDenoiser, Context, sample_chunk

Cost = Callable[[torch.Tensor], torch.Tensor]


def guided_chunk(
    model: CausalDenoiser,
    history: torch.Tensor,
    noise: torch.Tensor,
    cost: Cost,
    scale: float,
    ddim_steps: int = 5,
    schedule: str = "full_sequence",
) -> torch.Tensor:
    """DDIM (eta 0) from ``noise`` (B, k, D) after ``history`` (B, h, D), every clean prediction guided by
    ``cost``; the clean chunk (B, k, D). Both schedules: autoregressively the cost sees the finished frames and
    the frame being denoised. ``scale`` 0 is ``sample_chunk`` exactly (the DDIM step itself is written once, in
    prior/diffusion.py)."""

    def steered(net: CausalDenoiser, ctx: Context, x, k, done) -> torch.Tensor:
        # evaluation rolls out under inference mode, where autograd records nothing: leave it for the gradient,
        # on clones (inference tensors cannot enter a recorded graph)
        with torch.inference_mode(False), torch.enable_grad():
            xk = x.clone().requires_grad_(scale > 0)
            x0 = net.after(xk, k.clone(), ctx.resolved(net).detached())
            if scale > 0:
                (grad,) = torch.autograd.grad(cost(torch.cat((done.clone(), x0), 1)).sum(), xk)
                x0 = x0 - scale * grad
            return x0.detach()

    return sample_chunk(model, history, noise, ddim_steps, schedule, x0_of=steered)


def best_of(chunks: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
    """(B, C, k, D) candidate chunks and their (B, C) costs -> (B, k, D) the cheapest per world."""
    pick = costs.argmin(dim=1)
    return chunks[torch.arange(len(chunks), device=chunks.device), pick]
