"""Clips played from their first frame: the rollout that tracking evaluation (eval/track.py) and the
state-latent dataset (data/collect.py) share. Each world is reset onto a clip (one world per clip, or fewer
worlds taking the clips in turn), the chunked env is stepped with an acting function until every clip has ended,
and the caller is told, frame by frame, which worlds are still on their clip and which clip each plays; what is
recorded of a frame is the caller's.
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


def worlds_for_clips(cfg: Any, task_cfg: Any, library: str, clips: list[int], worlds: int | None = None,
                     **task_overrides: Any):  # fmt: skip
    """The training config ``cfg`` and the clip task's ``task_cfg`` set up for ``run_clips``: the given clips of
    ``library``, each from its start, on ``worlds`` worlds (default one per clip; ``task_overrides``: e.g.
    absolute actions)."""
    if worlds is not None and not 1 <= worlds <= len(clips):
        raise ValueError(f"{worlds} worlds for {len(clips)} clips: give 1 to {len(clips)}")
    task_cfg = dataclasses.replace(
        task_cfg, motion_library=library, start_at_clip_begin=True, clips=list(clips), **task_overrides
    )
    cfg.num_envs = len(clips) if worlds is None else worlds
    return cfg, task_cfg


@dataclass
class ClipRun:
    lengths: list[int]  # frames of each clip after its first, in the order of ``clip_ids``
    failed: torch.Tensor  # (clips,) bool: the episode was terminated (not timed out) before the clip ended


def run_clips(
    env: ChunkedEnv,
    clip_ids: list[int],
    act: Act,
    on_step: Callable[[ChunkOutput, torch.Tensor, torch.Tensor], None],
    start: Callable[[torch.Tensor, torch.Tensor], None] | None = None,
    label: str | None = "clips",
) -> ClipRun:
    """Play every clip of ``clip_ids`` from time 0 under ``act(obs)``. With as many worlds as clips, world i plays
    clip ``clip_ids[i]``; with fewer, each world takes the next clip as soon as its own has ended, the longest
    clips first: on the CPU, where worlds are simulated one after another, a world whose clip has ended would
    otherwise cost as much as one that tracks. A world starting a clip is reset onto it (its frame counter and
    the action layer's history too), then ``start(ids, job)`` is called (e.g. to perturb the start). After each
    step, ``on_step(step, live, job)`` sees the step, which worlds are still on their clip after it (``live``: on
    a clip before the step and not done by it; a world that ended is reset by the env, so its state is no longer
    its clip's) and ``job``, the index into ``clip_ids`` of the clip each world plays (an idle world keeps its
    last). Progress is printed every 10 s under ``label`` (None: silent)."""
    fe = env.frame_env
    task = fe.task
    if not isinstance(task, PlaysClips):
        raise ValueError(f"a clip rollout needs a task that plays clips, not {type(task).__name__}")
    n, count = fe.num_envs, len(clip_ids)
    if not 1 <= n <= count:
        raise ValueError(f"{n} worlds for {count} clips: a clip rollout needs 1 to {count} worlds")
    clips = torch.tensor(clip_ids, device=fe.device)
    lengths = (task.lib.clip_length[clips] - 1).tolist()
    order = list(range(count)) if n == count else sorted(range(count), key=lambda j: -lengths[j])
    queue = order[n:]
    job = torch.tensor(order[:n], device=fe.device)
    span = torch.tensor(lengths, device=fe.device)  # a world leaves its clip after this many frames at most
    played = torch.zeros(n, dtype=torch.long, device=fe.device)

    def begin(ids: torch.Tensor) -> None:
        task.reset_to(ids, clips[job[ids]], torch.zeros(len(ids), device=fe.device))
        fe.frame_count[ids] = 0
        env.layer.reset(ids, fe)
        played[ids] = 0
        if start is not None:
            start(ids, job)

    begin(torch.arange(n, device=fe.device))
    active = torch.ones(n, dtype=torch.bool, device=fe.device)
    failed = torch.zeros(count, dtype=torch.bool, device=fe.device)
    finished = 0
    obs = env.observations()
    t0 = last = time.monotonic()
    frame = 0
    while bool(active.any()):
        if label is not None and time.monotonic() - last > 10.0:
            last = time.monotonic()
            print(f"[{label}] frame {frame}, {finished} of {count} clips done, {int(active.sum())} of {n} worlds "
                  f"tracking, {last - t0:.0f} s", flush=True)  # fmt: skip
        step = env.step(act(obs))
        frame += 1
        played += 1
        done = step.done.bool()
        on_step(step, active & ~done, job)
        ended = active & (done | (played >= span[job]))  # the clip's last frame (a time-out) or a termination
        failed[job[ended]] = (done & ~step.time_out)[ended]
        finished += int(ended.sum())
        active &= ~ended
        obs = step.observations
        if queue and bool(ended.any()):
            ids = ended.nonzero().flatten()[: len(queue)]
            job[ids] = torch.tensor(queue[: len(ids)], device=fe.device)
            del queue[: len(ids)]
            begin(ids)
            active[ids] = True
            obs = env.observations()
    return ClipRun(lengths, failed)
