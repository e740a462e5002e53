"""Tracking evaluation: every clip once from its start, one world per clip, deterministic policy.

Per clip: success (no termination over the whole clip), MPJPE in mm (global, and root-relative), jerk
(m/s^3, the metric of docs/method.md section 8: third difference of the 24 body positions at 30 fps,
L2 per body and frame, mean; failed clips excluded from the mean as the paper does), frames tracked, and the
largest mean body error the task judged on the clip, the frame that ended it included (m).

A clip fails where the task terminates it: ``compose.evaluate_tracking`` sets the task's ``max_error`` to
``nap_newton.eval.EVAL_FAIL_ERROR_M`` (0.5 m, PHC's and UHC's evaluation), not the training's tighter 0.25 m: the
tracker targets (success >= 0.95) are PHC's figures on that measure. The rollout is deterministic, so a clip's
run up to its first frame past 0.25 m is the same under either threshold, and the success at the training
threshold follows from the largest error of the same run (``success_rate_training_error``): one evaluation
gives both.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import torch

from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.envs.clips import run_clips
from nap_newton.eval.episodes import Policy, jerk


@torch.inference_mode()
def evaluate_clips(
    env: ChunkedEnv, policy: Policy, clip_ids: list[int], record: str | Path | None = None
) -> list[dict]:
    """Run each clip in ``clip_ids`` from its start on ``env``'s worlds (one per clip, or fewer taking the clips
    in turn: envs/clips.py ``run_clips``). With ``record``, every clip's simulated and reference body transforms
    are saved there as trajectory files (``<index>_<clip>[_mirror]_sim.npz`` and ``..._ref.npz``) for
    side-by-side rendering."""
    fe = env.frame_env
    task = fe.task
    n, count = fe.num_envs, len(clip_ids)
    err_g: list[list[float]] = [[] for _ in range(count)]
    err_r: list[list[float]] = [[] for _ in range(count)]
    poses: list[list[np.ndarray]] = [[] for _ in range(count)]
    rots: list[list[np.ndarray]] = [[] for _ in range(count)]
    refs: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in range(count)]
    worst = torch.zeros(count, device=fe.device)  # the largest error the task judged while a world was on the clip
    on_clip = torch.zeros(n, dtype=torch.bool, device=fe.device)
    playing = torch.zeros(n, dtype=torch.long, device=fe.device)  # the clip (index into clip_ids) of each world

    def judge(frame_env, alive: torch.Tensor) -> None:
        # every frame as judged, the one that ended the clip too (its state is gone once the step auto-resets)
        m = on_clip & alive
        j = playing[m]
        worst[j] = torch.maximum(worst[j], task.error[m])

    def begin(ids: torch.Tensor, job: torch.Tensor) -> None:
        on_clip[ids] = True
        playing.copy_(job)

    def measure(step, live: torch.Tensor, job: torch.Tensor) -> None:
        # the state a frame was judged on is gone after an auto-reset: only worlds still on their clip count
        s = fe.scene
        r = task.reference()
        gpos, rpos = s.body_pos, r.body_pos
        eg = (gpos - rpos).norm(dim=-1).mean(-1)
        er = ((gpos - gpos[:, :1]) - (rpos - rpos[:, :1])).norm(dim=-1).mean(-1)
        for i, j in zip(live.nonzero().flatten().tolist(), job[live].tolist(), strict=True):
            err_g[j].append(float(eg[i]))
            err_r[j].append(float(er[i]))
            poses[j].append(gpos[i].cpu().numpy().copy())
            if record is not None:
                rots[j].append(s.body_rot[i].cpu().numpy().copy())
                refs[j].append((r.body_pos[i].cpu().numpy().copy(), r.body_rot[i].cpu().numpy().copy()))
        on_clip.copy_(live)

    env.frame_observers.append(judge)
    try:
        run = run_clips(env, clip_ids, policy, measure, start=begin, label="eval")
    finally:
        env.frame_observers.remove(judge)
    lengths, failed = run.lengths, run.failed
    if record is not None:
        _save_trajectories(Path(record), task.lib, clip_ids, poses, rots, refs, 1.0 / fe.frame_dt)
    rows = []
    for i, c in enumerate(clip_ids):
        p = np.stack(poses[i]) if poses[i] else np.zeros((0, 24, 3))
        rows.append(
            {
                "clip": c,
                "source": task.lib.sources[c],
                "category": task.lib.categories[c],
                "frames": lengths[i],
                "tracked_frames": len(err_g[i]),
                "success": not bool(failed[i]) and len(err_g[i]) >= lengths[i] - 1,
                "mpjpe_mm": 1000 * float(np.mean(err_g[i])) if err_g[i] else float("nan"),
                "mpjpe_root_rel_mm": 1000 * float(np.mean(err_r[i])) if err_r[i] else float("nan"),
                "max_error_m": float(worst[i]),
                "jerk": jerk(p, 1.0 / fe.frame_dt),
            }
        )
    return rows


def _save_trajectories(folder: Path, lib, clip_ids: list[int], poses: list, rots: list, refs: list, fps: float) -> None:
    """Each played clip's simulated and reference body transforms as trajectory files for side-by-side renders."""
    from nap_newton.render.trajectory import Trajectory

    for i, c in enumerate(clip_ids):
        if poses[i]:
            name = f"{c:03d}_{Path(lib.sources[c]).stem}{'_mirror' if lib.mirrored[c] else ''}"
            Trajectory(np.stack(poses[i]), np.stack(rots[i]), fps, label=f"{name} sim").save(folder / f"{name}_sim.npz")
            ref_pos, ref_rot = np.stack([p for p, _ in refs[i]]), np.stack([q for _, q in refs[i]])
            Trajectory(ref_pos, ref_rot, fps, label=f"{name} reference").save(folder / f"{name}_ref.npz")


def summarise(rows: list[dict], training_error_m: float | None = None) -> dict:
    """Success rate, MPJPE over every clip (each clip's mean over the frames it tracked) and over the successful
    ones (PHC prints both), jerk of the successful ones; with ``training_error_m``, the success rate had the clips
    failed at that tighter error (see the module's docstring)."""
    ok = [r for r in rows if r["success"]]

    def mean(key: str, rs: list[dict]) -> float:
        vals = [r[key] for r in rs if not math.isnan(r[key])]
        return float(np.mean(vals)) if vals else float("nan")

    out = {
        "clips": len(rows),
        "success_rate": len(ok) / max(len(rows), 1),
        "mpjpe_mm": mean("mpjpe_mm", rows),
        "mpjpe_success_only_mm": mean("mpjpe_mm", ok),
        "mpjpe_root_rel_mm": mean("mpjpe_root_rel_mm", rows),
        "jerk_success_only": mean("jerk", ok),
        "failed": [Path(r["source"]).stem for r in rows if not r["success"]],
    }
    if training_error_m is not None:
        strict = [r for r in ok if r["max_error_m"] <= training_error_m]
        out["success_rate_training_error"] = len(strict) / max(len(rows), 1)
    return out


def summarise_by_category(
    rows: list[dict], categories: list[str] | None, training_error_m: float | None = None
) -> dict:
    """``summarise`` of every clip, then of each motion category (``by_category``), and, when the tracker trained on
    ``categories`` only, of that ``subset`` and of the ``rest`` apart: a subset's target is judged on the subset,
    and the rest says how far the skill carries beyond it."""
    out = summarise(rows, training_error_m)
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["category"], []).append(r)
    brief = {c: summarise(rs, training_error_m) for c, rs in sorted(groups.items())}
    out["by_category"] = {c: {k: v for k, v in b.items() if k != "failed"} for c, b in brief.items()}
    if categories is not None:
        wanted = set(categories)
        inside = summarise([r for r in rows if r["category"] in wanted], training_error_m)
        out["subset"] = {"categories": list(categories), **inside}
        out["rest"] = summarise([r for r in rows if r["category"] not in wanted], training_error_m)
    return out


def perturbed(policy: Policy, std: float, seed: int) -> Policy:
    """``policy`` with seeded Gaussian noise of ``std`` (action units) added to every action. A clip whose error
    comes near the failure limit passes or fails by float-level differences (docs/chain.md), so the same tracker
    played again under noise far below its training noise says how much of a success rate is that chance."""
    gen: list[torch.Generator] = []

    def act(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        a = policy(obs)
        if not gen:  # on the device the actions come from
            gen.append(torch.Generator(device=a.device).manual_seed(seed))
        return a + std * torch.randn(a.shape, generator=gen[0], device=a.device, dtype=a.dtype)

    return act


def summarise_repeats(runs: list[list[dict]], categories: list[str] | None, action_noise: float) -> dict:
    """The spread of ``runs`` (per-clip rows of the same clips: the plain run first, then perturbed ones):
    success rate and MPJPE per run (and of the ``categories`` subset: ``subset_...``), their min / median / max,
    and the clips whose outcome differs between runs (``successes``: of how many runs each clip passed)."""
    if any([r["clip"] for r in rows] != [r["clip"] for r in runs[0]] for rows in runs):
        raise ValueError("repeated runs must play the same clips in the same order")
    stems = [Path(r["source"]).stem for r in runs[0]]
    uses = Counter(stems)  # a mirrored clip shares its source's name: such names carry the clip's index
    names = [s if uses[s] == 1 else f"{s} (clip {r['clip']})" for s, r in zip(stems, runs[0], strict=True)]

    def spread(values: list[float]) -> dict:
        return {"runs": values, "min": float(np.min(values)), "median": float(np.median(values)),
                "max": float(np.max(values))}  # fmt: skip

    whole = [summarise(rows) for rows in runs]
    out = {"runs": len(runs), "action_noise": action_noise,
           "success_rate": spread([s["success_rate"] for s in whole]),
           "mpjpe_mm": spread([s["mpjpe_mm"] for s in whole])}  # fmt: skip
    if categories is not None:
        wanted = set(categories)
        inside = [summarise([r for r in rows if r["category"] in wanted]) for rows in runs]
        out["subset_success_rate"] = spread([s["success_rate"] for s in inside])
        out["subset_mpjpe_mm"] = spread([s["mpjpe_mm"] for s in inside])
    wins = [sum(bool(rows[i]["success"]) for rows in runs) for i in range(len(names))]
    out["successes"] = dict(zip(names, wins, strict=True))
    out["changing"] = [n for n, w in zip(names, wins, strict=True) if 0 < w < len(runs)]
    return out
