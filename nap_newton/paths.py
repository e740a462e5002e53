"""Where the project's files are. Config values and CLI flags name files relative to the working directory or,
failing that, to the repository (``terrains/nap_uneven.yaml``, ``runs/motion/cmu.npz``); this is the one place
that rule lives."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "rsl_configs"
TERRAIN_DIR = REPO_ROOT / "terrains"
RUNS_DIR = REPO_ROOT / "runs"
RESULTS_DIR = REPO_ROOT / "docs" / "results"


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
