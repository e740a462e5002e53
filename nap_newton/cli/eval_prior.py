"""Evaluate a diffusion prior checkpoint (scripts/train_prior.py) in three parts, written as one JSON:

(a) validation x0 error at every noise level and per feature group (needs the dataset it was trained on:
    the checkpoint names it, --data overrides);
(b) closed loop from random noise on flat ground: the prior proposes k latents, the decoder (--latent) turns
    them into PD targets from the simulator's proprioception, the k frames run, the new frames enter the
    history. Reported: the fraction of episodes that stay up for the whole episode (no fall: pelvis low or a
    non-foot body on the ground), jerk, and the error between the prior's predicted states and the simulated
    ones;
(c) chunk latency at each --batches size for both schedules, and the whole loop's simulated frames per second
    at each size, the device named.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_float, positive_int, world_counts, writable_file
from nap_newton.cli.errors import command, error_exit
from nap_newton.paths import latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", help="prior run folder (newest model_N.pt) or checkpoint file")
    p.add_argument("--latent", required=True, help="the latent model (distillation run) whose decoder made the data")
    p.add_argument("--data", default=None, help="the dataset folder (default: the one the checkpoint names)")
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--episodes", type=positive_int, default=1000, help="closed-loop episodes (b)")
    p.add_argument("--num-envs", type=positive_int, default=None, help="worlds for (b) (default: min(episodes, 4096))")
    p.add_argument("--seconds", type=positive_float, default=10.0, help="episode length for (b)")
    p.add_argument("--chunk", type=positive_int, default=8, help="k frames per chunk")
    p.add_argument("--ddim-steps", type=positive_int, default=5)
    p.add_argument("--schedule", choices=["full_sequence", "autoregressive"], default="autoregressive",
                   help="the schedule of the closed loop (b); (c) measures both")  # fmt: skip
    p.add_argument("--batches", type=world_counts, default=[1, 4096], help="world counts for (c), e.g. 1,4096")
    p.add_argument("--windows", type=positive_int, default=256, help="validation windows for (a)")
    p.add_argument("--parts", default="a,b,c", help="which parts to run, e.g. a,c")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=writable_file, default="docs/results/prior_eval.json")
    p.add_argument("--record", default=None, help="save world 0's first episode of (b) as a trajectory (.npz)")
    return p.parse_args(argv)


def _env(args, ckpt: Path, num_envs: int, seconds: float):
    """Flat ground, standing starts without pushes, the NaP layer over the prior and decoder."""
    from nap_newton.compose import load_train_cfg, make_env

    cfg, tcfg = load_train_cfg("stand")
    cfg.num_envs = num_envs
    cfg.env.episode_length_s = seconds
    cfg.action = {"name": "nap", "chunk": args.chunk, "prior": str(ckpt), "latent": args.latent,
                  "ddim_steps": args.ddim_steps, "schedule": args.schedule}  # fmt: skip
    tcfg.push_velocity = 0.0
    return make_env("stand", cfg, tcfg, args.device)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    from nap_newton.eval import prior as E
    from nap_newton.eval.results import write_json
    from nap_newton.prior.load import load_prior
    from nap_newton.rl.ledger import device_label

    parts = set(args.parts.split(","))
    if not parts <= {"a", "b", "c"}:
        return error_exit(f"--parts takes a, b and c, got {args.parts!r}")
    ckpt = latest_checkpoint(args.checkpoint)
    model, stats = load_prior(ckpt, args.device)
    latest_checkpoint(args.latent)
    meta = torch.load(ckpt, map_location="cpu", weights_only=False)
    result: dict = {"checkpoint": str(ckpt), "step": meta.get("step"), "parameters": model.num_parameters(),
                    "model": meta.get("model_cfg"), "device": device_label(args.device), "chunk": args.chunk,
                    "ddim_steps": args.ddim_steps}  # fmt: skip
    torch.manual_seed(args.seed)
    if "a" in parts:
        result["x0_error"] = E.x0_part(model, stats, _dataset(args, meta), args.windows, args.seed)
    if "b" in parts:
        env = _env(args, ckpt, args.num_envs or min(args.episodes, 4096), args.seconds)
        result["closed_loop"] = E.closed_loop_part(env, args.episodes, args.seconds, args.schedule, args.seed,
                                                   args.record, label=f"prior {ckpt.name}")  # fmt: skip
    if "c" in parts:
        rows = E.speed_part(model, lambda batch: _env(args, ckpt, batch, 1e4), args.batches, args.chunk,
                            args.ddim_steps, args.schedule, args.seed)  # fmt: skip
        result["speed"] = {"device": device_label(args.device), "rows": rows}
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


def _dataset(args: argparse.Namespace, meta: dict):
    """(a)'s dataset: --data, else the folder the checkpoint was trained on, with its window and stride."""
    from nap_newton.prior.dataset import LatentDataset

    folder = args.data or (meta.get("data") or {}).get("folder")
    try:
        return LatentDataset(folder, meta["train_cfg"]["window"], meta["train_cfg"]["stride"], args.device)
    except (FileNotFoundError, ValueError, TypeError) as e:
        raise ValueError(f"(a) needs the dataset (--data): {e}") from e


if __name__ == "__main__":
    sys.exit(main())
