"""Wall-clock timing of device work, shared by the evaluations and the benchmarks: CUDA runs asynchronously,
so a timer that does not wait for the queue measures the launch, not the work. Torch only (no Warp), so the
inference benchmark runs where only torch is installed."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch


def sync(device: torch.device | str) -> None:
    """Wait for the device's queued work (CUDA), so wall-clock timings measure the work itself."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def median_ms(fn: Callable[[], object], device: torch.device | str, repeats: int, warmup: int = 2) -> float:
    """Median wall time (ms) of ``fn()`` over ``repeats`` calls after ``warmup`` untimed ones (kernel caches,
    allocator, lazy initialisation), the device synchronised around each call. Medians, since CPU timings here
    are noisy."""
    if repeats < 1:
        raise ValueError(f"median_ms: repeats must be >= 1, got {repeats}")
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        sync(device)
        t0 = time.perf_counter()
        fn()
        sync(device)
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times)
