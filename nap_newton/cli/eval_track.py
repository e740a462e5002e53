"""Evaluate a tracker: per-clip success, MPJPE (global and root-relative, mm) and jerk over a motion library
and/or held-out motion files, as JSON. Clips the quality report flags with the task's ``exclude_flags`` are
left out of the figures, and listed next to them."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from nap_newton.cli.args import (
    add_tracking_eval_args,
    device_arg,
    repeats_text,
    success_text,
    tracking_eval_options,
    writable_file,
)
from nap_newton.cli.errors import command, error_exit
from nap_newton.paths import latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--checkpoint", default=None, help="model_N.pt or a run folder (required unless --baseline)")
    p.add_argument(
        "--baseline",
        choices=["reference-pd"],
        default=None,
        help="evaluate no policy: reference-pd sets the PD targets to the reference's next-frame joint angles "
        "(what the physics does with the motion before any learning)",
    )
    p.add_argument("--config", default=None, help="training YAML (default rsl_configs/track.yaml)")
    p.add_argument("--library", default=None, help="motion library (default: the config's)")
    p.add_argument("--files", nargs="*", default=[], help="held-out motion files, evaluated as their own set")
    p.add_argument("--include-flagged", action="store_true", help="evaluate flagged clips too")
    add_tracking_eval_args(p)
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--out", type=writable_file, default=None, help="JSON file to write")
    p.add_argument("--record", default=None, help="folder for per-clip simulated and reference trajectories")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.compose import evaluate_tracking
    from nap_newton.motion.loaders import library_of_files
    from nap_newton.rl import ledger as L

    if (args.checkpoint is None) == (args.baseline is None):
        return error_exit("give either --checkpoint or --baseline")
    ckpt = latest_checkpoint(args.checkpoint) if args.checkpoint else None
    result: dict = {
        "checkpoint": str(ckpt) if ckpt else None,
        "baseline": args.baseline,
        "device": L.device_label(args.device),
        "training": L.load_ledger(ckpt.parent) if ckpt else None,  # samples, wall-clock and devices behind it
    }
    opts = tracking_eval_options(args)
    result["library"] = evaluate_tracking("track", args.config, args.library, ckpt, args.device,
                                          args.include_flagged, args.record, **opts)  # fmt: skip
    if args.files:
        with tempfile.TemporaryDirectory() as tmp:
            held = library_of_files(args.files, Path(tmp) / "held_out.npz")
            record = Path(args.record) / "held_out" if args.record else None
            result["held_out"] = evaluate_tracking("track", args.config, held, ckpt, args.device,
                                                   args.include_flagged, record, **opts)  # fmt: skip
    for key in ("library", "held_out"):
        if key in result:
            r = result[key]
            print(
                f"{key}: {r['clips']} clips, success {success_text(r)}, MPJPE {r['mpjpe_mm']:.1f} mm "
                f"(root-relative {r['mpjpe_root_rel_mm']:.1f}), jerk {r['jerk_success_only']:.0f}; "
                f"left out {len(r['left_out'])}: {', '.join(x['clip'] for x in r['left_out']) or 'none'}"
            )
            for part in ("subset", "rest"):
                if part in r:
                    q = r[part]
                    print(
                        f"  {part}{' (' + ', '.join(q['categories']) + ')' if 'categories' in q else ''}: "
                        f"{q['clips']} clips, success {success_text(q, r)}, MPJPE {q['mpjpe_mm']:.1f} mm"
                    )
            print(
                "  by category: "
                + ", ".join(f"{c} {b['success_rate']:.2f} of {b['clips']}" for c, b in r["by_category"].items())
            )
            if "repeats" in r:
                print("  " + repeats_text(r["repeats"]))
    if args.out:
        from nap_newton.eval.results import write_json

        write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
