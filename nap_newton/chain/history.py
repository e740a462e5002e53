"""The inputs a stage was trained with, from the repository's history.

Retraining an upstream stage (the latent model, the prior) makes every stage built on it stale, and the windows
that retrain the chain are short: for a window or more the committed far goal was made from a prior and a latent
model that are no longer the committed ones, and the layer refuses to play it with them (the checkpoint names the
files it was made for by content). The checkpoints are committed, so the very files it was made from are in git:
this finds them by the identities its stage record cites, and a stale stage can still be played (the quickstart).
"""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

from nap_newton.chain.stages import ACTION_INPUTS, Chain, StageError
from nap_newton.paths import content_id, file_id


def trained_inputs(chain: Chain, name: str, out: Path) -> dict[str, tuple[Path, str | None]]:
    """For each input of stage ``name``: the file it was trained with and the commit it came from (None: the
    committed file is that one). Files found only in the history are written to ``out/<input>/model.pt``."""
    rec = chain.record(name)
    if rec is None:
        raise StageError(f"{name}: no committed stage record ({chain.ckpt_dir(name) / 'stage.json'})")
    found: dict[str, tuple[Path, str | None]] = {}
    for inp, want in (rec.get("inputs") or {}).items():
        path = chain.model(inp)
        if path.is_file() and file_id(path) == want:
            found[inp] = (path, None)
            continue
        hit = _from_history(chain.root, path, want)
        if hit is None:
            raise StageError(
                f"{name}: the {inp} it was trained with ({want}) is neither {chain.rel(path)} nor any committed "
                f"version of it in this clone's history (a shallow clone? `git fetch --unshallow`)"
            )
        rev, blob = hit
        dest = out / inp / "model.pt"
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(blob)
        found[inp] = (dest, rev)
    return found


def action_overlay(found: dict[str, tuple[Path, str | None]]) -> dict[str, Any]:
    """The config overlay that points a policy stage's action layer at ``found`` (what trained_inputs gives)."""
    return {"action": {key: str(found[stage][0]) for key, stage in ACTION_INPUTS if stage in found}}


def _git(root: Path, *args: str) -> bytes:
    try:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        err = getattr(e, "stderr", b"") or b""
        raise StageError(f"git {' '.join(args)} failed in {root}: {err.decode(errors='replace').strip() or e}") from e
    return done.stdout


def _from_history(root: Path, path: Path, want: str) -> tuple[str, bytes] | None:
    """The newest commit whose version of ``path`` has identity ``want``, and that version's bytes (None: none,
    or ``path`` lies outside the repository, where git keeps no versions of it)."""
    if not path.resolve().is_relative_to(root.resolve()):
        return None
    rel = path.resolve().relative_to(root.resolve()).as_posix()
    for rev in _git(root, "rev-list", "HEAD", "--", rel).decode().split():
        blob = _git(root, "show", f"{rev}:{rel}") if _exists(root, rev, rel) else b""
        if blob and content_id(blob) == want:
            return rev[:12], blob
    return None


def _exists(root: Path, rev: str, rel: str) -> bool:
    """Whether ``rel`` is in commit ``rev`` (rev-list also lists the commit that deleted it)."""
    return subprocess.run(["git", "cat-file", "-e", f"{rev}:{rel}"], cwd=root, capture_output=True).returncode == 0
