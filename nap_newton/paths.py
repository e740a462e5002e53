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
