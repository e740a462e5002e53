"""A run folder belongs to one lineage and one writer at a time.

``claim_run_dir`` refuses a fresh run into a folder that already holds a run (its checkpoints would be mixed with
the new ones, and ``--resume`` / ``play --checkpoint DIR`` would later pick the old run's newest file), and
refuses to continue a folder from a checkpoint of another folder. ``RunLock`` keeps a second training out of a
folder while one writes it; a lock left by a killed run (its process is gone) is taken over with a message.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

from nap_newton.paths import checkpoints


class RunDirError(RuntimeError):
    """The run folder holds another run, or another process is writing it."""


def _held_run(run_dir: Path) -> list[Path]:
    try:
        return checkpoints(run_dir)
    except FileNotFoundError:
        return []


def claim_run_dir(run_dir: Path, resume: str | Path | None) -> None:
    """Raise ``RunDirError`` unless ``run_dir`` may take this run: empty (or absent) for a fresh run; for a
    resumed one, empty or the folder of the checkpoint being resumed."""
    held = _held_run(run_dir)
    if not held and (resume is not None or not (run_dir / "training.json").is_file()):
        return  # empty; or, resuming, a ledger alone (carried over to go on with the resumed run, scripts/chain.py)
    what = f"{held[0].name}" if held else "a training ledger"
    if resume is None:
        raise RunDirError(
            f"{run_dir} already holds a run (newest: {what}); pass --resume {run_dir} to continue it, "
            "or choose another --run-dir (a fresh run never mixes with an old one)"
        )
    src = Path(resume)
    src_dir = src if src.is_dir() else src.parent
    if src_dir.resolve() != run_dir.resolve():
        raise RunDirError(
            f"{run_dir} holds another run (newest: {what}); resuming {resume} into it would mix two lineages: "
            "choose an empty --run-dir"
        )


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLock:
    """``<run_dir>/.lock`` ("host pid") while a run writes the folder; a context manager."""

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / ".lock"
        self.me = f"{socket.gethostname()} {os.getpid()}"

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                self._take_over_if_stale()
                continue
            with os.fdopen(fd, "w") as f:
                f.write(self.me + "\n")
            return self
        raise RunDirError(f"could not lock {self.path}")

    def _take_over_if_stale(self) -> None:
        try:
            host, pid = self.path.read_text().split()
            pid_n = int(pid)
        except (OSError, ValueError):
            host, pid_n = "", -1
        if host == socket.gethostname() and pid_n > 0 and _alive(pid_n):
            raise RunDirError(
                f"{self.path.parent} is being written by another training (process {pid_n} on this machine); "
                "wait for it, or choose another --run-dir"
            )
        if host and host != socket.gethostname():
            raise RunDirError(
                f"{self.path.parent} is locked by a run on {host} (process {pid_n}); if that run is over, "
                f"delete {self.path}"
            )
        print(f"[train] taking over the stale lock {self.path} (its process {pid_n} is gone)", flush=True)
        self.path.unlink(missing_ok=True)

    def __exit__(self, *exc) -> None:
        try:
            if self.path.read_text().strip() == self.me:
                self.path.unlink()
            if not any(self.path.parent.iterdir()):  # a run that failed before writing anything leaves no folder
                self.path.parent.rmdir()
        except OSError:
            pass
