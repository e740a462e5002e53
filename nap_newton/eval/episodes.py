"""The generic evaluation loop: run a policy for a fixed number of whole episodes of any task and report the
task's success rule, episode length, return, the task's own metrics and jerk as one JSON-ready dict.

Jerk is the metric of docs/method.md section 8: per episode, the world positions of the 24 bodies at the
frame rate, third forward difference times fps^3, L2 per body and frame, mean over bodies and frames; the mean
over episodes leaves out failed (fallen) episodes, as the paper does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import torch

from nap_newton.envs.base import FrameEnv
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.timing import sync

Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]


def jerk(body_pos: np.ndarray, fps: float) -> float:
    """Mean jerk of (T, 24, 3) body positions: ||third forward difference|| * fps^3 over bodies and frames."""
    if len(body_pos) < 4:
        return float("nan")
    d3 = body_pos[3:] - 3 * body_pos[2:-1] + 3 * body_pos[1:-2] - body_pos[:-3]
    return float(np.linalg.norm(d3, axis=-1).mean() * fps**3)


class JerkMeter:
    """Per-world running jerk of the current episode, fed after every frame a world lives through (the same
    number ``jerk`` gives on that episode's recorded body positions, without recording them)."""

    def __init__(self, frame_env: FrameEnv) -> None:
        n, dev = frame_env.num_envs, frame_env.device
        self.fps = 1.0 / frame_env.frame_dt
        self.hist = torch.zeros(3, n, *frame_env.scene.body_pos.shape[1:], device=dev)  # p_{t-1}, p_{t-2}, p_{t-3}
        self.count = torch.zeros(n, dtype=torch.long, device=dev)  # frames seen, the reset state included
        self.total = torch.zeros(n, dtype=torch.float64, device=dev)
        self.terms = torch.zeros(n, dtype=torch.long, device=dev)
        self.start(torch.arange(n, device=dev), frame_env)

    def start(self, env_ids: torch.Tensor, frame_env: FrameEnv) -> None:
        """Episodes begin in ``env_ids`` at the current (reset) state."""
        self.hist[:, env_ids] = 0.0
        self.hist[0, env_ids] = frame_env.scene.body_pos[env_ids]
        self.count[env_ids] = 1
        self.total[env_ids] = 0.0
        self.terms[env_ids] = 0

    def observe(self, frame_env: FrameEnv, alive: torch.Tensor) -> None:
        p = frame_env.scene.body_pos
        d3 = p - 3 * self.hist[0] + 3 * self.hist[1] - self.hist[2]
        use = alive & (self.count >= 3)
        self.total += torch.where(use, d3.norm(dim=-1).mean(-1).double(), 0.0)
        self.terms += use.long()
        shifted = torch.stack((p, self.hist[0], self.hist[1]))
        self.hist = torch.where(alive[None, :, None, None], shifted, self.hist)
        self.count += alive.long()

    def take(self, env_ids: torch.Tensor) -> torch.Tensor:
        """The finished episodes' jerk (m/s^3; NaN under 4 frames)."""
        t = self.terms[env_ids]
        return torch.where(t > 0, self.total[env_ids] / t.clamp_min(1) * self.fps**3, float("nan"))


class FallMeter:
    """Per world, whether the current episode met the reference's fall rule (smpl_humanoid.md: the pelvis below
    the fall height or a non-foot body on the ground) at any frame, whatever the task ends episodes on. The NaP
    tasks end them on the pelvis height alone (the paper), which a character lying propped on its limbs passes
    for seconds (the pelvis at 0.16 m, legs up); the count beside ``failed`` says how often."""

    def __init__(self, frame_env: FrameEnv) -> None:
        self.fell = torch.zeros(frame_env.num_envs, dtype=torch.bool, device=frame_env.device)

    def start(self, env_ids: torch.Tensor) -> None:
        self.fell[env_ids] = False

    def observe(self, frame_env: FrameEnv, alive: torch.Tensor) -> None:
        self.fell |= alive & frame_env.reference_fallen()

    def take(self, env_ids: torch.Tensor) -> torch.Tensor:
        return self.fell[env_ids].clone()


class TileMeter:
    """Per world, the share of the current episode's frames with the pelvis on the tile the episode is credited
    to (its start tile: a far goal 5 m out leaves an 8 m tile). Terrain only: flat ground has no tiles."""

    def __init__(self, frame_env: FrameEnv) -> None:
        n, dev = frame_env.num_envs, frame_env.device
        self.frames = torch.zeros(n, dtype=torch.long, device=dev)
        self.on_tile = torch.zeros(n, dtype=torch.long, device=dev)

    def start(self, env_ids: torch.Tensor) -> None:
        self.frames[env_ids] = 0
        self.on_tile[env_ids] = 0

    def observe(self, frame_env: FrameEnv, alive: torch.Tensor) -> None:
        on = alive & frame_env.curriculum.on_own_tile(frame_env.scene.root_pos[:, :2])
        self.frames += alive.long()
        self.on_tile += on.long()

    def take(self, env_ids: torch.Tensor) -> torch.Tensor:
        return self.on_tile[env_ids].double() / self.frames[env_ids].clamp_min(1).double()


@torch.inference_mode()
def run_episodes(env: ChunkedEnv, policy: Policy, episodes: int, progress: bool = True) -> dict:
    """Each world contributes its first ``ceil(episodes / num_envs)`` episodes, so short (failed) episodes are
    not over-represented; exactly ``episodes`` are kept, in world order. Success is the task's own rule."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    fe = env.frame_env
    n = env.num_envs
    quota = math.ceil(episodes / n)
    counts = [0] * n
    meter, falls = JerkMeter(fe), FallMeter(fe)
    records: list[dict] = []
    obs = env.observations()
    t0, last = time.monotonic(), time.monotonic()
    steps = 0
    # every world plays its quota one episode after another, none longer than the env's limit: a bound on the loop
    bound = math.ceil(quota * fe.max_episode_frames / env.chunk)
    kept = "" if n * quota == episodes else f" ({n} worlds play {quota} each; {episodes} are kept, in world order)"
    tiles = None if fe.curriculum is None else TileMeter(fe)
    observers = [meter.observe, falls.observe, *([] if tiles is None else [tiles.observe])]
    env.frame_observers += observers
    fe.take_overflow_count()  # count this evaluation's frames only
    try:
        while min(counts) < quota:
            out = env.step(policy(obs))
            steps += 1
            obs = out.observations
            ends = out.episodes
            if ends is not None:
                jerks, fell = meter.take(ends.env_ids).tolist(), falls.take(ends.env_ids).tolist()
                meter.start(ends.env_ids, fe)
                falls.start(ends.env_ids)
                rows = zip(
                    ends.env_ids.tolist(),
                    ends.success.tolist(),
                    ends.failed.tolist(),
                    ends.diverged.tolist(),
                    ends.frames.tolist(),
                    ends.returns.tolist(),
                    jerks,
                    fell,
                    strict=True,
                )
                metrics = {k: v.tolist() for k, v in ends.metrics.items()}
                if ends.terrain is not None:  # the tile each episode started on, for the per-terrain breakdown
                    types = fe.terrain.column_types
                    metrics["terrain_level"] = ends.terrain[0].tolist()
                    metrics["terrain_type"] = [types[c] for c in ends.terrain[1].tolist()]
                    metrics["on_start_tile"] = tiles.take(ends.env_ids).tolist()
                    tiles.start(ends.env_ids)
                for j, (i, ok, failed, diverged, frames, ret, jk, down) in enumerate(rows):
                    if counts[i] < quota:
                        records.append(
                            {
                                "world": i,
                                "index": counts[i],
                                "success": bool(ok),
                                "failed": bool(failed),
                                "diverged": bool(diverged),
                                "length_s": frames * fe.frame_dt,
                                "return": ret,
                                "jerk": jk,
                                "fell_reference": bool(down),
                                **{k: v[j] for k, v in metrics.items()},
                            }
                        )
                    counts[i] += 1
            if progress and time.monotonic() - last > 10.0:
                last = time.monotonic()
                done = sum(min(c, quota) for c in counts)
                more = (last - t0) / steps * max(bound - steps, 0)
                print(f"[eval] {done}/{n * quota} episodes{kept}, {last - t0:.0f} s, {steps} of at most {bound} steps "
                      f"(at most ~{more:.0f} s more)", flush=True)  # fmt: skip
    finally:
        for observe in observers:
            env.frame_observers.remove(observe)
    return {**summarise_episodes(records, episodes, time.monotonic() - t0), **_overflows(fe, progress)}


def _overflows(fe: FrameEnv, say: bool) -> dict:
    """The evaluation's frames in which the solver overflowed (the worlds that lost contacts ended their episodes as
    diverged) or stopped at an iteration limit (those went on), said when there were any."""
    o = fe.take_overflow_count()
    if o.any and say:
        print(f"[eval] {fe.overflow_message(o)}", flush=True)
    return {"contact_overflow_frames": o.frames_over, "overflow_world_frames": o.world_frames,
            "overflow_kinds": o.kinds, "unconverged_frames": o.unconverged_frames,
            "unconverged_world_frames": o.unconverged_world_frames}  # fmt: skip


def summarise_episodes(records: list[dict], episodes: int, wall_s: float) -> dict:
    """The kept episodes' means; jerk over the episodes that did not fail."""
    records.sort(key=lambda r: (r["index"], r["world"]))
    kept = records[:episodes]
    fixed = {"world", "index", "success", "failed", "diverged", "length_s", "return", "jerk", "fell_reference"}
    terrain = {"terrain_level", "terrain_type"}
    metric_keys = sorted({k for r in kept for k in r} - fixed - terrain)

    def mean(vals: list[float]) -> float:
        vals = [v for v in vals if not math.isnan(v)]
        return float(np.mean(vals)) if vals else float("nan")

    out = {
        "episodes": len(kept),
        "success_rate": sum(r["success"] for r in kept) / len(kept),
        "mean_length_s": mean([r["length_s"] for r in kept]),
        "mean_return": mean([r["return"] for r in kept]),
        "failed": sum(r["failed"] for r in kept),
        "diverged": sum(r["diverged"] for r in kept),
        # the reference's fall rule at any frame (FallMeter), and success without such a fall: for velocity
        # control (success = no fall) the stricter reading of "no fall"
        "fell_reference": sum(r["fell_reference"] for r in kept),
        "success_rate_no_reference_fall": sum(r["success"] and not r["fell_reference"] for r in kept) / len(kept),
        "jerk": mean([r["jerk"] for r in kept if not r["failed"]]),
        "metrics": {k: mean([r[k] for r in kept if k in r]) for k in metric_keys},
        "wall_s": wall_s,
    }
    if any("terrain_type" in r for r in kept):  # success by start tile's type and level, and how much of the
        # episodes was played on that tile: {type: {level: [successes, episodes, sum of on-tile shares]}}
        table: dict[str, dict[str, list]] = {}
        for r in kept:
            cell = table.setdefault(r["terrain_type"], {}).setdefault(str(r["terrain_level"]), [0, 0, 0.0])
            cell[0] += int(r["success"])
            cell[1] += 1
            cell[2] += r["on_start_tile"]
        out["success_by_terrain"] = {
            t: {lv: {"success_rate": ok / n, "episodes": n, "on_start_tile": share / n}
                for lv, (ok, n, share) in sorted(levels.items())}
            for t, levels in sorted(table.items())
        }  # fmt: skip
    return out


@torch.inference_mode()
def loop_frames_per_s(env: ChunkedEnv, policy, chunks: int = 10) -> float:
    """Simulated frames per wall-clock second of the whole loop (policy, prior, decoder, physics) over
    ``chunks`` MDP steps of all worlds, after two warm-up steps; frames of every world count."""
    obs = env.observations()
    for _ in range(2):
        obs = env.step(policy(obs)).observations
    sync(env.device)
    t0 = time.perf_counter()
    for _ in range(chunks):
        obs = env.step(policy(obs)).observations
    sync(env.device)
    return env.num_envs * env.chunk * chunks / (time.perf_counter() - t0)
