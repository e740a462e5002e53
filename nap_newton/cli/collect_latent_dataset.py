"""Collect the diffusion prior's state-latent dataset: a distilled latent model (scripts/train.py --task distill)
tracks every usable clip of a motion library; per frame the latent (encoder mean) and the compact-state inputs
after it are written, one shard per pass (clean; noisy: small action noise; perturbed: perturbed starts), only
sequences tracked without failure (the rest counted and listed in summary.json), split train/validation by clip.
Failure is the tracking evaluation's (a mean body error past 0.5 m, PHC's, or a fall), not the distillation's
tighter 0.25 m, which ends training episodes early to label recoveries: a run that eval_track.py would call a
success is kept."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nap_newton.cli.args import device_arg, nonneg_float, positive_float, positive_int
from nap_newton.cli.errors import command, error_exit
from nap_newton.paths import latest_checkpoint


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
    p.add_argument(
        "--fail-error",
        type=positive_float,
        default=None,
        metavar="M",
        help="a run fails once the mean body error passes M metres (default: the config's task.max_error or the "
        "evaluation's 0.5, whichever is larger)",
    )
    p.add_argument(
        "--repeats",
        type=positive_int,
        default=1,
        help="worlds per clip: the noisy and perturbed passes play each clip this many times at once, "
        "each with its own noise (on a GPU nearly free; on the CPU it costs as many times the time)",
    )
    return p.parse_args(argv)


def _collect(args: argparse.Namespace, collect_cfg) -> dict:
    """The distillation config's tracking task over every usable clip of the library (of its ``categories``, the
    subset the latent model learned, when it names some), one world each with absolute actions, driven by the
    latent model's encoder and decoder (data/collect.py)."""
    from nap_newton.compose import load_train_cfg, make_env
    from nap_newton.data.collect import collect
    from nap_newton.envs.clips import worlds_for_clips
    from nap_newton.eval import EVAL_FAIL_ERROR_M
    from nap_newton.motion.library import MotionLibrary
    from nap_newton.motion.quality import usable_clips
    from nap_newton.prior.latent import load_latent_model

    cfg, task_cfg = load_train_cfg("distill", args.config)
    ckpt = latest_checkpoint(args.latent)
    library = args.library or task_cfg.motion_library
    lib = MotionLibrary(library)
    clips, flagged = usable_clips(lib, task_cfg.exclude_flags, task_cfg.categories)
    model = load_latent_model(ckpt, args.device)
    # never stricter than the evaluation: the config's 0.25 m ends training episodes early to label recoveries
    fail = args.fail_error if args.fail_error is not None else max(task_cfg.max_error, EVAL_FAIL_ERROR_M)
    cfg, tcfg = worlds_for_clips(cfg, task_cfg, str(library), clips * collect_cfg.repeats, residual_actions=False,
                                 max_error=fail)  # fmt: skip
    env = make_env("distill", cfg, tcfg, args.device)
    header = {"latent": str(ckpt), "library": str(library), "categories": task_cfg.categories, "fail_error_m": fail,
              "left_out": {Path(lib.sources[c]).stem: why for c, why in flagged.items()}}  # fmt: skip
    return collect(env, model, clips, Path(args.out), collect_cfg, header)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.data.collect import CollectCfg, PassCfg

    known = {
        "clean": PassCfg("clean"),
        "noisy": PassCfg("noisy", action_noise=args.action_noise, seed=1),
        "perturbed": PassCfg("perturbed", perturb=True, seed=2),
    }
    unknown = [n for n in args.passes.split(",") if n and n not in known]
    if unknown:
        return error_exit(f"--passes: unknown pass {unknown}; valid: {', '.join(known)}")
    passes = [known[n] for n in args.passes.split(",") if n]
    if not passes or args.val_fraction >= 1:
        return error_exit("give at least one pass and a --val-fraction below 1")
    summary = _collect(args, CollectCfg(passes=passes, val_fraction=args.val_fraction, repeats=args.repeats))
    total = sum(p["frames"] for p in summary["passes"].values())
    print(f"wrote {args.out}: {total} frames ({total / 1800:.1f} min) in {len(passes)} passes, {summary['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
