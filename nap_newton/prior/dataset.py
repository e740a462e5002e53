"""The state-latent dataset on disk and its training windows (pure torch and numpy; the collector that writes it
runs the simulator and lives in nap_newton/data/).

A dataset folder holds one shard per collection pass (``<pass>.npz``: frames of kept sequences back to back,
with per-sequence start, length, clip and split) and ``summary.json``. A sequence of T tokens stores z_0..z_{T-1}
and the states after them, s_1..s_T, in the world frame; windows of W tokens with a stride are cut from it and
canonicalised to their first token (``prior.tokens``) when a batch is drawn, on any device.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from nap_newton.paths import atomic_write
from nap_newton.prior.tokens import FRAME_FIELDS, TOKEN_DIM, TokenStats, record_tokens

FIELDS = tuple(FRAME_FIELDS)
SEQ_FIELDS = ("seq_start", "seq_len", "seq_clip", "seq_val")


def save_shard(path: Path, sequences: list[dict[str, np.ndarray]], clips: list[str], val: list[bool]) -> None:
    """Sequences (each a dict of FIELDS arrays with a common first dimension) back to back in one npz."""
    lens = np.array([len(s["z"]) for s in sequences], dtype=np.int64)
    data = (
        {f: np.concatenate([s[f] for s in sequences]).astype(np.float32) for f in FIELDS}
        if sequences
        else {f: np.zeros((0, 1), np.float32) for f in FIELDS}
    )
    data.update(
        seq_start=np.concatenate(([0], np.cumsum(lens)[:-1])).astype(np.int64) if len(lens) else lens,
        seq_len=lens,
        seq_clip=np.array(clips),
        seq_val=np.array(val, dtype=bool),
    )
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: np.savez appends no ".npz" to it
            np.savez(f, **data)

    atomic_write(path, write)


@dataclass
class Windows:
    """Window start indices (into the concatenated frames) of one split."""

    starts: torch.Tensor  # (n,) long


class LatentDataset:
    """All shards of a dataset folder on one device, with the train and validation windows."""

    def __init__(self, folder: str | Path, window: int = 32, stride: int = 10, device: str = "cpu") -> None:
        folder = Path(folder)
        shards = sorted(folder.glob("*.npz"))
        if not shards:
            raise FileNotFoundError(f"no dataset shards (*.npz) in {folder}")
        if window < 2 or stride < 1:
            raise ValueError(f"window must be >= 2 and stride >= 1, got {window} and {stride}")
        parts: dict[str, list[np.ndarray]] = {f: [] for f in FIELDS}
        train, val, offset = [], [], 0
        self.sequences = 0
        for shard in shards:
            with np.load(shard) as z:
                missing = [f for f in (*FIELDS, *SEQ_FIELDS) if f not in z.files]
                if missing:
                    raise ValueError(f"{shard}: not a latent dataset shard (missing {', '.join(missing)})")
                n = len(z["z"]) if z["z"].ndim == 2 and z["z"].shape[1] == 32 else 0
                for f in FIELDS:
                    if n:
                        parts[f].append(z[f])
                for s, ln, is_val in zip(z["seq_start"], z["seq_len"], z["seq_val"], strict=True):
                    starts = offset + s + np.arange(0, max(ln - window, -1) + 1, stride)
                    (val if is_val else train).append(starts[starts + window <= offset + s + ln])
                    self.sequences += 1
                offset += n
        if offset == 0:
            raise ValueError(f"{folder}: the shards hold no frames")
        self.frames = {f: torch.from_numpy(np.concatenate(parts[f])).to(device) for f in FIELDS}
        self.window, self.stride, self.device = window, stride, device
        self.num_frames = offset
        cat = lambda xs: torch.from_numpy(np.concatenate(xs) if xs else np.zeros(0, np.int64)).long().to(device)  # noqa: E731
        self.train, self.val = Windows(cat(train)), Windows(cat(val))
        if len(self.train.starts) == 0:
            raise ValueError(f"{folder}: no training window of {window} tokens (sequences too short?)")

    def raw(self, starts: torch.Tensor) -> torch.Tensor:
        """Raw (un-normalised) canonical tokens (B, W, 254) of the windows starting at ``starts``."""
        idx = starts[:, None] + torch.arange(self.window, device=starts.device)
        return record_tokens({k: v[idx] for k, v in self.frames.items()})

    def statistics(self, max_windows: int = 20_000, seed: int = 0) -> TokenStats:
        """Per-dimension mean and std over (up to ``max_windows``) training windows' tokens."""
        g = torch.Generator(device="cpu").manual_seed(seed)
        starts = self.train.starts
        if len(starts) > max_windows:
            starts = starts[torch.randperm(len(starts), generator=g)[:max_windows].to(starts.device)]
        s1 = torch.zeros(TOKEN_DIM, dtype=torch.float64, device=self.device)
        s2 = torch.zeros_like(s1)
        n = 0
        for chunk in starts.split(1024):
            x = self.raw(chunk).reshape(-1, TOKEN_DIM).double()
            s1 += x.sum(0)
            s2 += (x**2).sum(0)
            n += len(x)
        mean = s1 / n
        std = (s2 / n - mean**2).clamp_min(0).sqrt()
        return TokenStats(mean.float(), std.float()).to(self.device)

    def summary(self) -> dict:
        return {
            "frames": self.num_frames,
            "minutes": self.num_frames / 30 / 60,
            "sequences": self.sequences,
            "train_windows": len(self.train.starts),
            "val_windows": len(self.val.starts),
            "window": self.window,
            "stride": self.stride,
        }


def read_summary(folder: str | Path) -> dict:
    path = Path(folder) / "summary.json"
    return json.loads(path.read_text()) if path.is_file() else {}
