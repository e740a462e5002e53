"""Collect the state-latent dataset (stage 4): the distilled latent model tracks every usable clip of a motion
library in the simulator, one world per clip from its first frame, and every frame's latent z_t (the encoder
mean) and the state after it s_{t+1} are recorded. Extra passes add small action noise or start perturbed, so the
prior also sees how motion gets back on track. Sequences that fail (fall, lose the reference) are dropped,
counted and listed; the rest are written as one shard per pass (prior/dataset.py)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

from nap_newton.compose import make_env
from nap_newton.config import ranged
from nap_newton.motion.library import MotionLibrary
from nap_newton.motion.quality import usable_clips
from nap_newton.prior.dataset import save_shard
from nap_newton.prior.latent import PROPRIO_DIM, load_latent_model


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


def is_validation_clip(name: str, fraction: float) -> bool:
    """A clip's split from its name alone (stable across machines and runs): SHA-1 bucket below ``fraction``."""
    return int(hashlib.sha1(name.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF < fraction


def collect(
    latent_ckpt: Path,
    library: str,
    out: Path,
    cfg,
    task_cfg,
    collect_cfg: CollectCfg,
    device: str = "cpu",
    progress: bool = True,
) -> dict:
    """Run every pass of ``collect_cfg`` over the usable clips of ``library``; returns the summary it writes to
    ``out/summary.json``. ``cfg``/``task_cfg``: the distillation config (absolute actions, the tracking task)."""
    lib = MotionLibrary(library)
    clips, flagged = usable_clips(lib, task_cfg.exclude_flags)
    names = [Path(lib.sources[c]).stem + ("_mirror" if lib.mirrored[c] else "") for c in clips]
    model = load_latent_model(latent_ckpt, device)
    cfg.num_envs = len(clips)
    tcfg = dataclasses.replace(
        task_cfg, motion_library=str(library), start_at_clip_begin=True, clips=clips, residual_actions=False
    )
    env = make_env("distill", cfg, tcfg, device)
    fe, task = env.frame_env, env.frame_env.task
    ids = torch.arange(len(clips), device=fe.device)
    lengths = (task.lib.clip_length[torch.tensor(clips, device=fe.device)] - 1).tolist()
    summary: dict = {
        "latent": str(latent_ckpt),
        "library": str(library),
        "left_out": {Path(lib.sources[c]).stem: why for c, why in flagged.items()},
        "passes": {},
    }
    t0 = time.monotonic()
    for p in collect_cfg.passes:
        gen = torch.Generator(device=fe.device).manual_seed(p.seed)
        task.reset_to(ids, torch.tensor(clips, device=fe.device), torch.zeros(len(clips), device=fe.device))
        fe.frame_count.zero_()
        env.layer.reset(ids, fe)
        s = fe.scene
        if p.perturb:
            dof = s.dof_pos + torch.randn(s.dof_pos.shape, generator=gen, device=fe.device) * 0.1
            kick = (torch.rand(len(clips), 3, generator=gen, device=fe.device) * 2 - 1) * 0.5
            kick[:, 2] = 0
            s.reset(ids, s.root_pos.clone(), s.root_rot.clone(), dof, root_lin_vel=s.root_lin_vel + kick,
                    root_ang_vel=s.root_ang_vel.clone(), dof_vel=s.dof_vel.clone())  # fmt: skip
        rec: dict[str, list[torch.Tensor]] = {k: [] for k in ("z", "root_pos", "root_rot", "root_lin_vel",
                                                              "root_ang_vel", "dof_pos", "dof_vel")}  # fmt: skip
        active = torch.ones(len(clips), dtype=torch.bool, device=fe.device)
        failed = torch.zeros_like(active)
        alive_frames = torch.zeros(len(clips), dtype=torch.long, device=fe.device)
        obs = env.observations()
        last = time.monotonic()
        with torch.no_grad():
            for frame in range(max(lengths)):
                x = obs["policy"]
                z, _ = model.encode(x[:, :PROPRIO_DIM], x[:, PROPRIO_DIM:])
                action = model.decode(x[:, :PROPRIO_DIM], z)
                if p.action_noise > 0:
                    action = action + torch.randn(action.shape, generator=gen, device=fe.device) * p.action_noise
                step = env.step(action)
                # the state after the step, before an auto-reset overwrote it, is what the task judged: for worlds
                # that ended, their sequence stops at the previous frame (a failed one is dropped anyway)
                done = step.done
                failed |= active & done & ~step.time_out
                keep = active & ~done
                state = {"z": z, "root_pos": s.root_pos, "root_rot": s.root_rot, "root_lin_vel": s.root_lin_vel,
                         "root_ang_vel": s.root_ang_vel, "dof_pos": s.dof_pos, "dof_vel": s.dof_vel}  # fmt: skip
                for k, v in state.items():
                    rec[k].append(v.clone())
                alive_frames += keep.long()
                active &= ~done
                obs = step.observations
                if progress and time.monotonic() - last > 10:
                    last = time.monotonic()
                    print(f"[collect] {p.name}: frame {frame}/{max(lengths)}, {int(active.sum())} of {len(clips)} "
                          f"clips still tracking, {last - t0:.0f} s", flush=True)  # fmt: skip
                if not bool(active.any()):
                    break
        stacked = {k: torch.stack(v, 1).cpu().numpy() for k, v in rec.items()}  # (worlds, frames, ...)
        seqs, seq_clips, seq_val, dropped = [], [], [], []
        for i, name in enumerate(names):
            n = int(alive_frames[i])
            if bool(failed[i]) or n < 2:
                dropped.append(name)
                continue
            seqs.append({k: v[i, :n] for k, v in stacked.items()})
            seq_clips.append(name)
            seq_val.append(is_validation_clip(name.removesuffix("_mirror"), collect_cfg.val_fraction))
        save_shard(out / f"{p.name}.npz", seqs, seq_clips, seq_val)
        frames = sum(len(q["z"]) for q in seqs)
        summary["passes"][p.name] = {
            "action_noise": p.action_noise,
            "perturbed": p.perturb,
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
