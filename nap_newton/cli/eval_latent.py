"""Evaluate a distilled latent action model (a `--task distill` run):

(a) tracking through encoder mean -> decoder on the motion library (and held-out files), next to the teacher it
    was distilled from (the teacher's weights travel in the checkpoint);
(b) rollouts that sample z from the learned prior every frame from a standing start (the `stand` task, no
    policy): the fraction of worlds that stay up for the whole episode, mean fall-free time and jerk;
(c) KL(q || p) per latent dimension over the states visited in tracking; dimensions below --collapsed-kl are
    listed as collapsed.
JSON with device, checkpoint, training ledger and wall-clock."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from nap_newton.cli.args import (
    add_tracking_eval_args,
    device_arg,
    nonneg_float,
    positive_float,
    positive_int,
    repeats_text,
    success_text,
    tracking_eval_options,
    writable_file,
)
from nap_newton.cli.errors import command
from nap_newton.paths import latest_checkpoint


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", help="distillation run folder or model_N.pt")
    p.add_argument("--config", default=None, help="the distillation YAML (default rsl_configs/distill.yaml)")
    p.add_argument("--library", default=None, help="motion library (default: the config's)")
    p.add_argument("--files", nargs="*", default=[], help="held-out motion files, evaluated as their own set")
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--episodes", type=positive_int, default=100, help="prior rollouts (b)")
    p.add_argument("--num-envs", type=positive_int, default=None, help="worlds for (b) (default min(episodes, 1024))")
    p.add_argument("--seconds", type=positive_float, default=10.0, help="length of a prior rollout episode (b)")
    p.add_argument("--collapsed-kl", type=nonneg_float, default=0.01, help="KL per dimension below this: collapsed")
    p.add_argument("--skip-teacher", action="store_true", help="do not evaluate the teacher next to the student")
    add_tracking_eval_args(p)
    p.add_argument("--out", type=writable_file, default=None, help="JSON file to write")
    return p.parse_args(argv)


def prior_rollouts(ckpt: Path, device: str, episodes: int, num_envs: int, seconds: float, seed: int = 0) -> dict:
    """(b): z ~ p(z | s) every frame, decoded from the live state, from `stand`'s initial poses (no pushes)."""
    import dataclasses

    from nap_newton.compose import load_train_cfg, make_env
    from nap_newton.eval.episodes import run_episodes
    from nap_newton.eval.policies import zero_policy
    from nap_newton.rl.runner import seed_everything

    cfg, tcfg = load_train_cfg("stand")
    cfg.num_envs = num_envs
    cfg.env = dataclasses.replace(cfg.env, episode_length_s=seconds)
    tcfg = dataclasses.replace(tcfg, push_velocity=0.0)
    cfg.action = {"name": "latent", "checkpoint": str(ckpt), "residual_on_prior": False, "sample_prior": True}
    seed_everything(seed)
    env = make_env("stand", cfg, tcfg, device)
    stats = run_episodes(env, zero_policy(env), episodes)
    return {
        "episodes": stats["episodes"],
        "stay_up_fraction": stats["success_rate"],  # stand's rule: the episode ran to its end without a fall
        "mean_fall_free_s": stats["mean_length_s"],
        "episode_s": seconds,
        "jerk": stats["jerk"],
        "diverged": stats["diverged"],
    }


def kl_per_dimension(ckpt: Path, cfg, task_cfg, device: str, steps: int = 60) -> list[float]:
    """(c): the student tracks (z = mu) from random clip times in cfg.num_envs worlds; KL(q || p) per dimension,
    averaged over every visited state."""
    import torch

    from nap_newton.compose import load_policy
    from nap_newton.rl.distill import kl_per_dimension as kl_dims

    loaded = load_policy("distill", cfg, task_cfg, device, ckpt)
    vec, student = loaded.vec, loaded.runner.alg.student
    student.eval()
    obs = vec.get_observations()
    total = None
    with torch.no_grad():
        for _ in range(steps):
            kl = kl_dims(student, obs)
            total = kl if total is None else total + kl
            obs, *_ = vec.step(student(obs))
    return (total / steps).tolist()


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.compose import load_train_cfg
    from nap_newton.eval.results import write_json
    from nap_newton.rl import checkpoints as C
    from nap_newton.rl import ledger as L

    t0 = time.monotonic()
    cfg, _ = load_train_cfg("distill", args.config)
    if cfg.algorithm.name != "distill":
        raise ValueError(f"{args.config}: not a distillation config (algorithm.name is {cfg.algorithm.name})")
    ckpt = latest_checkpoint(args.checkpoint)
    if "student_state_dict" not in C.read(ckpt):
        raise C.CheckpointError(f"{ckpt} is not a distillation checkpoint (no student network)")
    result: dict = {"checkpoint": str(ckpt), "device": L.device_label(args.device),
                    "training": L.load_ledger(ckpt.parent)}  # fmt: skip
    result.update(_tracking(args, ckpt))
    n = args.num_envs or min(args.episodes, 1024)
    result["prior_rollouts"] = prior_rollouts(ckpt, args.device, args.episodes, n, args.seconds)
    cfg, task_cfg = load_train_cfg("distill", args.config)
    cfg.num_envs = min(cfg.num_envs, 64)
    kl = kl_per_dimension(ckpt, cfg, task_cfg, args.device)
    result["kl_per_dim"] = kl
    result["collapsed_dims"] = [i for i, v in enumerate(kl) if v < args.collapsed_kl]
    result["wall_s"] = round(time.monotonic() - t0, 1)
    _report(result)
    if args.out:
        write_json(args.out, result)
    return 0


def _tracking(args: argparse.Namespace, ckpt: Path) -> dict:
    """(a): the student (and its teacher) on the library, the student on held-out files."""
    from nap_newton.compose import evaluate_tracking
    from nap_newton.motion.loaders import library_of_files

    def evaluate(library, include_flagged: bool = False, teacher: bool = False) -> dict:
        return evaluate_tracking("distill", args.config, library, ckpt, args.device, include_flagged, teacher=teacher,
                                 **tracking_eval_options(args))  # fmt: skip

    out: dict = {"tracking": {"student": evaluate(args.library)}}
    if not args.skip_teacher:
        out["tracking"]["teacher"] = evaluate(args.library, teacher=True)
    if args.files:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            out["held_out"] = {"student": evaluate(library_of_files(args.files, Path(tmp) / "held_out.npz"), True)}
    return out


def _report(result: dict) -> None:
    from nap_newton.eval.results import json_safe

    p = result["prior_rollouts"]
    for who, r in result["tracking"].items():  # the student, then its teacher
        sub = f"; on the subset {success_text(r['subset'], r)} of {r['subset']['clips']}" if "subset" in r else ""
        print(f"{who}: success {success_text(r)}, MPJPE {r['mpjpe_mm']:.1f} mm{sub}")
        if "repeats" in r:
            print("  " + repeats_text(r["repeats"]))
    print(
        f"prior rollouts: {p['stay_up_fraction']:.3f} stay up for {p['episode_s']:g} s, mean fall-free "
        f"{p['mean_fall_free_s']:.2f} s, jerk {json_safe(p['jerk'])}; collapsed dims: {result['collapsed_dims']}"
    )


if __name__ == "__main__":
    sys.exit(main())
