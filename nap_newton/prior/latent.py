"""The latent action model (PULSE's role, docs/method.md section 3), pure torch.

encoder q(z | proprioception, tracking observation), learned prior p(z | proprioception), both diagonal Gaussians
with clamped log-variances; decoder D(proprioception, z) -> 69 normalised PD targets (the action space of the
identity layer: PD target = action * scale). Inputs are normalised with frozen statistics copied from the
teacher, then clamped. This module knows no simulator, task or rsl-rl: the distillation algorithm (rl/distill.py)
and the latent action layer (actions/latent.py) wrap it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

from nap_newton.config import ranged

PROPRIO_DIM = 358
ACTION_DIM = 69


@dataclass
class LatentModelCfg:
    """Sizes (the reference preset: PULSE's; ``small`` for the CPU)."""

    latent_dim: int = ranged(32, ge=1)
    encoder_dims: list[int] = ranged(ge=1, default_factory=lambda: [1536, 1024, 512])
    encoder_out: int = ranged(160, ge=1)  # width of the trunk output feeding the mu / logvar heads
    prior_dims: list[int] = ranged(ge=1, default_factory=lambda: [1536, 1024, 512])
    decoder_dims: list[int] = ranged(ge=1, default_factory=lambda: [3096, 2048, 1024])
    logvar_min: float = -5.0
    logvar_max: float = 2.0
    obs_clamp: float = ranged(5.0, gt=0.0)  # normalised inputs clamped to +-this


PRESETS: dict[str, LatentModelCfg] = {
    "reference": LatentModelCfg(),
    "small": LatentModelCfg(encoder_dims=[256, 128], encoder_out=64, prior_dims=[256, 128], decoder_dims=[256, 256]),
}


def _mlp(dims: list[int], out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(dims):
        layers += [nn.Linear(a, b), nn.SiLU()]
    layers.append(nn.Linear(dims[-1], out))
    return nn.Sequential(*layers)


class GaussianHead(nn.Module):
    """MLP trunk -> SiLU -> (mu, clamped logvar)."""

    def __init__(self, in_dim: int, dims: list[int], trunk_out: int, latent: int, lo: float, hi: float) -> None:
        super().__init__()
        self.trunk = nn.Sequential(_mlp([in_dim, *dims], trunk_out), nn.SiLU())
        self.mu = nn.Linear(trunk_out, latent)
        self.logvar = nn.Linear(trunk_out, latent)
        self.lo, self.hi = lo, hi

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(x)
        return self.mu(h), self.logvar(h).clamp(self.lo, self.hi)


class FrozenNormalizer(nn.Module):
    """(x - mean) / std, then clamped; statistics are buffers copied from the teacher and never updated."""

    def __init__(self, dim: int, clamp: float) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        self.clamp = clamp

    def set(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        if mean.shape != self.mean.shape or std.shape != self.std.shape:
            raise ValueError(f"normaliser statistics of size {tuple(mean.shape)}, expected {tuple(self.mean.shape)}")
        self.mean.copy_(mean)
        self.std.copy_(std.clamp_min(1e-6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std).clamp(-self.clamp, self.clamp)


class LatentActionModel(nn.Module):
    """Encoder, learned prior and decoder over z of ``cfg.latent_dim``."""

    def __init__(self, cfg: LatentModelCfg, task_dim: int, proprio_dim: int = PROPRIO_DIM) -> None:
        super().__init__()
        self.cfg = cfg
        self.proprio_dim, self.task_dim = proprio_dim, task_dim
        z = cfg.latent_dim
        self.norm_proprio = FrozenNormalizer(proprio_dim, cfg.obs_clamp)
        self.norm_task = FrozenNormalizer(task_dim, cfg.obs_clamp)
        lo, hi = cfg.logvar_min, cfg.logvar_max
        self.encoder = GaussianHead(proprio_dim + task_dim, cfg.encoder_dims, cfg.encoder_out, z, lo, hi)
        self.prior = GaussianHead(proprio_dim, cfg.prior_dims, cfg.encoder_out, z, lo, hi)
        self.decoder = _mlp([proprio_dim + z, *cfg.decoder_dims], ACTION_DIM)

    def encode(self, proprio: torch.Tensor, task: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.encoder(torch.cat((self.norm_proprio(proprio), self.norm_task(task)), dim=-1))

    def prior_dist(self, proprio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.prior(self.norm_proprio(proprio))

    def decode(self, proprio: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Normalised PD targets (..., 69) for latent ``z`` in the state ``proprio``."""
        return self.decoder(torch.cat((self.norm_proprio(proprio), z), dim=-1))


def reparameterize(mu: torch.Tensor, logvar: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """z = mu + exp(logvar / 2) * eps, eps ~ N(0, I): a sample whose gradient flows into mu and logvar."""
    eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
    return mu + torch.exp(0.5 * logvar) * eps


def kl_per_dim(mu_q: torch.Tensor, logvar_q: torch.Tensor, mu_p: torch.Tensor, logvar_p: torch.Tensor) -> torch.Tensor:
    """KL(q || p) of diagonal Gaussians per dimension (closed form):
    0.5 * (logvar_p - logvar_q + (exp(logvar_q) + (mu_q - mu_p)^2) / exp(logvar_p) - 1)."""
    return 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) / logvar_p.exp() - 1.0)


def kl_diag(mu_q: torch.Tensor, logvar_q: torch.Tensor, mu_p: torch.Tensor, logvar_p: torch.Tensor) -> torch.Tensor:
    """KL(q || p) of diagonal Gaussians, summed over the last dimension."""
    return kl_per_dim(mu_q, logvar_q, mu_p, logvar_p).sum(-1)


@dataclass
class BetaSchedule:
    """beta = ``start`` until ``hold``, linearly to ``end`` at ``until``, then constant (PULSE: 0.01, 2500, 0.001,
    5000 iterations)."""

    start: float = ranged(0.01, ge=0.0)
    end: float = ranged(0.001, ge=0.0)
    hold: int = ranged(2500, ge=0)
    until: int = ranged(5000, ge=0)

    def __call__(self, iteration: int) -> float:
        if iteration <= self.hold or self.until <= self.hold:
            return self.start if iteration <= self.hold else self.end
        a = min(1.0, (iteration - self.hold) / (self.until - self.hold))
        return self.start + a * (self.end - self.start)


def ar1_loss(mu: torch.Tensor, new_episode: torch.Tensor, rho: float = 0.99) -> torch.Tensor:
    """Mean over valid pairs of ||mu_t - rho * mu_{t-1}|| for time-major ``mu`` (T, N, z); ``new_episode`` (T, N)
    marks frames that start an episode, whose pair with the previous frame (another episode) is left out."""
    diff = (mu[1:] - rho * mu[:-1]).norm(dim=-1)
    valid = (~new_episode[1:]).to(diff.dtype)
    return (diff * valid).sum() / valid.sum().clamp_min(1.0)


@dataclass
class LatentLossCfg:
    ar1_weight: float = ranged(0.005, ge=0.0)
    ar1_rho: float = ranged(0.99, ge=0.0, le=1.0)
    beta: BetaSchedule = field(default_factory=BetaSchedule)


def load_latent_model(path: str | Path, device: str | torch.device = "cpu") -> LatentActionModel:
    """The frozen latent action model of a distillation checkpoint (its ``student``), built from the model config
    the checkpoint records; evaluation mode, no gradients."""
    path = Path(path)
    try:
        data = torch.load(str(path), weights_only=False, map_location=device)
    except Exception as e:  # torch raises several types for truncated or foreign files
        raise ValueError(f"cannot read latent model checkpoint {path}: {str(e).splitlines()[0]}") from e
    state = data.get("student_state_dict") if isinstance(data, dict) else None
    meta = ((data.get("infos") or {}).get("nap") or {}) if isinstance(data, dict) else {}
    if state is None or "latent_model" not in meta:
        raise ValueError(f"{path} is not a latent-model (distillation) checkpoint: no student or no model record")
    from nap_newton.config import from_dict

    cfg = from_dict(LatentModelCfg, meta["latent_model"], "latent_model")
    state = {k.removeprefix("model."): v.float() if v.is_floating_point() else v for k, v in state.items()}
    model = LatentActionModel(cfg, task_dim=int(state["norm_task.mean"].numel()))
    model.load_state_dict(state)
    return model.to(device).eval().requires_grad_(False)
