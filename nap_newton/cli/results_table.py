"""Write docs/results.md: the paper's results table (Tables 3-4; docs/method.md) beside this project's, from
the evaluation JSONs that play.py writes (docs/results/<method>_<task>.json, <method> one of nap, raw, latent,
guidance). Every row names its device, checkpoint, training samples and wall-clock; a method not evaluated yet
is listed as such, never filled in."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nap_newton.chain.config import load_chain
from nap_newton.chain.stages import spread_text
from nap_newton.cli.args import writable_file
from nap_newton.cli.errors import command, error_exit
from nap_newton.eval import EVAL_FAIL_ERROR_M
from nap_newton.paths import CONFIG_DIR

METHODS = {"nap": "NaP", "latent": "latent PPO (PULSE-style)", "guidance": "guidance (UniPhys-style)",
           "raw": "raw PPO"}  # fmt: skip
TASKS = {"goal": "far goal (flat)", "reach": "hand reach (flat)", "velocity": "velocity (flat)", "sit": "sofa sitting",
         "terrain_goal": "far goal (terrain)", "terrain_reach": "hand reach (terrain)",
         "terrain_velocity": "velocity (terrain)"}  # fmt: skip
# the methods listed for a task before they are evaluated (others get a row once their JSON exists): on terrain
# the paper compares NaP with PULSE, which this project has no terrain config for
LISTED = {t: ("nap",) if t.startswith("terrain_") else tuple(METHODS) for t in TASKS}
# The paper's numbers (nap_method.md "Paper results to beat"): task -> (NaP jerk, NaP success, NaP velocity
# error or None, best other as written there)
PAPER = {
    "goal": (1266, 0.984, None, "UniPhys jerk 528 at success 0.819; PULSE success 0.998 at jerk 2594"),
    "reach": (1146, 0.991, None, "PULSE 0.998 at jerk 3631"),
    "velocity": (752, 0.990, 0.175, "UniPhys jerk 401 err 0.797; PULSE err 0.046 at jerk 2273"),
    "sit": (491, 0.979, None, "PULSE 0.999 at jerk 1373"),
    "terrain_goal": (1788, 0.860, None, "PULSE 0.966 at jerk 2830"),
    "terrain_reach": (1520, 0.909, None, "PULSE 0.980 at jerk 3976"),
    "terrain_velocity": (1358, 0.950, 0.165, "PULSE 0.995"),
}
# NaP's training samples where the paper gives them (Table 3: MDP steps, "each step corresponds to an action
# segment spanning 4 frames for terrain, and 8 frames for flat ground")
PAPER_SAMPLES = {"goal": "327M", "terrain_goal": "900M"}


def _fmt(v, spec: str) -> str:
    return "—" if v is None or v != v else format(v, spec)


def row(method: str, task: str, r: dict | None) -> str:
    if r is None:
        return f"| {TASKS[task]} | {METHODS[method]} | not evaluated yet | | | | | | | |"
    fps1 = next((s["frames_per_s"] for s in r.get("speed", []) if s["num_envs"] == 1), None)
    train = r.get("training") or {}
    frames, chunk = train.get("env_frames"), (r.get("action_inputs") or {}).get("chunk")
    wall = train.get("wall_s")
    ckpt = _checkpoint(r["checkpoint"]) if r.get("checkpoint") else "none (no training)"
    verr = (r.get("metrics") or {}).get("velocity_error")
    label = METHODS[method]
    if r.get("sweep"):  # the guidance baseline at its best setting of a sweep (scripts/sweep_guidance.py)
        c = r["sweep"]["chosen"]
        label += f", best of {r['sweep']['of']}: scale {c['scale']:g}, N = {c['candidates']}, {c['schedule']}"
    # falls by the paper's rule (the episodes it ended) and by the reference's (eval/episodes.py FallMeter)
    falls = f"{r['failed']} / {_fmt(r.get('fell_reference'), 'd')} of {r['episodes']}"
    return (
        f"| {TASKS[task]} | {label} | {_fmt(r['success_rate'], '.3f')} | {falls} | {_fmt(r['jerk'], '.0f')} | "
        f"{_fmt(verr, '.3f')} | {_fmt(fps1, '.1f')} | {r['device']} | {ckpt} | "
        f"{_samples(frames, chunk)}, {_fmt(wall and wall / 3600, '.2f')} h{_ppo_sizes(train)} |"
    )


def _samples(frames: int | None, chunk: int | None) -> str:
    """Simulated frames and, beside them, the paper's unit: MDP steps, one a decision of ``chunk`` frames
    ("96 frames (24 MDP steps of 4)"); the frames alone when the JSON does not say the chunk."""
    text = f"{_fmt(frames, ',')} frames"
    return text if frames is None or not chunk else f"{text} ({frames // chunk:,} MDP steps of {chunk})"


def by_tile(title: str, r: dict) -> list[str]:
    """A terrain evaluation's success by type (rows) and level (columns), "rate (episodes, share of frames on
    that tile)" per tile played: episodes are credited to their start tile, which a far goal leaves."""
    table = r["success_by_terrain"]
    levels = sorted({int(lv) for cells in table.values() for lv in cells})
    head = " | ".join(f"level {lv}" for lv in levels)
    lines = [f"{title}: success by start tile's type and level (episodes and the share of their frames played "
             f"on that tile in brackets; {r['episodes']} in all)", "",
             f"| type | {head} |", "|---|" + "---|" * len(levels)]  # fmt: skip
    for kind, cells in sorted(table.items()):
        shown = [cells.get(str(lv)) for lv in levels]
        text = " | ".join("—" if c is None else f"{c['success_rate']:.2f} ({c['episodes']}{_on_tile(c)})"
                          for c in shown)  # fmt: skip
        lines.append(f"| {kind} | {text} |")
    return lines


def _on_tile(cell: dict) -> str:
    """ ", 64% on tile", or "" for evaluations written before the share was measured."""
    return "" if "on_start_tile" not in cell else f", {cell['on_start_tile']:.0%} on tile"


def _ppo_sizes(ledger: dict) -> str:
    """ ", 4096 worlds x 256 grad steps/it" from the ledger's sessions (the paper's preset: 256 x 16), or ""."""
    sizes = sorted({(s.get("num_envs"), s.get("gradient_steps_per_iteration")) for s in ledger.get("sessions", [])},
                   key=str)  # fmt: skip
    shown = [f"{w} worlds x {g} grad steps/it" for w, g in sizes if w and g]
    return f", {'; '.join(shown)}" if shown else ""


def _checkpoint(path: str) -> str:
    """A repository path as recorded (checkpoints/goal/model.pt says which stage); of an absolute one, a run folder
    on whatever machine evaluated it, only the file's name."""
    return Path(path).name if Path(path).is_absolute() else path


def stage_rows(checkpoints: Path, order: list[str] | None = None) -> list[str]:
    """One row per stage of the chain (scripts/chain.py) with a committed checkpoint: its targets and values, in
    the chain's ``order`` (the stages of chain.yaml; others after them, by name)."""
    order = order or []

    def rank(rec_path: Path) -> tuple[int, str]:
        name = rec_path.parent.name
        return (order.index(name) if name in order else len(order), name)

    lines = []
    for rec_path in sorted(checkpoints.glob("*/stage.json"), key=rank):
        rec = json.loads(rec_path.read_text())
        ledger_path = rec_path.parent / "training.json"
        ledger = json.loads(ledger_path.read_text()) if ledger_path.is_file() else {}
        ev = rec.get("eval") or {}
        targets = "; ".join(f"{t['target']}: {t['value']}{spread_text(t)} ({'met' if t['met'] else 'not met'})"
                            for t in ev.get("targets", [])) or "not evaluated yet"  # fmt: skip
        trained = ", ".join(ledger.get("devices", [])) or "—"
        frames = ledger.get("env_frames", ledger.get("windows"))
        unit = "frames" if "env_frames" in ledger else "windows"
        lines.append(
            f"| {rec['stage']} | {targets} | {ev.get('device', '—')} | {trained} | "
            f"{_fmt(frames, ',')} {unit}, {_fmt(ledger.get('wall_s'), '.0f')} s | {ev.get('file', '—')} |"
        )
    return lines


def table(results: Path, checkpoints: Path | None = None, order: list[str] | None = None) -> str:
    lines = [
        "# Results",
        "",
        "Written by `python scripts/results_table.py` from the evaluation JSONs in docs/results/ (`play.py --out`,",
        "1000 episodes, the paper's evaluation overlays). FPS: simulated frames per second of the whole loop for one",
        "character (batch 1), on the device named in the row.",
        "",
        "Falls: episodes ended by the paper's rule (pelvis below 0.15 m) / episodes in which the reference's rule",
        "(that, or a non-foot body on the ground) held at some frame; a character lying propped on its limbs passes",
        'the first for seconds, and velocity control\'s success is "no fall" by the first.',
        "",
        "| task | method | success | falls (paper / reference) | jerk | velocity error | FPS (batch 1) | device "
        "| checkpoint | training |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    found = {}
    for task in TASKS:
        for method in METHODS:
            path = results / f"{method}_{task}.json"
            r = json.loads(path.read_text()) if path.is_file() else None
            if r is not None or method in LISTED[task]:
                lines.append(row(method, task, r))
            if r is not None and r.get("success_by_terrain"):
                found[(method, task)] = r
    lines += [
        "",
        "The paper (its hardware; NaP's numbers and the best other method's, as nap_method.md lists them):",
        "",
        "| task | NaP jerk | NaP success | NaP velocity error | NaP samples (MDP steps) | best other |",
        "|---|---|---|---|---|---|",
    ]
    for task, (jerk, ok, err, other) in PAPER.items():
        samples = PAPER_SAMPLES.get(task, "—")
        lines.append(f"| {TASKS[task]} | {jerk} | {ok} | {_fmt(err, '.3f')} | {samples} | {other} |")
    for (method, task), r in found.items():
        lines += ["", *by_tile(f"{METHODS[method]}, {TASKS[task]}", r)]
    stages = stage_rows(checkpoints, order) if checkpoints is not None else []
    if stages:
        lines += [
            "",
            "## The chain's stages (checkpoints/<stage>/, scripts/chain.py)",
            "",
            "Each committed stage against the targets of rsl_configs/chain.yaml, with the device that evaluated it,",
            "the devices that trained it and what training cost (env frames; for the prior, training windows).",
            "Tracking success (track, distill) is PHC's: a clip fails once the mean body error passes "
            f"{EVAL_FAIL_ERROR_M:g} m; the evaluation JSON holds the success at the training's termination (0.25 m)",
            "beside it (`success_rate_training_error`) and the successful clips' MPJPE (`mpjpe_success_only_mm`).",
            "A range after a value is its spread over repeated runs of the same clips with every action perturbed",
            "(`eval_track.py --repeats`; the value is the plain run's): differences inside it are noise.",
            "",
            "| stage | targets | evaluated on | trained on | training | evaluation |",
            "|---|---|---|---|---|---|",
            *stages,
        ]
    return "\n".join(lines) + "\n"


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--results", default="docs/results", help="folder of <method>_<task>.json files")
    p.add_argument("--out", type=writable_file, default="docs/results.md")
    p.add_argument("--checkpoints", default="checkpoints", help="the chain's committed stages (scripts/chain.py)")
    p.add_argument("--chain", default=None, help="the chain YAML whose stage order the stage table follows "
                   "(default rsl_configs/chain.yaml)")  # fmt: skip
    args = p.parse_args(argv)
    results = Path(args.results)
    if not results.is_dir():
        return error_exit(f"no results folder {results}")
    order = list(load_chain(args.chain or CONFIG_DIR / "chain.yaml").stages)
    text = table(results, Path(args.checkpoints), order)
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
