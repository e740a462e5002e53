"""Run a policy for a fixed number of whole episodes and summarise them (success = reached the time limit)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import torch
from tensordict import TensorDict

from nap_newton.rl.vecenv import RslRlVecEnv


@torch.inference_mode()
def run_episodes(
    env: RslRlVecEnv, policy: Callable[[TensorDict], torch.Tensor], episodes: int, progress: bool = True
) -> dict:
    """Each world contributes its first ``ceil(episodes / num_envs)`` episodes, so short (failed) episodes are
    not over-represented; exactly ``episodes`` are kept, in world order."""
    n = env.num_envs
    quota = math.ceil(episodes / n)
    counts = torch.zeros(n, dtype=torch.long, device=env.device)
    ret = torch.zeros(n, device=env.device)
    steps = torch.zeros(n, dtype=torch.long, device=env.device)
    records: list[tuple[int, int, float, float, bool]] = []  # (world, index, length_s, return, success)
    obs = env.get_observations()
    frame_dt = env.env.env.frame_dt
    t0, last = time.monotonic(), 0.0
    while bool((counts < quota).any()):
        obs, rew, done, extras = env.step(policy(obs))
        ret += rew
        steps += 1
        ids = done.nonzero(as_tuple=False).squeeze(-1)
        if ids.numel():
            frames = (steps[ids] * env.env.chunk).tolist()  # chunk frames per step (upper bound at a fall)
            for j, i in enumerate(ids.tolist()):
                if counts[i] < quota:
                    ok = bool(extras["time_outs"][i])
                    records.append((i, int(counts[i]), frames[j] * frame_dt, float(ret[i]), ok))
            counts[ids] += 1
            ret[ids] = 0.0
            steps[ids] = 0
        if progress and time.monotonic() - last > 10.0:
            last = time.monotonic()
            print(f"[eval] {int(counts.clamp(max=quota).sum())}/{n * quota} episodes, {last - t0:.0f} s", flush=True)
    records.sort(key=lambda r: (r[1], r[0]))
    kept = records[:episodes]
    success = sum(r[4] for r in kept)
    return {
        "episodes": len(kept),
        "success_rate": success / len(kept),
        "mean_length_s": sum(r[2] for r in kept) / len(kept),
        "mean_return": sum(r[3] for r in kept) / len(kept),
        "wall_s": time.monotonic() - t0,
    }
