#!/usr/bin/env python3
"""Soak the command-line surface with bad input, as a hostile but ordinary user would: every probe must exit
non-zero with one named error ("error: ..." naming what is wrong) and no traceback. Prints one line per probe
and a summary; exits 1 if any probe fails. Not part of CI (each probe starts Python, torch and Warp: about two
minutes in all on 2 cores); run it after changing a script's error handling.

  python scripts/soak_cli.py [--keep]   # --keep leaves the scratch folder for inspection
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]


Probe = tuple[str, list[str], str]  # (what, argv, a phrase the error must contain)


def fixtures(tmp: Path) -> SimpleNamespace:
    """The bad inputs the probes pass: a garbage checkpoint, a text file named .npz, configs naming them, a run
    folder that already holds a run, an AMC take with a 1e30 root translation."""
    garbage = tmp / "model_3.pt"
    garbage.write_bytes(b"\x00not a checkpoint")
    text_lib = tmp / "lib.npz"
    text_lib.write_text("a text file renamed to .npz\n")
    bad_yaml = tmp / "bad.yaml"
    bad_yaml.write_text(f"base: {ROOT / 'rsl_configs/stand.yaml'}\nrunnr:\n  save_interval: 2\n")
    lib_yaml = tmp / "track_textlib.yaml"
    lib_yaml.write_text(f"base: {ROOT / 'rsl_configs/track.yaml'}\ntask:\n  motion_library: {text_lib}\n")
    track = ROOT / "checkpoints/track/model.pt"
    nap = tmp / "nap_garbage.yaml"
    nap.write_text(f"base: {ROOT / 'rsl_configs/nap_goal.yaml'}\naction:\n  prior: {garbage}\n  latent: {track}\n")
    swapped = tmp / "nap_policy_as_prior.yaml"
    swapped.write_text(f"base: {ROOT / 'rsl_configs/nap_goal.yaml'}\naction:\n  prior: {track}\n  latent: {track}\n")
    held = tmp / "held"
    held.mkdir()
    (held / "model_0.pt").write_bytes(track.read_bytes())
    asf = tmp / "s.asf"
    asf.write_text(
        ":version 1.10\n:name s\n:units\n  length 1\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n"
        "  position 0 0 0\n  orientation 0 0 0\n:bonedata\n  begin\n    id 1\n    name upper\n    direction 0 -1 0\n"
        "    length 10\n    axis 0 0 0 XYZ\n    dof rx ry rz\n  end\n:hierarchy\n  begin\n    root upper\n  end\n"
    )
    (tmp / "s_01.amc").write_text(
        ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 20 0 0 0 0\nupper 0 0 0\n2\nroot 1e30 20 0 0 0 0\nupper 0 0 0\n"
    )
    names = ("garbage", "text_lib", "bad_yaml", "lib_yaml", "track", "nap", "swapped", "held")
    return SimpleNamespace(**{k: v for k, v in locals().items() if k in names})


def train_probes(tmp: Path, x: SimpleNamespace) -> list[Probe]:
    t, two = "scripts/train.py", ["--num-envs", "2"]
    return [
        ("train: unknown config key", [t, "--task", "stand", "--config", str(x.bad_yaml)], "runnr"),
        ("train: no such config", [t, "--task", "stand", "--config", str(tmp / "none.yaml")], "not found"),
        ("train: unknown task", [t, "--task", "fly"], "fly"),
        ("train: zero worlds", [t, "--task", "stand", "--num-envs", "0"], "must be >= 1"),
        ("train: a GPU this machine lacks", [t, "--task", "stand", "--device", "cuda:7"], "cuda:7"),
        (
            "train: a fresh run into a run's folder",
            [t, "--task", "stand", *two, "--run-dir", str(x.held)],
            "already holds a run",
        ),
        ("train: resume from a garbage file", [t, "--task", "stand", *two, "--resume", str(x.garbage)], "model_3.pt"),
        (
            "train: a text file as motion library",
            [t, "--task", "track", *two, "--config", str(x.lib_yaml), "--run-dir", str(tmp / "r1")],
            "not a readable motion library",
        ),
        (
            "train: NaP with a garbage prior",
            [t, "--task", "goal", *two, "--config", str(x.nap), "--run-dir", str(tmp / "r2")],
            "cannot read prior checkpoint",
        ),
        (
            "train: NaP with a policy as prior",
            [t, "--task", "goal", *two, "--config", str(x.swapped), "--run-dir", str(tmp / "r3")],
            "is not a prior checkpoint",
        ),
    ]


def play_probes(tmp: Path, x: SimpleNamespace) -> list[Probe]:
    pl = "scripts/play.py"
    return [
        ("play: a garbage checkpoint", [pl, "--task", "stand", "--checkpoint", str(x.garbage)], "model_3.pt"),
        (
            "play: a tracker played as stand",
            [pl, "--task", "stand", "--checkpoint", str(x.track), "--episodes", "1"],
            "was made for",
        ),
        (
            "play: --out under a file",
            [pl, "--task", "stand", "--policy", "zero", "--out", str(x.garbage / "x.json")],
            "is not a folder",
        ),
        (
            "play: a text file as motion library",
            [pl, "--task", "track", "--policy", "zero", "--config", str(x.lib_yaml), "--episodes", "1"],
            "not a readable motion library",
        ),
    ]


def other_probes(tmp: Path, x: SimpleNamespace) -> list[Probe]:
    return [
        (
            "eval_track: a text file as library",
            ["scripts/eval_track.py", "--checkpoint", str(x.track), "--library", str(x.text_lib)],
            "not a readable motion library",
        ),
        ("motion_report: a text file", ["scripts/motion_report.py", str(x.text_lib)], "not a readable motion library"),
        (
            "build library: no such folder",
            ["scripts/build_motion_library.py", str(tmp / "nowhere"), "--out", str(tmp / "l.npz")],
            "nowhere",
        ),
        (
            "build library: a 1e30 root translation",
            ["scripts/build_motion_library.py", str(tmp / "s_01.amc"), "--out", str(tmp / "l.npz")],
            "not human motion",
        ),
        ("train_prior: no dataset", ["scripts/train_prior.py", "--data", str(tmp / "nodata")], "nodata"),
        (
            "collect: a garbage latent model",
            ["scripts/collect_latent_dataset.py", "--latent", str(x.garbage), "--out", str(tmp / "ds")],
            "model_3.pt",
        ),
        ("eval_latent: a tracker as latent model", ["scripts/eval_latent.py", str(x.track)], "not a distillation"),
        (
            "eval_prior: a garbage prior",
            ["scripts/eval_prior.py", str(x.garbage), "--latent", str(x.track), "--out", str(tmp / "p.json")],
            "model_3.pt",
        ),
        (
            "export: a YAML as checkpoint",
            ["scripts/export_checkpoint.py", str(x.bad_yaml), "--out", str(tmp / "c.pt")],
            "bad.yaml",
        ),
        ("chain: an unknown stage", ["scripts/chain.py", "run", "fly"], "needs a stage"),
        ("chain: land a missing folder", ["scripts/chain.py", "land", str(tmp / "nothing")], "land needs"),
        (
            "render: an unknown output type",
            ["scripts/render.py", "--motion", str(x.text_lib), "--out", str(tmp / "x.txt")],
            ".mp4 or .gif",
        ),
        (
            "terrain: no such config",
            ["scripts/generate_terrain.py", "--config", str(tmp / "t.yaml"), "--out", str(tmp / "t")],
            "t.yaml",
        ),
        ("bench_sim: zero worlds", ["scripts/bench_sim.py", "--num-envs", "0"], "must be >= 1"),
    ]


def probes(tmp: Path) -> list[Probe]:
    x = fixtures(tmp)
    return train_probes(tmp, x) + play_probes(tmp, x) + other_probes(tmp, x)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--keep", action="store_true", help="keep the scratch folder")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="nap-soak-"))
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    failed = 0
    plist = probes(tmp)
    try:
        for what, cmd, phrase in plist:
            r = subprocess.run([sys.executable, *cmd], cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
            err = [ln for ln in (r.stderr + r.stdout).splitlines() if "error" in ln.lower()]
            ok = r.returncode != 0 and "Traceback" not in r.stderr and any(phrase in ln for ln in err)
            failed += not ok
            shown = err[-1].strip() if err else (r.stderr.strip().splitlines() or ["(no output)"])[-1]
            print(f"{'ok  ' if ok else 'FAIL'} {what:42s} rc {r.returncode}: {shown[:150]}", flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    total = len(plist)
    print(f"{total - failed} of {total} probes ended with a named error" + (f"; {failed} did not" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
