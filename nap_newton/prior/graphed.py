"""The prior's chunk sampler recorded once as a CUDA graph and replayed per decision.

At batch 1 a chunk is launch-bound: 5 DDIM calls of a 4-layer transformer are hundreds of small kernels, each
waiting on Python and the driver (the small prior's chunk took 9.6 ms on an H100, 2026-12-17, against a 5 ms
target; docs/benchmarks.md). A graph replays the whole chunk's kernels in one launch. It holds fixed shapes (the
batch, the history length, the chunk) and fixed memory, so the sampler copies each call's inputs into its own
buffers; ``sample_chunk`` itself has no host synchronisation (tests/test_prior_math.py checks the ops it
dispatches), which is what capture needs. CUDA only: on another device it is a named error, not a silent eager
fallback, so a timing labelled "CUDA graph" is one.
"""

from __future__ import annotations

import torch

from nap_newton.prior.diffusion import CausalDenoiser, sample_chunk


class GraphedSampler:
    """``sample_chunk(model, history, noise, ddim_steps, schedule)`` for histories (batch, history, D) and noise
    (batch, chunk, D) of one shape, as a CUDA graph. The model must be in eval mode (dropout off) and keep its
    weights in place (a graph reads the parameters' memory, so later in-place updates are seen; replaced tensors
    are not)."""

    def __init__(
        self,
        model: CausalDenoiser,
        batch: int,
        history: int,
        chunk: int,
        ddim_steps: int = 5,
        schedule: str = "full_sequence",
        warmup: int = 3,
    ) -> None:
        device = next(model.parameters()).device
        if device.type != "cuda":
            raise ValueError(f"a CUDA graph needs the prior on a CUDA device, it is on {device}")
        if model.training:
            raise ValueError("the prior is in training mode (dropout on): call model.eval() before graphing it")
        dim = model.cfg.token_dim
        self.shapes = ((batch, history, dim), (batch, chunk, dim))
        self.history = torch.zeros(self.shapes[0], device=device)
        self.noise = torch.zeros(self.shapes[1], device=device)

        def run() -> torch.Tensor:
            return sample_chunk(model, self.history, self.noise, ddim_steps, schedule)

        side = torch.cuda.Stream(device)
        side.wait_stream(torch.cuda.current_stream(device))
        with torch.cuda.stream(side):  # lazy initialisation (cuBLAS handles, kernels) outside the recording
            for _ in range(warmup):
                run()
        torch.cuda.current_stream(device).wait_stream(side)
        self.graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(self.graph):
            self.out = run()

    def __call__(self, history: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """The clean chunk (batch, chunk, D), a fresh tensor (the graph's output buffer is overwritten by the next
        call)."""
        if (tuple(history.shape), tuple(noise.shape)) != self.shapes:
            raise ValueError(
                f"this graph was recorded for history {self.shapes[0]} and noise {self.shapes[1]}, got "
                f"{tuple(history.shape)} and {tuple(noise.shape)}"
            )
        self.history.copy_(history)
        self.noise.copy_(noise)
        self.graph.replay()
        return self.out.clone()
