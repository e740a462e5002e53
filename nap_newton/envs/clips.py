"""One world per clip, each from its first frame: the rollout that tracking evaluation (eval/track.py) and the
state-latent dataset (data/collect.py) share. It resets every world onto its clip, steps the chunked env with an
acting function until every clip has ended, and tells the caller, frame by frame, which worlds are still on
their clip; what is recorded of a frame is the caller's.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from nap_newton.envs.base import PlaysClips
from nap_newton.envs.chunked import ChunkedEnv, ChunkOutput

Act = Callable[[dict[str, torch.Tensor]], torch.Tensor]


def one_world_per_clip(cfg: Any, task_cfg: Any, library: str, clips: list[int], **task_overrides: Any):
    """The training config ``cfg`` and the clip task's ``task_cfg`` set up for ``run_clips``: the given clips of
    ``library``, each from its start, one world each (``task_overrides``: e.g. absolute actions)."""
    task_cfg = dataclasses.replace(
        task_cfg, motion_library=library, start_at_clip_begin=True, clips=list(clips), **task_overrides
    )
    cfg.num_envs = len(clips)
    return cfg, task_cfg


@dataclass
class ClipRun:
    lengths: list[int]  # frames of each world's clip after its first
    failed: torch.Tensor  # (n,) bool: the episode was terminated (not timed out) before the clip ended


def run_clips(
    env: ChunkedEnv,
    clip_ids: list[int],
    act: Act,
    on_step: Callable[[ChunkOutput, torch.Tensor], None],
    start: Callable[[torch.Tensor], None] | None = None,
    label: str | None = "clips",
) -> ClipRun:
    """Reset world i onto clip ``clip_ids[i]`` at time 0 (frame counters and the action layer's history too), call
    ``start(ids)`` (e.g. to perturb the start), then step ``env`` with ``act(obs)`` until every clip has ended.
    After each step, ``on_step(step, live)`` sees the step and which worlds are still on their clip after it
    (``live``: active before the step and not done by it; a world that ended is reset by the env, so its state
    is no longer its clip's). Progress is printed every 10 s under ``label`` (None: silent)."""
    fe = env.frame_env
    task = fe.task
    if not isinstance(task, PlaysClips):
        raise ValueError(f"a clip rollout needs a task that plays clips, not {type(task).__name__}")
    n = fe.num_envs
    if n != len(clip_ids):
        raise ValueError(f"one world per clip: {n} worlds for {len(clip_ids)} clips")
    ids = torch.arange(n, device=fe.device)
    clips = torch.tensor(clip_ids, device=fe.device)
    task.reset_to(ids, clips, torch.zeros(n, device=fe.device))
    fe.frame_count.zero_()
    env.layer.reset(ids, fe)
    if start is not None:
        start(ids)
    lengths = (task.lib.clip_length[clips] - 1).tolist()
    active = torch.ones(n, dtype=torch.bool, device=fe.device)
    failed = torch.zeros(n, dtype=torch.bool, device=fe.device)
    obs = env.observations()
    t0 = last = time.monotonic()
    for frame in range(max(lengths)):
        if label is not None and time.monotonic() - last > 10.0:
            last = time.monotonic()
            print(f"[{label}] frame {frame}/{max(lengths)}, {int(active.sum())} of {n} clips still tracking, "
                  f"{last - t0:.0f} s", flush=True)  # fmt: skip
        step = env.step(act(obs))
        done = step.done.bool()
        on_step(step, active & ~done)
        ended = active & done
        failed |= ended & ~step.time_out
        active &= ~ended
        obs = step.observations
        if not bool(active.any()):
            break
    return ClipRun(lengths, failed)
