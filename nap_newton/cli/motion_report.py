"""Quality report of a motion library: per clip ground penetration, foot skating, peak joint speed, time off
the ground plane; clips past the thresholds are flagged and listed (never dropped)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

from nap_newton.cli.args import nonneg_float


def main(argv: list[str] | None = None) -> int:
    from nap_newton.motion.quality import Thresholds, library_quality

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("library", help="library file from build_motion_library.py")
    p.add_argument("--json", default=None, help="also write the per-clip numbers here")
    for f in fields(Thresholds):
        p.add_argument(f"--{f.name.replace('_', '-')}", type=nonneg_float, default=f.default, help="threshold")
    args = p.parse_args(argv)
    from nap_newton.motion.library import MotionLibrary

    try:
        lib = MotionLibrary(args.library)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    th = Thresholds(**{f.name: getattr(args, f.name) for f in fields(Thresholds)})
    rows = library_quality(lib, th)
    print(f"{'clip':<28} {'dur s':>6} {'speed':>6} {'pen m':>6} {'skate':>6} {'jnt r/s':>8} {'air s':>6}  flags")
    for r in rows:
        name = Path(r.source).stem + (" (mirror)" if lib.mirrored[r.clip] else "")
        print(
            f"{name:<28} {r.duration_s:6.1f} {r.mean_speed_m_s:6.2f} {r.penetration_m:6.3f} {r.skating_m_s:6.2f} "
            f"{r.peak_joint_speed_rad_s:8.1f} {r.longest_airborne_s:6.1f}  {'; '.join(r.flags)}"
        )
    flagged = [r for r in rows if r.flags]
    total = sum(r.duration_s for r in rows)
    print(
        f"\n{len(rows)} clips, {total / 60:.1f} min; {len(flagged)} flagged "
        f"({sum(r.duration_s for r in flagged) / 60:.1f} min):"
    )
    for r in flagged:
        print(
            f"  {Path(r.source).stem}{' (mirror)' if lib.mirrored[r.clip] else ''} [{r.description}]: "
            f"{'; '.join(r.flags)}"
        )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(
            json.dumps({"thresholds": th.__dict__, "clips": [r.to_dict() for r in rows]}, indent=2) + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
