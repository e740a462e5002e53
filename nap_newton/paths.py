"""Where the project's files are. Config values and CLI flags name files relative to the working directory or,
failing that, to the repository (``terrains/nap_uneven.yaml``, ``runs/motion/cmu.npz``); this is the one place
that rule lives."""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "rsl_configs"
TERRAIN_DIR = REPO_ROOT / "terrains"
RUNS_DIR = REPO_ROOT / "runs"
RESULTS_DIR = REPO_ROOT / "docs" / "results"
_CKPT = re.compile(r"model_(\d+)\.pt$")


def project_path(path: str | Path) -> Path:
    """``path`` as given when it exists or is absolute, else relative to the repository root."""
    p = Path(path)
    return p if p.is_absolute() or p.exists() else REPO_ROOT / p


def file_id(path: str | Path) -> str:
    """A file's identity: the first 16 hex digits of its SHA-256 (what checkpoints and stage records cite)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def content_id(data: bytes) -> str:
    """``file_id`` of a file holding ``data`` (a version of it in git, say)."""
    import hashlib

    return hashlib.sha256(data).hexdigest()[:16]


def checkpoints(run: str | Path) -> list[Path]:
    """``run`` as a file, or the ``model_N.pt`` files of a run folder, newest (highest N) first."""
    p = Path(run)
    if not p.exists() and not p.is_absolute() and (RUNS_DIR / run).exists():
        p = RUNS_DIR / run
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise FileNotFoundError(f"no checkpoint or run directory at '{run}'")
    found = sorted(((int(m.group(1)), f) for f in p.glob("model_*.pt") if (m := _CKPT.search(f.name))), reverse=True)
    if not found:
        raise FileNotFoundError(f"run directory '{p}' holds no model_N.pt checkpoint")
    return [f for _, f in found]


def latest_checkpoint(run: str | Path) -> Path:
    """``run`` may be a checkpoint file or a run directory (the highest ``model_N.pt`` inside is taken)."""
    return checkpoints(run)[0]


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """``write(tmp)`` then rename onto ``path``: a kill during the write leaves the previous file and no partial
    one (checkpoints of every kind are written this way)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)
    return path
