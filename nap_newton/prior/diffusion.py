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
import torch.nn.functional as F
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

    def after(self, x: torch.Tensor, level: torch.Tensor, ctx: Context) -> torch.Tensor:
        """``forward`` of the frames x (B, n, D) at ``level`` (B, n) that follow ``ctx``'s frames, without
        recomputing those: attention is causal, so later frames never change an earlier frame's keys and values,
        and every DDIM step of a chunk reuses them. Frames waiting in ``ctx`` (``Context.then``) are computed in
        this same call and join its cache. Equal to ``forward(cat(c, x), cat(kc, k))[:, len(c):]``."""
        if ctx.waiting is not None:  # the waiting frames ride along in this call; their keys and values are kept
            wx, wk = ctx.waiting
            out, kv = self._layers(torch.cat((wx, x), 1), torch.cat((wk, level), 1), ctx)
            ctx.absorb([(k[:, :, : wx.shape[1]], v[:, :, : wx.shape[1]]) for k, v in kv], wx.shape[1])
            return out[:, wx.shape[1] :]
        return self._layers(x, level, ctx)[0]

    def _layers(self, x: torch.Tensor, level: torch.Tensor, ctx: Context) -> tuple[torch.Tensor, KV]:
        """The network on frames ``ctx.frames`` ... onwards, token-wise (pre-norm, GELU, dropout as in training),
        attending to the cached frames; the predictions and these frames' keys and values."""
        start, n = ctx.frames, x.shape[1]
        if start + n > self.cfg.max_frames:
            raise ValueError(f"{start + n} frames, the prior was built for at most {self.cfg.max_frames}")
        h = self.embed(torch.cat((x, sinusoid(level, self.cfg.level_embedding)), dim=-1))
        h = h + self.frame_embedding[start : start + n]
        mask = self.causal_mask[start : start + n, : start + n]
        new: KV = []
        for i, layer in enumerate(self.blocks.layers):
            att = layer.self_attn
            q, k, v = F.linear(layer.norm1(h), att.in_proj_weight, att.in_proj_bias).chunk(3, dim=-1)
            q, k, v = (t.unflatten(-1, (att.num_heads, -1)).transpose(1, 2) for t in (q, k, v))  # (B, heads, n, d)
            new.append((k, v))
            if start:
                k, v = torch.cat((ctx.kv[i][0], k), 2), torch.cat((ctx.kv[i][1], v), 2)
            o = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=att.dropout if self.training else 0.0)
            h = h + layer.dropout1(att.out_proj(o.transpose(1, 2).flatten(2)))
            h = h + layer.dropout2(layer.linear2(layer.dropout(layer.activation(layer.linear1(layer.norm2(h))))))
        return self.out(h), new

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


KV = list[tuple[torch.Tensor, torch.Tensor]]  # per layer: keys and values (B, heads, frames, width / heads)


class Context:
    """The frames a sampler conditions on: each layer's keys and values of the frames already computed, and
    frames waiting to be (``then``), which the next network call computes alongside the frames it denoises, so
    that no call is spent on the context alone (one character on a CPU pays per call, not per frame)."""

    def __init__(self) -> None:
        self.kv: KV = []
        self.frames = 0
        self.waiting: tuple[torch.Tensor, torch.Tensor] | None = None

    def then(self, x: torch.Tensor, level: torch.Tensor) -> Context:
        """Frames x (B, n, D) at ``level`` (B, n) join the context after the present ones."""
        if x.shape[1]:
            if self.waiting is not None:
                x, level = torch.cat((self.waiting[0], x), 1), torch.cat((self.waiting[1], level), 1)
            self.waiting = (x, level)
        return self

    def absorb(self, kv: KV, frames: int) -> None:
        """The waiting frames were computed: their keys and values join the cache."""
        self.kv = kv if not self.frames else [(torch.cat((a, c), 2), torch.cat((b, d), 2))
                                              for (a, b), (c, d) in zip(self.kv, kv, strict=True)]  # fmt: skip
        self.frames += frames
        self.waiting = None

    def resolved(self, model: CausalDenoiser) -> Context:
        """The waiting frames computed now (no gradient), so that copies of this context share the work."""
        if self.waiting is not None:
            with torch.no_grad():
                wx, wk = self.waiting
                model.after(wx[:, :0], wk[:, :0], self)  # no frames of its own: only the waiting ones
        return self

    def detached(self) -> Context:
        """A copy made outside inference mode, so that a gradient (guidance) may flow through computations on it;
        resolve first (``resolved``)."""
        if self.waiting is not None:
            raise RuntimeError("resolve the context's waiting frames before detaching it")
        out = Context()
        out.kv, out.frames = [(a.clone(), b.clone()) for a, b in self.kv], self.frames
        return out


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
    frame joining the context (``ddim_steps`` x k calls). The context's keys and values are computed once, in the
    first call (``Context``): later calls compute only the frames being denoised. ``x0_of`` replaces the plain
    clean prediction (the guidance baseline steers it, prior/guidance.py). Returns the clean chunk (B, k, D)."""
    if schedule not in ("full_sequence", "autoregressive"):
        raise ValueError(f"schedule must be full_sequence or autoregressive, got {schedule!r}")
    sch = model.schedule
    levels = sch.ddim_levels(ddim_steps)
    # a one-element level made on the device: a scalar index (torch.tensor(level)) would read it back to the
    # host, a synchronisation that a CUDA graph cannot hold (prior/graphed.py)
    stab = torch.full((1,), model.cfg.stabilisation_level, dtype=torch.long, device=noise.device)
    scale = sch.alpha_bar(stab).sqrt()

    def at_stab(frames: torch.Tensor) -> torch.Tensor:
        return torch.full(frames.shape[:2], model.cfg.stabilisation_level, dtype=torch.long, device=frames.device)

    ctx = Context().then(history * scale, at_stab(history))
    x0_of = x0_of or _clean_prediction
    if schedule == "full_sequence":
        return _denoise(model, ctx, noise, levels, x0_of, noise[:, :0])
    done = noise[:, :0]
    for j in range(noise.shape[1]):
        frame = _denoise(model, ctx, noise[:, j : j + 1], levels, x0_of, done)
        done = torch.cat((done, frame), 1)
        ctx.then(frame * scale, at_stab(frame))  # the finished frame joins the context, at the stabilisation level
    return done


# (model, the context, the noisy frames, their levels, finished frames before them) -> their clean prediction
X0Fn = Callable[[CausalDenoiser, Context, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def _clean_prediction(model: CausalDenoiser, ctx: Context, x, k, done) -> torch.Tensor:
    return model.after(x, k, ctx)


def _denoise(model: CausalDenoiser, ctx: Context, x, levels: list[int], x0_of: X0Fn, done) -> torch.Tensor:
    """The DDIM steps (eta 0) of the frames ``x`` down ``levels`` after ``ctx``: the one place they are written."""
    sch = model.schedule
    for cur, nxt in itertools.pairwise(levels):
        k = torch.full(x.shape[:2], cur, dtype=torch.long, device=x.device)
        x0 = x0_of(model, ctx, x, k, done)
        ab, ab_next = sch.alpha_bar(k)[..., None], sch.alpha_bar(torch.full_like(k, nxt))[..., None]
        eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()
        x = ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps
    return x
