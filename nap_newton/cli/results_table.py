"""Write docs/results.md: the paper's results table (../shared/specs/nap_method.md) beside this project's, from
the evaluation JSONs that play.py writes (docs/results/<method>_<task>.json, <method> one of nap, raw, latent,
guidance). Every row names its device, checkpoint, training samples and wall-clock; a method not evaluated yet
is listed as such, never filled in."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nap_newton.cli.args import writable_file

METHODS = {"nap": "NaP", "latent": "latent PPO (PULSE-style)", "guidance": "guidance (UniPhys-style)",
           "raw": "raw PPO"}  # fmt: skip
TASKS = {"goal": "far goal (flat)", "reach": "hand reach (flat)", "velocity": "velocity (flat)", "sit": "sofa sitting"}
# The paper's numbers (nap_method.md "Paper results to beat"): task -> (NaP jerk, NaP success, NaP velocity
# error or None, best other as written there)
PAPER = {
    "goal": (1266, 0.984, None, "UniPhys jerk 528 at success 0.819; PULSE success 0.998 at jerk 2594"),
    "reach": (1146, 0.991, None, "PULSE 0.998 at jerk 3631"),
    "velocity": (752, 0.990, 0.175, "UniPhys jerk 401 err 0.797; PULSE err 0.046 at jerk 2273"),
    "sit": (491, 0.979, None, "PULSE 0.999 at jerk 1373"),
}


def _fmt(v, spec: str) -> str:
    return "—" if v is None or v != v else format(v, spec)


def row(method: str, task: str, r: dict | None) -> str:
    if r is None:
        return f"| {TASKS[task]} | {METHODS[method]} | not evaluated yet | | | | | | |"
    fps1 = next((s["frames_per_s"] for s in r.get("speed", []) if s["num_envs"] == 1), None)
    train = r.get("training") or {}
    samples = train.get("env_frames")
    wall = train.get("wall_s")
    ckpt = Path(r["checkpoint"]).name if r.get("checkpoint") else "none (no training)"
    verr = (r.get("metrics") or {}).get("velocity_error")
    return (
        f"| {TASKS[task]} | {METHODS[method]} | {_fmt(r['success_rate'], '.3f')} | {_fmt(r['jerk'], '.0f')} | "
        f"{_fmt(verr, '.3f')} | {_fmt(fps1, '.1f')} | {r['device']} | {ckpt} | "
        f"{_fmt(samples, ',')} frames, {_fmt(wall and wall / 3600, '.2f')} h |"
    )


def table(results: Path) -> str:
    lines = [
        "# Results",
        "",
        "Written by `python scripts/results_table.py` from the evaluation JSONs in docs/results/ (`play.py --out`,",
        "1000 episodes, the paper's evaluation overlays). FPS: simulated frames per second of the whole loop for one",
        "character (batch 1), on the device named in the row.",
        "",
        "| task | method | success | jerk | velocity error | FPS (batch 1) | device | checkpoint | training |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task in TASKS:
        for method in METHODS:
            path = results / f"{method}_{task}.json"
            lines.append(row(method, task, json.loads(path.read_text()) if path.is_file() else None))
    lines += [
        "",
        "The paper (its hardware; NaP's numbers and the best other method's, as nap_method.md lists them):",
        "",
        "| task | NaP jerk | NaP success | NaP velocity error | best other |",
        "|---|---|---|---|---|",
    ]
    for task, (jerk, ok, err, other) in PAPER.items():
        lines.append(f"| {TASKS[task]} | {jerk} | {ok} | {_fmt(err, '.3f')} | {other} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--results", default="docs/results", help="folder of <method>_<task>.json files")
    p.add_argument("--out", type=writable_file, default="docs/results.md")
    args = p.parse_args(argv)
    results = Path(args.results)
    if not results.is_dir():
        print(f"error: no results folder {results}", file=sys.stderr)
        return 2
    text = table(results)
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
