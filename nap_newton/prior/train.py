"""Training the diffusion prior on a state-latent dataset (docs/prior.md): diffusion forcing with x0 prediction,
AdamW with warm-up and cosine decay, gradient clipping, optional EMA weights, resumable. The checkpoint it
writes is the one ``prior/load.py`` reads: the weights (and EMA weights), the optimizer state, the step, the
model and training configs, the dataset's token statistics and a record of the dataset.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from nap_newton.config import from_dict, one_of, ranged, to_dict
from nap_newton.paths import atomic_write
from nap_newton.prior.dataset import LatentDataset
from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser, DenoiserCfg, diffusion_forcing_loss
from nap_newton.prior.tokens import TokenStats


@dataclass
class PriorTrainCfg:
    """rsl_configs/prior.yaml."""

    seed: int = 0
    preset: str = one_of("small", ("tiny", "small", "paper"))
    model: dict = field(default_factory=dict)  # overrides of the preset's DenoiserCfg fields
    window: int = ranged(32, ge=2)  # tokens per training window
    stride: int = ranged(10, ge=1)
    batch_size: int = ranged(512, ge=1)
    learning_rate: float = ranged(1e-4, gt=0.0)
    weight_decay: float = ranged(1e-4, ge=0.0)
    warmup_steps: int = ranged(10_000, ge=0)
    max_steps: int = ranged(200_000, ge=1)  # the cosine decay's length
    grad_clip: float = ranged(1.0, gt=0.0)
    ema: float = ranged(0.0, ge=0.0, lt=1.0)  # 0: no EMA weights
    save_every: int = ranged(2000, ge=1)  # steps per checkpoint
    log_every: int = ranged(100, ge=1)
    val_batches: int = ranged(8, ge=1)

    def model_cfg(self) -> DenoiserCfg:
        """The preset's denoiser config with ``model``'s overrides."""
        return from_dict(DenoiserCfg, {**to_dict(DENOISER_PRESETS[self.preset]), **self.model}, "model")


def lr_at(step: int, cfg: PriorTrainCfg) -> float:
    """Linear warm-up to the learning rate, then cosine decay to zero at ``max_steps``."""
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return cfg.learning_rate * (step + 1) / cfg.warmup_steps
    span = max(cfg.max_steps - cfg.warmup_steps, 1)
    return cfg.learning_rate * 0.5 * (1 + math.cos(math.pi * min(1.0, (step - cfg.warmup_steps) / span)))


class PriorTrainer:
    """The denoiser, its optimizer, EMA weights and token statistics, one gradient step at a time."""

    def __init__(self, cfg: PriorTrainCfg, data: LatentDataset, data_folder: str, device: str) -> None:
        self.cfg, self.data, self.data_folder, self.device = cfg, data, data_folder, device
        self.mcfg = cfg.model_cfg()
        if cfg.window > self.mcfg.max_frames:
            raise ValueError(f"window {cfg.window} exceeds the model's max_frames {self.mcfg.max_frames}")
        torch.manual_seed(cfg.seed)
        self.model = CausalDenoiser(self.mcfg).to(device)
        self.opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
        self.ema = copy.deepcopy(self.model).requires_grad_(False) if cfg.ema > 0 else None
        self.step = 0
        self.stats: TokenStats | None = None  # the dataset's, or the resumed checkpoint's
        self.gen: torch.Generator | None = None

    def start(self) -> None:
        """A fresh run: the token statistics of this dataset's training windows."""
        self.stats = self.data.statistics()

    def resume(self, path: Path) -> bool:
        """Continue from a checkpoint of this format; False when it holds no optimizer state (a compact one:
        AdamW restarts). Errors name the file."""
        try:
            state = torch.load(path, map_location=self.device, weights_only=False)
            self.model.load_state_dict(state["model"])
            has_opt = state.get("optimizer") is not None
            if has_opt:
                self.opt.load_state_dict(state["optimizer"])
            if self.ema is not None and state.get("ema") is not None:
                self.ema.load_state_dict(state["ema"])
        except (FileNotFoundError, RuntimeError, KeyError) as e:
            raise ValueError(f"cannot resume from {path}: {str(e).splitlines()[0]}") from e
        self.step = state["step"]
        self.stats = TokenStats(state["stats"]["mean"], state["stats"]["std"]).to(self.device)
        return has_opt

    def train_step(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One AdamW step on a batch of training windows; returns (loss, noise levels, x0 error per window)."""
        cfg, data = self.cfg, self.data
        if self.gen is None:
            self.gen = torch.Generator(device=self.device).manual_seed(cfg.seed + self.step)
        for group in self.opt.param_groups:
            group["lr"] = lr_at(self.step, cfg)
        pick = torch.randint(len(data.train.starts), (cfg.batch_size,), generator=self.gen, device=self.device)
        x = self.stats.normalise(data.raw(data.train.starts[pick]))
        loss, levels, err = diffusion_forcing_loss(self.model, x, self.gen)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.opt.step()
        if self.ema is not None:
            with torch.no_grad():
                for pe, pm in zip(self.ema.parameters(), self.model.parameters(), strict=True):
                    pe.lerp_(pm, 1 - cfg.ema)
        self.step += 1
        return loss, levels, err

    @torch.no_grad()
    def validation(self) -> float:
        """The diffusion-forcing loss on validation windows (fixed draw), with the EMA weights when kept."""
        data, cfg = self.data, self.cfg
        if len(data.val.starts) == 0:
            return float("nan")
        net = self.ema if self.ema is not None else self.model
        net.eval()
        g = torch.Generator(device=self.device).manual_seed(12345)
        total = 0.0
        for _ in range(cfg.val_batches):
            pick = torch.randint(len(data.val.starts), (min(cfg.batch_size, 256),), generator=g, device=self.device)
            total += float(diffusion_forcing_loss(net, self.stats.normalise(data.raw(data.val.starts[pick])), g)[0])
        self.model.train()
        return total / cfg.val_batches

    def save(self, run: Path) -> Path:
        """``run/model_<step>.pt``, written atomically: the format ``prior/load.py`` reads."""
        state = {
            "model": self.model.state_dict(),
            "ema": self.ema.state_dict() if self.ema is not None else None,
            "optimizer": self.opt.state_dict(),
            "step": self.step,
            "model_cfg": to_dict(self.mcfg),
            "train_cfg": to_dict(self.cfg),
            "stats": {"mean": self.stats.mean.cpu(), "std": self.stats.std.cpu()},
            "data": {"folder": self.data_folder, **self.data.summary()},
        }
        return atomic_write(run / f"model_{self.step}.pt", lambda tmp: torch.save(state, tmp))


def train(trainer: PriorTrainer, run: Path, end: int, limit_min: float | None, writer,
          log: Callable[[str], None] = print) -> None:  # fmt: skip
    """Steps up to ``end``, logging to the tensorboard ``writer`` and saving every ``save_every`` steps (and at
    the end). The clock is read after every step, not only at saves: once one more step and a save would pass
    ``limit_min`` minutes, it saves and stops, so a device command's deadline (``--stop-by``) holds even when the
    first ``save_every`` steps take longer than the whole window."""
    cfg, mcfg = trainer.cfg, trainer.mcfg
    t0 = time.monotonic()
    save_s, steps = 0.0, 0  # the last save's duration; steps taken in this call
    trainer.model.train()
    while trainer.step < end:
        loss, levels, err = trainer.train_step()
        step, steps = trainer.step, steps + 1
        now = time.monotonic()
        out_of_time = limit_min is not None and (now - t0) * (steps + 1) / steps + save_s > limit_min * 60
        if step % cfg.log_every == 0:
            writer.add_scalar("loss/train", loss.item(), step)
            writer.add_scalar("lr", lr_at(step, cfg), step)
            for lo in range(0, mcfg.steps, 10):  # x0 error per band of noise levels
                m = (levels >= lo) & (levels < lo + 10)
                if bool(m.any()):
                    writer.add_scalar(f"x0_error/levels_{lo}-{lo + 9}", float(err[m].mean()), step)
        if step % cfg.save_every == 0 or step == end or out_of_time:
            writer.add_scalar("loss/validation", trainer.validation(), step)
            path = trainer.save(run)
            save_s = time.monotonic() - now
            elapsed = (time.monotonic() - t0) / 60
            log(f"[prior] step {step}/{end}: loss {loss.item():.4f}, {elapsed:.1f} min, saved {path.name}")
            if out_of_time and step < end:
                log(
                    f"[prior] stopping at step {step} ({elapsed:.1f} of {limit_min:.1f} min). "
                    f"Resume with --resume {run}"
                )
                break
