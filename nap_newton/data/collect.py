"""Collect the state-latent dataset (stage 4): the distilled latent model tracks every usable clip of a motion
library in the simulator, one world per clip from its first frame, and every frame's latent z_t (the encoder
mean) and the state after it s_{t+1} are recorded. Extra passes add small action noise or start perturbed, so the
prior also sees how motion gets back on track; with ``repeats`` each clip is played by that many worlds at once,
each with its own noise (a clean pass's copies are the same run: one is kept), which multiplies the recoveries
the prior sees for little more device time (a GPU steps thousands of worlds nearly as fast as 152). Sequences
that fail (fall, lose the reference) are dropped, counted and listed; the rest are written as one shard per pass
(prior/dataset.py)."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

from nap_newton.config import ranged
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.envs.clips import run_clips
from nap_newton.prior.dataset import save_shard
from nap_newton.prior.latent import PROPRIO_DIM, LatentActionModel
from nap_newton.prior.tokens import FRAME_FIELDS, state_record


@dataclass
class PassCfg:
    name: str = "clean"
    action_noise: float = ranged(0.0, ge=0.0)  # std of Gaussian noise on the decoder's normalised actions
    perturb: bool = False  # start with hinge noise (0.1 rad std) and a horizontal root kick (up to 0.5 m/s)
    seed: int = 0


@dataclass
class CollectCfg:
    passes: list[PassCfg] = field(
        default_factory=lambda: [
            PassCfg("clean"),
            PassCfg("noisy", action_noise=0.03, seed=1),
            PassCfg("perturbed", perturb=True, seed=2),
        ]
    )
    val_fraction: float = ranged(0.1, ge=0.0, lt=1.0)  # clips held out for validation (by name, stable)
    repeats: int = ranged(1, ge=1)  # worlds per clip: the env holds clips x repeats worlds (worlds_for_clips)


def is_validation_clip(name: str, fraction: float) -> bool:
    """A clip's split from its name alone (stable across machines and runs): SHA-1 bucket below ``fraction``."""
    return int(hashlib.sha1(name.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF < fraction


def collect(
    env: ChunkedEnv,
    model: LatentActionModel,
    clips: list[int],
    out: Path,
    collect_cfg: CollectCfg,
    summary: dict,
    progress: bool = True,
) -> dict:
    """Run every pass of ``collect_cfg`` over ``clips`` in ``env`` (one world per clip, absolute actions:
    ``envs.clips.worlds_for_clips``) with the latent ``model``; writes one shard per pass and
    ``out/summary.json`` (``summary`` holds what the caller knows: the files, the clips left out) and returns it."""
    task = env.frame_env.task
    names = [Path(task.lib.sources[c]).stem + ("_mirror" if task.lib.mirrored[c] else "") for c in clips]
    summary = {**summary, "passes": {}}
    t0 = time.monotonic()
    summary["repeats"] = collect_cfg.repeats
    for p in collect_cfg.passes:
        seqs, seq_clips, seq_val, dropped = _one_pass(env, model, clips, names, p, collect_cfg, progress)
        save_shard(out / f"{p.name}.npz", seqs, seq_clips, seq_val)
        frames = sum(len(q["z"]) for q in seqs)
        summary["passes"][p.name] = {
            "action_noise": p.action_noise,
            "perturbed": p.perturb,
            "played": len(clips) * (collect_cfg.repeats if _random(p) else 1),
            "frames": frames,
            "minutes": round(frames / 30 / 60, 2),
            "kept": len(seqs),
            "dropped": len(dropped),
            "dropped_clips": dropped,
            "validation_sequences": int(sum(seq_val)),
        }
        print(f"[collect] {p.name}: kept {len(seqs)} sequences ({frames} frames, {frames / 1800:.1f} min), "
              f"dropped {len(dropped)}", flush=True)  # fmt: skip
    summary["wall_s"] = round(time.monotonic() - t0, 1)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _random(p: PassCfg) -> bool:
    """Whether a pass's copies of one clip differ (noise or a perturbed start): a clean pass plays the same run."""
    return p.action_noise > 0 or p.perturb


@torch.no_grad()
def _one_pass(env: ChunkedEnv, model: LatentActionModel, clips: list[int], names: list[str], p: PassCfg,
              collect_cfg: CollectCfg, progress: bool):  # fmt: skip
    """One pass: every clip's frame records (the latent executed, the state after it) while it tracks, from each
    of its ``repeats`` worlds (world ``k * len(clips) + i`` plays clip i); a run whose episode failed, or that
    tracked under 2 frames, is dropped. Every copy of a clip keeps the clip's name, so that they share its
    train/validation split."""
    fe = env.frame_env
    copies = collect_cfg.repeats
    if fe.num_envs != len(clips) * copies:  # the records below are per world: each world must play one clip
        raise ValueError(f"collecting records from {copies} world(s) per clip: {fe.num_envs} worlds for "
                         f"{len(clips)} clips")  # fmt: skip
    s = fe.scene
    gen = torch.Generator(device=fe.device).manual_seed(p.seed)

    def perturb(ids: torch.Tensor, job: torch.Tensor) -> None:
        dof = s.dof_pos + torch.randn(s.dof_pos.shape, generator=gen, device=fe.device) * 0.1
        kick = (torch.rand(len(ids), 3, generator=gen, device=fe.device) * 2 - 1) * 0.5
        kick[:, 2] = 0
        s.reset(ids, s.root_pos.clone(), s.root_rot.clone(), dof, root_lin_vel=s.root_lin_vel + kick,
                root_ang_vel=s.root_ang_vel.clone(), dof_vel=s.dof_vel.clone())  # fmt: skip

    rec: dict[str, list[torch.Tensor]] = {k: [] for k in FRAME_FIELDS}
    alive_frames = torch.zeros(fe.num_envs, dtype=torch.long, device=fe.device)
    latest: dict[str, torch.Tensor] = {}

    def act(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        x = obs["policy"]
        z, _ = model.encode(x[:, :PROPRIO_DIM], x[:, PROPRIO_DIM:])
        latest["z"] = z
        action = model.decode(x[:, :PROPRIO_DIM], z)
        if p.action_noise > 0:
            action = action + torch.randn(action.shape, generator=gen, device=fe.device) * p.action_noise
        return action

    def record(step, live: torch.Tensor, job: torch.Tensor) -> None:
        # the state after the step, before an auto-reset overwrote it, is what the task judged: for worlds that
        # ended, their sequence stops at the previous frame (a failed one is dropped anyway)
        for k, v in {"z": latest["z"], **state_record(s)}.items():
            rec[k].append(v.clone())
        alive_frames.add_(live.long())

    run = run_clips(env, clips * copies, act, record, start=perturb if p.perturb else None,
                    label=f"collect {p.name}" if progress else None)  # fmt: skip
    stacked = {k: torch.stack(v, 1).cpu().numpy() for k, v in rec.items()}  # (worlds, frames, ...)
    seqs, seq_clips, seq_val, dropped = [], [], [], []
    for i, name in enumerate(names * (copies if _random(p) else 1)):
        n = int(alive_frames[i])
        if bool(run.failed[i]) or n < 2:
            dropped.append(name)
            continue
        seqs.append({k: v[i, :n] for k, v in stacked.items()})
        seq_clips.append(name)
        seq_val.append(is_validation_clip(name.removesuffix("_mirror"), collect_cfg.val_fraction))
    return seqs, seq_clips, seq_val, dropped
