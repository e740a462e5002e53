"""Write a compact copy of a checkpoint (the networks in fp16, no optimizer state): the form that is committed
as a later stage's input and carried between machines to resume training (Adam restarts). Takes rsl-rl
checkpoints (tracker, latent model, policies) and diffusion-prior checkpoints (scripts/train_prior.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nap_newton.cli.args import writable_file
from nap_newton.cli.errors import command
from nap_newton.paths import latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("checkpoint", help="a model_N.pt, or a run directory (its newest checkpoint is taken)")
    p.add_argument("--out", type=writable_file, required=True, help="file to write")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.prior.load import export_compact_prior, is_prior_checkpoint
    from nap_newton.rl import checkpoints as C

    src = latest_checkpoint(args.checkpoint)
    dst = export_compact_prior(src, args.out) if is_prior_checkpoint(src) else C.export_compact(src, args.out)
    print(f"wrote {dst} ({dst.stat().st_size / 1e6:.1f} MB) from {src} ({Path(src).stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
