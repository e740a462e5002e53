"""Collect the diffusion prior's state-latent dataset: a distilled latent model (scripts/train.py --task distill)
tracks every usable clip of a motion library; per frame the latent (encoder mean) and the compact-state inputs
after it are written, one shard per pass (clean; noisy: small action noise; perturbed: perturbed starts), only
sequences tracked without failure (the rest counted and listed in summary.json), split train/validation by clip."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nap_newton.cli.args import device_arg, nonneg_float


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--latent", required=True, help="distillation run folder or checkpoint")
    p.add_argument("--library", default=None, help="motion library (default: the config's)")
    p.add_argument("--out", required=True, help="dataset folder to write")
    p.add_argument("--config", default=None, help="distillation YAML (default rsl_configs/distill.yaml)")
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--passes", default="clean,noisy,perturbed", help="comma-separated: clean, noisy, perturbed")
    p.add_argument("--action-noise", type=nonneg_float, default=0.03, help="noise std of the noisy pass")
    p.add_argument("--val-fraction", type=nonneg_float, default=0.1, help="clips held out for validation")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.config import ConfigError
    from nap_newton.data.collect import CollectCfg, PassCfg, collect
    from nap_newton.rl import checkpoints as C
    from nap_newton.rl.runner import load_train_cfg

    known = {
        "clean": PassCfg("clean"),
        "noisy": PassCfg("noisy", action_noise=args.action_noise, seed=1),
        "perturbed": PassCfg("perturbed", perturb=True, seed=2),
    }
    try:
        passes = [known[n] for n in args.passes.split(",") if n]
    except KeyError as e:
        print(f"error: --passes: unknown pass {e}; valid: {', '.join(known)}", file=sys.stderr)
        return 2
    if not passes or args.val_fraction >= 1:
        print("error: give at least one pass and a --val-fraction below 1", file=sys.stderr)
        return 2
    try:
        cfg, task_cfg = load_train_cfg("distill", args.config)
        ckpt = C.latest_checkpoint(args.latent)
        summary = collect(
            ckpt,
            args.library or task_cfg.motion_library,
            Path(args.out),
            cfg,
            task_cfg,
            CollectCfg(passes=passes, val_fraction=args.val_fraction),
            args.device,
        )
    except (ConfigError, FileNotFoundError, ValueError, C.CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    total = sum(p["frames"] for p in summary["passes"].values())
    print(f"wrote {args.out}: {total} frames ({total / 1800:.1f} min) in {len(passes)} passes, {summary['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
