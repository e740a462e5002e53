"""Small 1-D helpers the motion clean-up shares: runs of a boolean mask, windowed minimum and maximum, and
edge-padded Gaussian smoothing (numpy, per clip)."""

from __future__ import annotations

import numpy as np


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of every run of True (end exclusive), in order."""
    m = np.concatenate(([False], np.asarray(mask, bool), [False]))
    edges = np.flatnonzero(m[1:] != m[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, end) of the first longest run of True; (0, 0) if there is none."""
    return max(runs(mask), key=lambda r: r[1] - r[0], default=(0, 0))


def window_min(x: np.ndarray, half: int) -> np.ndarray:
    """Minimum over [t - half, t + half] (edges repeat)."""
    pad = np.pad(x, half, mode="edge")
    return np.array([pad[i : i + 2 * half + 1].min() for i in range(len(x))])


def window_max(x: np.ndarray, half: int) -> np.ndarray:
    """Maximum over [t - half, t + half] (edges repeat)."""
    return -window_min(-np.asarray(x), half)


def gaussian_smooth(x: np.ndarray, sigma: float, radius: int | None = None) -> np.ndarray:
    """Gaussian of ``sigma`` frames over [-radius, radius] (default 3 sigma), edges repeated."""
    r = max(int(3 * sigma), 1) if radius is None else radius
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return np.convolve(np.pad(x, r, mode="edge"), k / k.sum(), mode="valid")
