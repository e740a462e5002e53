"""The quality report's per-category summary and its markdown table, on two hand-made clips."""

from __future__ import annotations

from nap_newton.cli.motion_report import category_summary, markdown_table
from nap_newton.motion.quality import ClipQuality


def _clip(i: int, dur: float, skate: float, flags: list[str]) -> ClipQuality:
    return ClipQuality(clip=i, source=f"/x/{i:02d}_01.amc", description="walk", duration_s=dur, mean_speed_m_s=1.0,
                       penetration_m=0.0, skating_m_s=skate, peak_joint_speed_rad_s=1.0, longest_airborne_s=0.0,
                       max_abs_dof_rad=1.0, flags=flags)  # fmt: skip


def test_walk_summary_and_table_by_hand():
    """Walks of 60 s (skating 0.05, no flag) and 30 s (0.2, flagged for joint speed): 1.5 min, 1.0 usable, 0.5
    flagged for joint speed, duration-weighted skating (60 * 0.05 + 30 * 0.2) / 90 = 0.1; the worst 0.2. A
    before-report with 0.0 usable minutes and skating 0.4 reads "0.0 -> 1.0" and "0.400 -> 0.100", and the 30 s
    walk is listed above 0.1 m/s."""
    rows = [_clip(1, 60.0, 0.05, []), _clip(2, 30.0, 0.2, ["joint speed 40.0 rad/s > 30.0"])]
    summary = category_summary(rows, ["walk", "walk"])
    w = summary["walk"]
    assert (w["clips"], w["minutes"], w["usable_min"], w["flagged_min"]) == (2, 1.5, 1.0, 0.5)
    assert w["flagged_min_by_reason"] == {"joint speed": 0.5}
    assert abs(w["mean_skating_m_s"] - 0.1) < 1e-12 and w["max_skating_m_s"] == 0.2
    clips = [{**r.to_dict(), "category": "walk"} for r in rows]
    before = {"categories": {"walk": {**w, "usable_min": 0.0, "mean_skating_m_s": 0.4}},
              "clips": [{**c, "flags": ["foot skating"]} for c in clips]}  # fmt: skip
    table = markdown_table(summary, clips, before, 0.1)
    assert "| walk | 2 | 1.5 | 0.0 -> 1.0 | 0.400 -> 0.100 | 0.200 | joint speed 0.5 |" in table
    assert "| **all** | 2 | 1.5 | 0.0 -> 1.0 | | | 2 -> 1 clips flagged |" in table
    assert table.rstrip().endswith("above 0.1 m/s: 02_01.amc (walk, 0.200).")
