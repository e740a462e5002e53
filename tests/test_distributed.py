"""torchrun with two CPU ranks (gloo) through rsl-rl's multi-GPU mode: both ranks end with the same
parameters after two iterations, and rank 0 alone writes logs and checkpoints."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_two_cpu_ranks_end_identical(tmp_path):
    run = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--nproc-per-node",
            "2",
            "--master-port",
            "29533",
            "scripts/train.py",
            "--task",
            "stand",
            "--num-envs",
            "2",
            "--max-iterations",
            "2",
            "--run-dir",
            str(run),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    for rank in (0, 1):
        assert f"rank {rank}: parameters identical across 2 ranks: True" in out
    assert "rank=1/2" in out and "rank=0/2" in out
    assert len(list(run.glob("events.out.tfevents.*"))) == 1  # rank 0 only
    assert (run / "model_1.pt").is_file()
