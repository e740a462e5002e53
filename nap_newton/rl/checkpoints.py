"""Checkpoints (``paths.checkpoints`` finds them): written atomically, read with errors that name the file,
checked against what the run expects (task, action layer, observation and action sizes, network widths), and
made compact.

A checkpoint is rsl-rl's dict (``actor_state_dict``, ``critic_state_dict``, ``optimizer_state_dict``, ``iter``,
``infos``); ``infos["nap"]`` records what it was made for.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from nap_newton.paths import atomic_write


class CheckpointError(RuntimeError):
    """A checkpoint cannot be read, or was made for another task, layer or network."""


class UnreadableCheckpoint(CheckpointError):
    """Truncated, corrupt, or not a checkpoint at all (a YAML passed by mistake)."""


def read(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The checkpoint's dict, or an ``UnreadableCheckpoint`` naming the file and why."""
    path = Path(path)
    try:
        data = torch.load(str(path), weights_only=False, map_location=map_location)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, OSError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UnreadableCheckpoint(f"cannot read checkpoint {path}: {reason} (truncated or not a checkpoint?)") from e
    nets = ("actor_state_dict", "student_state_dict")
    if not isinstance(data, dict) or "iter" not in data or not any(k in data for k in nets):
        raise UnreadableCheckpoint(f"{path} is not an rsl-rl checkpoint (no actor or student network, or no iter)")
    return data


def save(data: dict[str, Any], path: str | Path) -> None:
    """Write, then rename: a kill during the save leaves the previous checkpoints intact and no partial file."""
    atomic_write(path, lambda tmp: torch.save(data, tmp))


def describe(meta: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in meta.items())


def check_meta(path: Path, data: dict[str, Any], expected: dict[str, Any]) -> None:
    """Raise a ``CheckpointError`` saying what the checkpoint was made for and what this run expects."""
    made = (data.get("infos") or {}).get("nap")
    if made is None:
        return  # older checkpoints carry no record; the state-dict load below still names mismatches
    # keys the checkpoint does not record (made before they were stamped) are not held against it
    diff = {k: (made.get(k), v) for k, v in expected.items() if k in made and made[k] != v}
    if diff:
        raise CheckpointError(
            f"{path} was made for {describe(made)}; this run expects {describe(expected)} "
            f"(differs in: {', '.join(diff)})"
        )


def load_state(alg, path: Path, data: dict[str, Any], expected: dict[str, Any]) -> None:
    """Load actor, critic and (when present) optimizer state into rsl-rl's algorithm ``alg``."""
    check_meta(path, data, expected)
    has_optimizer = "optimizer_state_dict" in data
    nets = ("student", "teacher") if "student_state_dict" in data or "teacher" in expected else ("actor", "critic")
    missing = [n for n in nets if f"{n}_state_dict" not in data]
    if missing:
        raise CheckpointError(f"{path} has no {' or '.join(missing)} network: it was not made by this kind of run")
    try:
        alg.load(data, {**dict.fromkeys(nets, True), "optimizer": has_optimizer, "iteration": True}, True)
    except RuntimeError as e:  # size mismatches of a checkpoint without a record: the first line says enough
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        shown = "; ".join(lines[1:3]) if len(lines) > 1 else lines[0]
        raise CheckpointError(f"{path} does not fit this run's networks ({describe(expected)}): {shown}") from e


def export_compact(src: str | Path, dst: str | Path) -> Path:
    """A checkpoint small enough to commit and to carry between machines: the networks only (no optimizer
    state, about a third of the size), weight matrices in fp16 (half again); biases and observation-normaliser
    statistics stay fp32 (a normaliser's sample count passes fp16's 65 504 within one iteration). Training
    resumes from it with fresh Adam moments."""
    data = read(src)

    def shrink(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.half() if v.is_floating_point() and v.dim() >= 2 else v for k, v in state.items()}

    nets = [k for k in data if k.endswith("_state_dict") and k != "optimizer_state_dict"]
    out = {
        **{k: shrink(data[k]) for k in nets},
        "iter": data["iter"],
        "infos": {**(data.get("infos") or {}), "compact_from": Path(src).name},
    }
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    save(out, dst)
    return dst
