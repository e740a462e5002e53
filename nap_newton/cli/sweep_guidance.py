"""Sweep the guidance baseline (UniPhys-style test-time guidance on the same prior) over its guidance scale,
its number of candidates and both sampling schedules, on the same evaluation as NaP (the task's evaluation
overlay, the same episodes), and keep the best setting's evaluation as the guidance row of docs/results.md: the
baseline at its best, not at a default scale of 1.0. Best: the highest success rate, then the lowest jerk.

  python scripts/sweep_guidance.py --task goal --device cuda:0 --episodes 1000
  (writes docs/results/guidance_sweep_goal.json, every setting; docs/results/guidance_goal.json, the best one)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import yaml

from nap_newton.cli.args import device_arg, positive_int, writable_file
from nap_newton.cli.errors import command, error_exit
from nap_newton.paths import CONFIG_DIR, RESULTS_DIR


def _numbers(cast):
    def parse(text: str):
        try:
            values = [cast(v) for v in text.split(",") if v]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
        if not values or any(v < 0 for v in values):
            raise argparse.ArgumentTypeError(f"expected non-negative numbers, got {text!r}")
        return values

    return parse


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, choices=["goal", "reach", "velocity", "sit"])
    p.add_argument("--config", default=None, help="guidance YAML (default rsl_configs/guidance_<task>.yaml)")
    p.add_argument("--overlay", action="append", default=None,
                   help="evaluation overlays (default: rsl_configs/eval_<task>.yaml when it exists)")  # fmt: skip
    p.add_argument("--scales", type=_numbers(float), default=[0.0, 0.1, 0.3, 1.0, 3.0, 10.0])
    p.add_argument(
        "--candidates",
        type=_numbers(int),
        default=[1, 4, 20],
        help="noises per world, the cheapest kept (20: the reference implementation's goal task)",
    )
    p.add_argument("--schedules", default="full_sequence,autoregressive")
    p.add_argument("--episodes", type=positive_int, default=1000)
    p.add_argument("--num-envs", type=positive_int, default=None)
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--out", type=writable_file, default=None, help="the sweep (default docs/results/...)")
    p.add_argument("--best-out", type=writable_file, default=None, help="the best setting's evaluation")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.cli.play import main as play_main
    from nap_newton.eval.results import write_json

    schedules = [s for s in args.schedules.split(",") if s]
    bad = [s for s in schedules if s not in ("full_sequence", "autoregressive")]
    if bad or any(c < 1 for c in args.candidates):
        return error_exit(f"schedules are full_sequence and autoregressive (got {bad}); candidates >= 1")
    config = args.config or str(CONFIG_DIR / f"guidance_{args.task}.yaml")
    overlays = args.overlay
    if overlays is None:
        default = CONFIG_DIR / f"eval_{args.task}.yaml"
        overlays = [str(default)] if default.is_file() else []
    out = Path(args.out or RESULTS_DIR / f"guidance_sweep_{args.task}.json")
    best_out = Path(args.best_out or RESULTS_DIR / f"guidance_{args.task}.json")
    rows, best = [], None
    with tempfile.TemporaryDirectory() as tmp:
        for schedule in schedules:
            for candidates in args.candidates:
                for scale in args.scales:
                    setting = {"schedule": schedule, "candidates": candidates, "scale": scale}
                    over = Path(tmp) / "setting.yaml"
                    over.write_text(yaml.safe_dump({"action": setting}))
                    result = Path(tmp) / "eval.json"
                    cmd = ["--task", args.task, "--config", config, "--policy", "zero", "--episodes",
                           str(args.episodes), "--device", args.device, "--out", str(result)]  # fmt: skip
                    for o in [*overlays, str(over)]:
                        cmd += ["--overlay", o]
                    if args.num_envs:
                        cmd += ["--num-envs", str(args.num_envs)]
                    rc = play_main(cmd)
                    if rc != 0:
                        error_exit(f"the evaluation of {setting} failed (exit {rc})")
                        return rc
                    r = json.loads(result.read_text())
                    row = {**setting, "success_rate": r["success_rate"], "jerk": r["jerk"],
                           "metrics": r.get("metrics", {}), "episodes": r["episodes"]}  # fmt: skip
                    rows.append(row)
                    jerk = r["jerk"] if r["jerk"] is not None else float("inf")  # null: no episode succeeded
                    print(f"[sweep] {schedule:15s} N={candidates} scale={scale:<6g} success {r['success_rate']:.3f} "
                          f"jerk {jerk:.0f}", flush=True)  # fmt: skip
                    key = (r["success_rate"], -jerk)
                    if best is None or key > best[0]:
                        best = (key, {**r, "sweep": {"chosen": setting, "of": len(rows), "file": str(out)}})
    assert best is not None
    best[1]["sweep"]["of"] = len(rows)
    write_json(out, {"task": args.task, "config": config, "overlays": overlays, "device": best[1]["device"],
                     "episodes": args.episodes, "settings": rows, "best": best[1]["sweep"]["chosen"]})  # fmt: skip
    write_json(best_out, best[1])
    chosen = best[1]["sweep"]["chosen"]
    print(f"[sweep] best of {len(rows)}: {chosen} (success {best[1]['success_rate']:.3f}); wrote {out}, {best_out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
