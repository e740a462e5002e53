"""The diffusion prior (stage 5, docs/method.md section 5), pure torch: a causal transformer over
one token per frame, trained with diffusion forcing (an independent noise level per frame), predicting x0, and a
DDIM sampler that denoises k future frames given a history of real ones.

A token is a normalised frame x = [z_t, s_{t+1}] (32 + 222 = 254 numbers). Noise levels are integers
0..K-1 (K = 50); level -1 means clean. This module knows no simulator and no task: NaP's action layer feeds it
the history and the policy's noise and decodes what it returns.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from nap_newton.config import ranged


@dataclass
class DenoiserCfg:
    token_dim: int = ranged(254, ge=1)
    width: int = ranged(256, ge=8)
    depth: int = ranged(4, ge=1)
    heads: int = ranged(4, ge=1)
    feedforward: int = ranged(1024, ge=1)
    dropout: float = ranged(0.1, ge=0.0, lt=1.0)
    level_embedding: int = ranged(64, ge=2)  # sinusoidal noise-level embedding size
    max_frames: int = ranged(64, ge=2)  # longest window (history + chunk) the frame-index embedding covers
    steps: int = ranged(50, ge=2)  # diffusion levels K
    stabilisation_level: int = ranged(3, ge=0)  # the fixed noise level of history tokens while sampling
    snr_clip: float = ranged(5.0, gt=0.0)  # loss weight min(SNR, snr_clip)

    def __post_init__(self) -> None:
        if self.width % self.heads:
            raise ValueError(f"prior width {self.width} is not divisible by heads {self.heads}")


DENOISER_PRESETS: dict[str, DenoiserCfg] = {
    "small": DenoiserCfg(),
    "paper": DenoiserCfg(width=768, depth=12, heads=8, feedforward=2048),
    "tiny": DenoiserCfg(width=32, depth=2, heads=2, feedforward=64, dropout=0.0),  # tests
}


class CosineSchedule(nn.Module):
    """Nichol & Dhariwal's cosine schedule over K levels (s = 0.008, beta <= 0.999): alpha_bar[k] for k = 0..K-1
    (strictly decreasing), and level -1 = clean (alpha_bar 1)."""

    def __init__(self, steps: int = 50, s: float = 0.008, max_beta: float = 0.999) -> None:
        super().__init__()
        t = torch.arange(steps + 1, dtype=torch.float64) / steps
        f = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
        betas = (1 - f[1:] / f[:-1]).clamp(max=max_beta)
        alpha_bar = torch.cumprod(1 - betas, 0)
        # index 0 holds level -1 (clean), index k + 1 level k
        self.register_buffer("_ab", torch.cat((torch.ones(1, dtype=torch.float64), alpha_bar)).float())
        self.steps = steps

    def alpha_bar(self, level: torch.Tensor) -> torch.Tensor:
        return self._ab[(level + 1).long()]

    def snr(self, level: torch.Tensor) -> torch.Tensor:
        ab = self.alpha_bar(level)
        return ab / (1 - ab).clamp_min(1e-12)

    def ddim_levels(self, n: int) -> list[int]:
        """``n`` DDIM steps from the noisiest level down to clean: for K = 50, n = 5 -> [49, 39, 29, 19, 9, -1]."""
        if not 1 <= n <= self.steps:
            raise ValueError(f"DDIM steps must be in 1..{self.steps}, got {n}")
        top = self.steps - 1
        return [top - round(i * self.steps / n) for i in range(n)] + [-1]


def sinusoid(x: torch.Tensor, dim: int, max_period: float = 10_000.0) -> torch.Tensor:
    """(...,) numbers -> (..., dim) sinusoidal features."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=x.device, dtype=torch.float32) / half)
    angles = x.float()[..., None] * freqs
    return torch.cat((torch.sin(angles), torch.cos(angles)), dim=-1)


class CausalDenoiser(nn.Module):
    """Noisy tokens (B, T, D) and their levels (B, T) -> predicted clean tokens (B, T, D); frame t attends to
    frames <= t only."""

    def __init__(self, cfg: DenoiserCfg) -> None:
        super().__init__()
        self.cfg = cfg
        self.schedule = CosineSchedule(cfg.steps)
        self.embed = nn.Sequential(
            nn.Linear(cfg.token_dim + cfg.level_embedding, cfg.width), nn.ReLU(), nn.Linear(cfg.width, cfg.width)
        )
        layer = nn.TransformerEncoderLayer(
            cfg.width, cfg.heads, cfg.feedforward, cfg.dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.blocks = nn.TransformerEncoder(layer, cfg.depth, enable_nested_tensor=False)
        self.out = nn.Sequential(nn.LayerNorm(cfg.width), nn.Linear(cfg.width, cfg.token_dim))
        mask = torch.triu(torch.full((cfg.max_frames, cfg.max_frames), float("-inf")), diagonal=1)
        self.register_buffer("causal_mask", mask, persistent=False)
        self.register_buffer("frame_embedding", sinusoid(torch.arange(cfg.max_frames), cfg.width), persistent=False)

    def forward(self, x: torch.Tensor, level: torch.Tensor) -> torch.Tensor:
        t = x.shape[1]
        if t > self.cfg.max_frames:
            raise ValueError(f"{t} frames, the prior was built for at most {self.cfg.max_frames}")
        h = self.embed(torch.cat((x, sinusoid(level, self.cfg.level_embedding)), dim=-1))
        h = h + self.frame_embedding[:t]
        h = self.blocks(h, mask=self.causal_mask[:t, :t], is_causal=True)
        return self.out(h)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def diffusion_forcing_loss(
    model: CausalDenoiser, x0: torch.Tensor, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every frame of every window gets its own level k ~ U{0..K-1} and noise eps ~ N(0, I) clamped to +-1; the
    model predicts x0; the per-frame MSE is weighted by min(SNR_k, clip). Returns the loss, the levels (B, T) and
    the per-frame unweighted errors (B, T), for logging per level."""
    b, t, _ = x0.shape
    k = torch.randint(0, model.cfg.steps, (b, t), generator=generator, device=x0.device)
    eps = torch.randn(x0.shape, generator=generator, device=x0.device).clamp(-1.0, 1.0)
    ab = model.schedule.alpha_bar(k)[..., None]
    xk = ab.sqrt() * x0 + (1 - ab).sqrt() * eps
    err = ((model(xk, k) - x0) ** 2).mean(-1)
    weight = model.schedule.snr(k).clamp(max=model.cfg.snr_clip)
    return (weight * err).mean(), k, err.detach()


@torch.no_grad()
def sample_chunk(
    model: CausalDenoiser,
    history: torch.Tensor,
    noise: torch.Tensor,
    ddim_steps: int = 5,
    schedule: str = "full_sequence",
    x0_of: X0Fn | None = None,
) -> torch.Tensor:
    """DDIM (eta 0) for the k future frames after ``history`` (B, h, D) of real normalised frames (h may be 0),
    starting from the caller's ``noise`` (B, k, D): the same noise gives the same chunk. History tokens sit at the
    stabilisation level, scaled by sqrt(alpha_bar) and never updated. ``full_sequence``: all k frames step down
    the levels together (``ddim_steps`` network calls); ``autoregressive``: frame after frame, each finished
    frame joining the context (``ddim_steps`` x k calls). ``x0_of`` replaces the plain clean prediction (the
    guidance baseline steers it, prior/guidance.py). Returns the clean chunk (B, k, D)."""
    if schedule not in ("full_sequence", "autoregressive"):
        raise ValueError(f"schedule must be full_sequence or autoregressive, got {schedule!r}")
    sch = model.schedule
    levels = sch.ddim_levels(ddim_steps)
    stab = torch.tensor(model.cfg.stabilisation_level, device=noise.device)
    context = history * sch.alpha_bar(stab).sqrt()
    x0_of = x0_of or _clean_prediction
    if schedule == "full_sequence":
        return _denoise(model, context, noise, levels, x0_of, noise[:, :0])
    done = noise[:, :0]
    for j in range(noise.shape[1]):
        ctx = torch.cat((context, done * sch.alpha_bar(stab).sqrt()), 1)
        frame = _denoise(model, ctx, noise[:, j : j + 1], levels, x0_of, done)
        done = torch.cat((done, frame), 1)
    return done


# (model, context tokens, their levels, the noisy frames, their levels, finished frames before them) -> clean
X0Fn = Callable[[CausalDenoiser, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def _clean_prediction(model, context, ctx_levels, x, k, done) -> torch.Tensor:
    return model(torch.cat((context, x), 1), torch.cat((ctx_levels, k), 1))[:, context.shape[1] :]


def _denoise(model: CausalDenoiser, context, x, levels: list[int], x0_of: X0Fn, done) -> torch.Tensor:
    """The DDIM steps (eta 0) of the frames ``x`` down ``levels`` after ``context``: the one place they are written."""
    sch = model.schedule
    b, h = context.shape[:2]
    ctx_levels = torch.full((b, h), model.cfg.stabilisation_level, dtype=torch.long, device=x.device)
    for cur, nxt in itertools.pairwise(levels):
        k = torch.full(x.shape[:2], cur, dtype=torch.long, device=x.device)
        x0 = x0_of(model, context, ctx_levels, x, k, done)
        ab, ab_next = sch.alpha_bar(k)[..., None], sch.alpha_bar(torch.full_like(k, nxt))[..., None]
        eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()
        x = ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps
    return x
