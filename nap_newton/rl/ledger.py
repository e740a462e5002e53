"""The training ledger: what a run's checkpoints cost (samples, wall-clock, devices), kept next to them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from nap_newton.paths import atomic_write


class TrainingLedger:
    """``training.json`` in a run folder: one entry per training session (start iteration, iterations, env frames,
    wall-clock, device, worlds), rewritten atomically after every chunk, so that a run resumed across several
    machines still says how many samples and how much time its checkpoints cost (evaluations copy it)."""

    FILE = "training.json"

    def __init__(
        self,
        run_dir: Path,
        *,
        device: str,
        num_envs: int,
        steps_per_env: int,
        chunk: int,
        world: int,
        gradient_steps: int | None = None,
        overlays: list[str] | None = None,
    ):
        self.path = Path(run_dir) / self.FILE
        self.sessions = load_ledger(run_dir)["sessions"]
        self.frames_per_iteration = num_envs * steps_per_env * chunk * world
        self.entry: dict[str, Any] = {
            "device": device_label(device),
            "num_envs": num_envs,
            "world_size": world,
            "gradient_steps_per_iteration": gradient_steps,  # mini-batches x epochs (the paper's preset: 16)
            "overlays": overlays or [],
            "start_iteration": None,
            "iterations": 0,
            "env_frames": 0,
            "wall_s": 0.0,
        }

    def keep_until(self, iterations: int) -> None:
        """Forget what the ledger counts beyond the first ``iterations`` iterations (a resume that fell back past an
        unreadable newest checkpoint redoes them): a session that straddles the cut keeps its share, in proportion."""
        kept = []
        for s in self.sessions:
            start = s.get("start_iteration") or 0
            if start >= iterations:
                continue
            if start + s["iterations"] > iterations:
                share = (iterations - start) / s["iterations"]
                s = {**s, "iterations": iterations - start, "env_frames": round(s["env_frames"] * share),
                     "wall_s": round(s["wall_s"] * share, 1)}  # fmt: skip
            kept.append(s)
        self.sessions = kept

    def record(self, start_iteration: int, iterations: int, wall_s: float) -> None:
        self.entry.update(
            start_iteration=start_iteration,
            iterations=iterations,
            env_frames=iterations * self.frames_per_iteration,
            wall_s=round(wall_s, 1),
        )
        sessions = [*self.sessions, self.entry]
        data = {"sessions": sessions, **ledger_totals(sessions)}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))


def ledger_totals(sessions: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "iterations": sum(s["iterations"] for s in sessions),
        "env_frames": sum(s["env_frames"] for s in sessions),
        "wall_s": round(sum(s["wall_s"] for s in sessions), 1),
        "devices": sorted({s["device"] for s in sessions}),
    }


def load_ledger(run_dir: str | Path) -> dict[str, Any]:
    """A run folder's training ledger (empty when the run predates it or has none)."""
    path = Path(run_dir) / TrainingLedger.FILE
    if not path.is_file():
        return {"sessions": [], **ledger_totals([])}
    return json.loads(path.read_text())


def device_label(device: str) -> str:
    """'cpu', or the GPU's name (e.g. 'NVIDIA H100 80GB HBM3'): every figure names the device it came from."""
    if str(device).startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return str(device)
