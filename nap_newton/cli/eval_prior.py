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
import json
import sys
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_float, positive_int, world_counts, writable_file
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


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    from nap_newton.eval.episodes import loop_frames_per_s, run_episodes
    from nap_newton.eval.prior import PredictionMeter, chunk_latency_ms, gaussian_noise_policy, x0_errors
    from nap_newton.eval.results import write_json
    from nap_newton.prior.dataset import LatentDataset
    from nap_newton.prior.load import load_prior
    from nap_newton.rl.ledger import device_label

    parts = set(args.parts.split(","))
    if not parts <= {"a", "b", "c"}:
        print(f"error: --parts takes a, b and c, got {args.parts!r}", file=sys.stderr)
        return 2
    try:
        ckpt = latest_checkpoint(args.checkpoint)
        model, stats = load_prior(ckpt, args.device)
        latest_checkpoint(args.latent)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    meta = torch.load(ckpt, map_location="cpu", weights_only=False)
    result: dict = {
        "checkpoint": str(ckpt),
        "step": meta.get("step"),
        "parameters": model.num_parameters(),
        "model": meta.get("model_cfg"),
        "device": device_label(args.device),
        "chunk": args.chunk,
        "ddim_steps": args.ddim_steps,
    }
    torch.manual_seed(args.seed)
    if "a" in parts:
        folder = args.data or (meta.get("data") or {}).get("folder")
        try:
            data = LatentDataset(folder, meta["train_cfg"]["window"], meta["train_cfg"]["stride"], args.device)
        except (FileNotFoundError, ValueError, TypeError) as e:
            print(f"error: (a) needs the dataset (--data): {e}", file=sys.stderr)
            return 2
        err = x0_errors(model, stats, data, args.windows, args.seed)
        result["x0_error"] = {"levels": list(range(model.cfg.steps)), "split": "validation", **err}
        bands = {
            lo: sum(err["all"][lo : lo + 10]) / len(err["all"][lo : lo + 10]) for lo in range(0, len(err["all"]), 10)
        }
        print("(a) x0 error (normalised MSE) by noise level: "
              + ", ".join(f"{lo}-{lo + 9}: {v:.4f}" for lo, v in bands.items()), flush=True)  # fmt: skip
    if "b" in parts:
        n = args.num_envs or min(args.episodes, 4096)
        env = _env(args, ckpt, n, args.seconds)
        recorder = None
        if args.record:
            from nap_newton.render.record import TrajectoryRecorder

            recorder = TrajectoryRecorder(env.frame_env, world=0, max_frames=round(args.seconds * 30))
        meter = PredictionMeter(env)
        noise = gaussian_noise_policy(env, args.seed)

        def policy(obs):  # run_episodes calls it before each step: compare the last chunk, then start one
            meter.end()
            meter.begin()
            return noise(obs)

        try:
            stats_b = run_episodes(env, policy, args.episodes)
        finally:
            meter.close()
        result["closed_loop"] = {
            "episodes": stats_b["episodes"],
            "seconds": args.seconds,
            "schedule": args.schedule,
            "stay_up_fraction": stats_b["success_rate"],
            "mean_length_s": stats_b["mean_length_s"],
            "jerk": stats_b["jerk"],
            "prediction_error": meter.summary(),
            "num_envs": n,
            "wall_s": stats_b["wall_s"],
        }
        print(f"(b) stay up {args.seconds:g} s: {stats_b['success_rate']:.3f} of {stats_b['episodes']} episodes, "
              f"jerk {stats_b['jerk']:.1f}, prediction error {json.dumps(meter.summary())}", flush=True)  # fmt: skip
        if recorder is not None:
            recorder.trajectory(label=f"prior {ckpt.name}, random noise").save(args.record)
    if "c" in parts:
        speed = []
        for batch in args.batches:
            row = {"batch": batch}
            for schedule in ("full_sequence", "autoregressive"):
                row[f"chunk_ms_{schedule}"] = chunk_latency_ms(model, batch, args.chunk, 4, args.ddim_steps, schedule)
            env = _env(args, ckpt, batch, 1e4)
            row["loop_frames_per_s"] = loop_frames_per_s(env, gaussian_noise_policy(env, args.seed))
            speed.append(row)
            print(f"(c) batch {batch}: chunk {row['chunk_ms_full_sequence']:.2f} ms full sequence, "
                  f"{row['chunk_ms_autoregressive']:.2f} ms autoregressive; loop "
                  f"{row['loop_frames_per_s']:,.0f} frames/s ({args.schedule})", flush=True)  # fmt: skip
        result["speed"] = {"device": device_label(args.device), "rows": speed}
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
