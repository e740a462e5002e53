"""Quality report of a motion library: per clip ground penetration, foot skating, peak joint speed, time off
the ground plane; clips past the thresholds are flagged and listed (never dropped)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

from nap_newton.cli.args import nonneg_float, writable_file
from nap_newton.cli.errors import command
from nap_newton.motion.categories import CATEGORIES, added_take_descriptions, category


def category_summary(rows: list, cats: list[str]) -> dict[str, dict]:
    """Per category: clips, minutes, minutes usable (no flag) and flagged, the flagged minutes per reason (a clip
    counts once per reason it has) and the duration-weighted mean foot skating."""
    out: dict[str, dict] = {}
    for name in [c for c in CATEGORIES if c in cats]:
        mine = [r for r, c in zip(rows, cats, strict=True) if c == name]
        dur = sum(r.duration_s for r in mine)
        reasons: dict[str, float] = {}
        for r in mine:
            for flag in r.flags:
                key = flag.split(" ")[0] if not flag.startswith("foot") else "foot skating"
                key = {"off": "off the ground", "hinge": "hinge beyond 180", "joint": "joint speed"}.get(key, key)
                reasons[key] = reasons.get(key, 0.0) + r.duration_s / 60
        out[name] = {
            "clips": len(mine),
            "minutes": dur / 60,
            "usable_min": sum(r.duration_s for r in mine if not r.flags) / 60,
            "flagged_min": sum(r.duration_s for r in mine if r.flags) / 60,
            "flagged_min_by_reason": reasons,
            "mean_skating_m_s": sum(r.skating_m_s * r.duration_s for r in mine) / max(dur, 1e-9),
            "max_skating_m_s": max(r.skating_m_s for r in mine),
        }
    return out


WALKING = ("walk", "run", "turn", "start/stop")  # the categories whose clips must not skate (issue 19)...
WALKING_SKATING_M_S = 0.1  # ...faster than this (the table lists the ones that do)


def markdown_table(summary: dict[str, dict], clips: list[dict], before: dict | None, skating_m_s: float) -> str:
    """The per-category table of docs/motion_library.md, "before -> after" where a report of the same takes
    without the clean-up (``--before``) is given, then the walking and running clips that skate above
    ``skating_m_s``."""
    b = (before or {}).get("categories", {})

    def pair(name: str, key: str, fmt: str) -> str:
        now = format(summary[name][key], fmt)
        return f"{format(b[name][key], fmt)} -> {now}" if name in b else now

    head = "| category | clips | minutes | usable min | mean skating m/s | worst skating | flagged min, by reason |"
    rows = [head, "|---|---|---|---|---|---|---|"]
    for name, c in summary.items():
        why = ", ".join(f"{k} {v:.1f}" for k, v in c["flagged_min_by_reason"].items()) or "-"
        rows.append(f"| {name} | {c['clips']} | {c['minutes']:.1f} | {pair(name, 'usable_min', '.1f')} | "
                    f"{pair(name, 'mean_skating_m_s', '.3f')} | {c['max_skating_m_s']:.3f} | {why} |")  # fmt: skip
    flagged = sum(1 for c in clips if c["flags"])
    was = f"{sum(1 for c in before['clips'] if c['flags'])} -> " if before else ""
    usable = sum(c["usable_min"] for c in summary.values())
    was_usable = f"{sum(c['usable_min'] for c in b.values()):.1f} -> " if b else ""
    rows.append(f"| **all** | {len(clips)} | {sum(c['minutes'] for c in summary.values()):.1f} | "
                f"{was_usable}{usable:.1f} | | | {was}{flagged} clips flagged |")  # fmt: skip
    over = [c for c in clips if c["category"] in WALKING and c["skating_m_s"] > skating_m_s]
    listed = ", ".join(f"{Path(c['source']).name} ({c['category']}, {c['skating_m_s']:.3f})" for c in over)
    rows.append(f"\nWalking and running clips ({', '.join(WALKING)}) above {skating_m_s} m/s: {listed or 'none'}.")
    return "\n".join(rows) + "\n"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from nap_newton.motion.quality import Thresholds

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("library", help="library file from build_motion_library.py")
    p.add_argument("--json", type=writable_file, default=None, help="also write the per-clip numbers here")
    p.add_argument("--tags", default=None,
                   help="a CSV with take and description columns whose descriptions carry '[category: X]' tags "
                        "(the CMU collection's added_takes.csv, docs/motion_library.md); other clips are categorised "
                        "by keywords")  # fmt: skip
    p.add_argument(
        "--markdown", type=writable_file, default=None, help="also write the per-category table (markdown) here"
    )
    p.add_argument(
        "--before",
        default=None,
        help="a --json report of the same takes built with --no-plant: the table shows before -> after",
    )
    for f in fields(Thresholds):
        p.add_argument(f"--{f.name.replace('_', '-')}", type=nonneg_float, default=f.default, help="threshold")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.motion.library import MotionLibrary
    from nap_newton.motion.quality import Thresholds, library_quality

    lib = MotionLibrary(args.library)
    th = Thresholds(**{f.name: getattr(args, f.name) for f in fields(Thresholds)})
    rows = library_quality(lib, th)
    _print_clips(lib, rows)
    tagged = added_take_descriptions(args.tags) if args.tags else {}
    cats = [category(tagged.get(Path(r.source).stem, r.description)) for r in rows]
    summary = category_summary(rows, cats)
    print(f"\n{'category':<11} {'clips':>5} {'min':>6} {'usable':>7} {'flagged':>8} {'skating':>8}  flagged for")
    for name, c in summary.items():
        why = ", ".join(f"{k} {v:.1f}" for k, v in c["flagged_min_by_reason"].items())
        print(f"{name:<11} {c['clips']:5d} {c['minutes']:6.1f} {c['usable_min']:7.1f} {c['flagged_min']:8.1f} "
              f"{c['mean_skating_m_s']:8.3f}  {why}")  # fmt: skip
    clips = [{**r.to_dict(), "category": c} for r, c in zip(rows, cats, strict=True)]
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        out = {"library": str(args.library), "thresholds": th.__dict__, "categories": summary, "clips": clips}
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    if args.markdown:
        before = json.loads(Path(args.before).read_text()) if args.before else None
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(markdown_table(summary, clips, before, WALKING_SKATING_M_S))
    return 0


def _print_clips(lib, rows) -> None:
    """One line per clip, the flagged ones again with their reasons, and the hinge swings."""
    print(f"{'clip':<28} {'dur s':>6} {'speed':>6} {'pen m':>6} {'skate':>6} {'jnt r/s':>8} {'air s':>6}  flags")
    for r in rows:
        name = Path(r.source).stem + (" (mirror)" if lib.mirrored[r.clip] else "")
        print(f"{name:<28} {r.duration_s:6.1f} {r.mean_speed_m_s:6.2f} {r.penetration_m:6.3f} {r.skating_m_s:6.2f} "
              f"{r.peak_joint_speed_rad_s:8.1f} {r.longest_airborne_s:6.1f}  {'; '.join(r.flags)}")  # fmt: skip
    flagged = [r for r in rows if r.flags]
    total = sum(r.duration_s for r in rows)
    print(f"\n{len(rows)} clips, {total / 60:.1f} min; {len(flagged)} flagged "
          f"({sum(r.duration_s for r in flagged) / 60:.1f} min):")  # fmt: skip
    for r in flagged:
        print(f"  {Path(r.source).stem}{' (mirror)' if lib.mirrored[r.clip] else ''} [{r.description}]: "
              f"{'; '.join(r.flags)}")  # fmt: skip
    swinging = [r for r in rows if r.hinge_swings]
    print(f"\nhinge swings (a hinge moves > 1 rad in a frame while its joint turns < 0.3 rad): "
          f"{sum(r.hinge_swings for r in rows)} in {len(swinging)} clips; with the rotation jumping too (source): "
          f"{sum(r.rotation_jumps for r in rows)} in {sum(1 for r in rows if r.rotation_jumps)} clips")  # fmt: skip
    for r in sorted(swinging, key=lambda r: -r.hinge_swings)[:10]:
        print(f"  {Path(r.source).stem}: {r.hinge_swings} swings, {r.rotation_jumps} jumps")


if __name__ == "__main__":
    sys.exit(main())
