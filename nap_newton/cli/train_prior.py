"""Train the diffusion prior on a state-latent dataset (scripts/collect_latent_dataset.py): diffusion forcing,
x0 prediction, AdamW with warm-up and cosine decay, gradient clipping, optional EMA weights; resumable, with
--max-minutes, tensorboard (loss, loss per noise level, validation loss) and checkpoints that carry their config
and the dataset's token statistics (rsl_configs/prior.yaml)."""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_float, positive_int
from nap_newton.config import one_of, ranged
from nap_newton.paths import latest_checkpoint


@dataclass
class PriorTrainCfg:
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


def lr_at(step: int, cfg: PriorTrainCfg) -> float:
    """Linear warm-up to the learning rate, then cosine decay to zero at ``max_steps``."""
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return cfg.learning_rate * (step + 1) / cfg.warmup_steps
    span = max(cfg.max_steps - cfg.warmup_steps, 1)
    return cfg.learning_rate * 0.5 * (1 + math.cos(math.pi * min(1.0, (step - cfg.warmup_steps) / span)))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--config", default=None, help="YAML (default rsl_configs/prior.yaml)")
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--steps", type=positive_int, default=None, help="steps to run now (default: to max_steps)")
    p.add_argument("--max-minutes", type=positive_float, default=None, help="stop (after a checkpoint) by then")
    p.add_argument(
        "--stop-by", type=positive_float, default=None, help="also stop by this Unix time (scripts/chain.py's deadline)"
    )
    p.add_argument("--run-dir", default=None, help="where to write (default runs/prior/<timestamp>)")
    p.add_argument("--resume", default=None, help="run folder or checkpoint to continue")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    from nap_newton.config import ConfigError, from_dict, load, to_dict
    from nap_newton.paths import CONFIG_DIR, RUNS_DIR
    from nap_newton.prior.dataset import LatentDataset
    from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser, DenoiserCfg
    from nap_newton.prior.tokens import TokenStats

    try:
        cfg = load(PriorTrainCfg, Path(args.config) if args.config else CONFIG_DIR / "prior.yaml")
        base = to_dict(DENOISER_PRESETS[cfg.preset])
        mcfg = from_dict(DenoiserCfg, {**base, **cfg.model}, "model")
        data = LatentDataset(args.data, cfg.window, cfg.stride, args.device)
    except (ConfigError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if cfg.window > mcfg.max_frames:
        print(f"error: window {cfg.window} exceeds the model's max_frames {mcfg.max_frames}", file=sys.stderr)
        return 2
    torch.manual_seed(cfg.seed)
    model = CausalDenoiser(mcfg).to(args.device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    ema = copy.deepcopy(model).requires_grad_(False) if cfg.ema > 0 else None
    step = 0
    stats: TokenStats
    if args.resume:
        try:
            ckpt = latest_checkpoint(args.resume)
            state = torch.load(ckpt, map_location=args.device, weights_only=False)
            model.load_state_dict(state["model"])
            if state.get("optimizer") is not None:  # a compact checkpoint (export_checkpoint.py) has none
                opt.load_state_dict(state["optimizer"])
            else:
                print(f"[prior] {ckpt} has no optimizer state (compact): AdamW restarts", flush=True)
            if ema is not None and state.get("ema") is not None:
                ema.load_state_dict(state["ema"])
        except (FileNotFoundError, RuntimeError, KeyError) as e:
            print(f"error: cannot resume from {args.resume}: {str(e).splitlines()[0]}", file=sys.stderr)
            return 2
        step, stats = state["step"], TokenStats(state["stats"]["mean"], state["stats"]["std"]).to(args.device)
        run = Path(args.run_dir) if args.run_dir else ckpt.parent
    else:
        stats = data.statistics()
        run = Path(args.run_dir) if args.run_dir else RUNS_DIR / "prior" / time.strftime("%Y-%m-%d_%H-%M-%S")
    from nap_newton.rl.rundir import RunDirError, RunLock, claim_run_dir

    try:
        claim_run_dir(run, args.resume)
        lock = RunLock(run).__enter__()
    except RunDirError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        return _train(args, cfg, mcfg, data, model, opt, ema, step, stats, run)
    finally:
        lock.__exit__()


def _train(args, cfg, mcfg, data, model, opt, ema, step: int, stats, run: Path) -> int:
    """The training loop, with the run folder claimed and locked."""
    import torch
    from torch.utils.tensorboard import SummaryWriter

    from nap_newton.config import to_dict
    from nap_newton.prior.diffusion import diffusion_forcing_loss
    from nap_newton.rl import checkpoints as C
    from nap_newton.rl.ledger import device_label

    writer = SummaryWriter(str(run), purge_step=step if args.resume else None)
    end = cfg.max_steps if args.steps is None else min(cfg.max_steps, step + args.steps)
    print(
        f"[prior] {model.num_parameters():,} parameters ({cfg.preset}: width {mcfg.width}, depth {mcfg.depth}, "
        f"heads {mcfg.heads}) on {device_label(args.device)}; data {data.summary()}; steps {step}..{end} -> {run}",
        flush=True,
    )
    gen = torch.Generator(device=args.device).manual_seed(cfg.seed + step)

    def save() -> Path:
        path = run / f"model_{step}.pt"
        C.save(
            {
                "model": model.state_dict(),
                "ema": ema.state_dict() if ema is not None else None,
                "optimizer": opt.state_dict(),
                "step": step,
                "model_cfg": to_dict(mcfg),
                "train_cfg": to_dict(cfg),
                "stats": {"mean": stats.mean.cpu(), "std": stats.std.cpu()},
                "data": {"folder": str(args.data), **data.summary()},
            },
            path,
        )
        return path

    def validation() -> float:
        if len(data.val.starts) == 0:
            return float("nan")
        net = ema if ema is not None else model
        net.eval()
        g = torch.Generator(device=args.device).manual_seed(12345)
        total = 0.0
        with torch.no_grad():
            for _ in range(cfg.val_batches):
                pick = torch.randint(len(data.val.starts), (min(cfg.batch_size, 256),), generator=g, device=args.device)
                x = stats.normalise(data.raw(data.val.starts[pick]))
                total += float(diffusion_forcing_loss(net, x, g)[0])
        model.train()
        return total / cfg.val_batches

    t0 = time.monotonic()
    last_save = time.monotonic()
    limit = args.max_minutes
    if args.stop_by is not None:
        limit = min(limit if limit is not None else math.inf, (args.stop_by - time.time()) / 60)
    model.train()
    while step < end:
        for group in opt.param_groups:
            group["lr"] = lr_at(step, cfg)
        pick = torch.randint(len(data.train.starts), (cfg.batch_size,), generator=gen, device=args.device)
        x = stats.normalise(data.raw(data.train.starts[pick]))
        loss, levels, err = diffusion_forcing_loss(model, x, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        if ema is not None:
            with torch.no_grad():
                for pe, pm in zip(ema.parameters(), model.parameters(), strict=True):
                    pe.lerp_(pm, 1 - cfg.ema)
        step += 1
        if step % cfg.log_every == 0:
            writer.add_scalar("loss/train", loss.item(), step)
            writer.add_scalar("lr", lr_at(step, cfg), step)
            for lo in range(0, mcfg.steps, 10):  # x0 error per band of noise levels
                m = (levels >= lo) & (levels < lo + 10)
                if bool(m.any()):
                    writer.add_scalar(f"x0_error/levels_{lo}-{lo + 9}", float(err[m].mean()), step)
        if step % cfg.save_every == 0 or step == end:
            writer.add_scalar("loss/validation", validation(), step)
            path = save()
            elapsed = (time.monotonic() - t0) / 60
            print(
                f"[prior] step {step}/{end}: loss {loss.item():.4f}, {elapsed:.1f} min, saved {path.name}", flush=True
            )
            per_save = time.monotonic() - last_save
            last_save = time.monotonic()
            if limit is not None and step < end and elapsed + per_save / 60 > limit:
                print(f"[prior] stopping at step {step} ({elapsed:.1f} of {limit:.1f} min). "
                      f"Resume with --resume {run}", flush=True)  # fmt: skip
                break
    writer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
