"""Train the diffusion prior on a state-latent dataset (scripts/collect_latent_dataset.py): diffusion forcing,
x0 prediction, AdamW with warm-up and cosine decay, gradient clipping, optional EMA weights; resumable, with
--max-minutes, tensorboard (loss, loss per noise level, validation loss) and checkpoints that carry their config
and the dataset's token statistics (rsl_configs/prior.yaml)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_float, positive_int
from nap_newton.cli.errors import command
from nap_newton.paths import latest_checkpoint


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


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.config import load
    from nap_newton.paths import CONFIG_DIR, RUNS_DIR
    from nap_newton.prior.dataset import LatentDataset
    from nap_newton.prior.train import PriorTrainCfg, PriorTrainer
    from nap_newton.rl.rundir import RunLock, claim_run_dir

    cfg = load(PriorTrainCfg, Path(args.config) if args.config else CONFIG_DIR / "prior.yaml")
    data = LatentDataset(args.data, cfg.window, cfg.stride, args.device)
    trainer = PriorTrainer(cfg, data, str(args.data), args.device)
    if args.resume:
        ckpt = latest_checkpoint(args.resume)
        if not trainer.resume(ckpt):  # a compact checkpoint (export_checkpoint.py) has no optimizer state
            print(f"[prior] {ckpt} has no optimizer state (compact): AdamW restarts", flush=True)
        run = Path(args.run_dir) if args.run_dir else ckpt.parent
    else:
        trainer.start()
        run = Path(args.run_dir) if args.run_dir else RUNS_DIR / "prior" / time.strftime("%Y-%m-%d_%H-%M-%S")
    claim_run_dir(run, args.resume)
    with RunLock(run):
        _train(args, trainer, run)
    return 0


def _train(args: argparse.Namespace, trainer, run: Path) -> None:
    """The training loop (prior/train.py), with the run folder claimed and locked."""
    from torch.utils.tensorboard import SummaryWriter

    from nap_newton.prior.train import train
    from nap_newton.rl.ledger import device_label

    cfg, mcfg = trainer.cfg, trainer.mcfg
    writer = SummaryWriter(str(run), purge_step=trainer.step if args.resume else None)
    end = cfg.max_steps if args.steps is None else min(cfg.max_steps, trainer.step + args.steps)
    print(f"[prior] {trainer.model.num_parameters():,} parameters ({cfg.preset}: width {mcfg.width}, depth "
          f"{mcfg.depth}, heads {mcfg.heads}) on {device_label(args.device)}; data {trainer.data.summary()}; steps "
          f"{trainer.step}..{end} -> {run}", flush=True)  # fmt: skip
    limit = args.max_minutes
    if args.stop_by is not None:
        limit = min(limit if limit is not None else math.inf, (args.stop_by - time.time()) / 60)
    train(trainer, run, end, limit, writer, log=lambda line: print(line, flush=True))
    writer.close()


if __name__ == "__main__":
    sys.exit(main())
