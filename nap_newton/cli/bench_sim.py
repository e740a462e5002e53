"""Simulation throughput: env control-steps per second (one step = 1/30 s of physics, all substeps) per world count.

Each size runs a warm-up, then times control steps under PD targets that wander randomly around the standing pose
(so bodies fall, collide and pile contacts up), and checks capacity: worlds whose contact/constraint buffers
overflowed (CUDA) and the deepest geom below the floor. Results merge into docs/results/sim_throughput.json
(keyed by device and size) and the table in docs/benchmarks.md. Figures are medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from nap_newton.cli.args import device_arg, nonneg_float, positive_float, positive_int
from nap_newton.cli.errors import command
from nap_newton.paths import REPO_ROOT as ROOT

DEFAULT_SOLVER = "it 20, ls 10, tol 1e-8, pyramidal, jac auto"  # rows measured before the column existed


def device_name(device: str) -> str:
    import platform

    import torch

    if device.startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return f"CPU ({platform.processor() or platform.machine()}, 1 Warp thread)"


def bench(num_envs: int, device: str, substeps: int, steps: int, repeats: int, solver: dict) -> dict:
    import torch

    from nap_newton.humanoid.features import lowest_points
    from nap_newton.sim.scene import Scene, SceneCfg

    t0 = time.perf_counter()
    scene = Scene(SceneCfg(num_envs=num_envs, device=device, substeps=substeps, **solver))
    build_s = time.perf_counter() - t0
    gen = torch.Generator(device=scene.torch_device).manual_seed(0)
    targets = torch.zeros_like(scene.pd_targets)
    for _ in range(10):  # warm-up
        scene.step()

    def drive() -> None:
        targets.add_(0.05 * torch.randn(targets.shape, generator=gen, device=targets.device)).clamp_(-1.0, 1.0)
        scene.pd_targets.copy_(targets)
        scene.step()

    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            drive()
        if scene.torch_device.type == "cuda":
            torch.cuda.synchronize()
        rates.append(num_envs * steps / (time.perf_counter() - t))
    # Capacity check, untimed: overflow flags are per step, so read them after every step.
    overflow, deepest = 0, 0.0
    for _ in range(steps):
        drive()
        overflow = max(overflow, scene.overflow_worlds())
        deepest = min(deepest, float(lowest_points(scene.body_pos, scene.body_rot).min()))
    return {
        "device": device_name(device),
        "num_envs": num_envs,
        "substeps": substeps,
        "solver": solver_label(scene.cfg),
        "env_steps_per_s": round(statistics.median(rates), 1),
        "sim_seconds_per_wall_second_per_world": round(statistics.median(rates) / num_envs / 30.0, 3),
        "build_s": round(build_s, 1),
        "overflow_worlds": overflow,
        "deepest_below_floor_m": round(deepest, 4),
        "steps_timed": steps * repeats,
        "date": time.strftime("%Y-%m-%d"),
    }


def solver_label(cfg=None) -> str:
    """The solver settings a figure was measured with (they trade accuracy for speed); None: SceneCfg's defaults.
    The contact gap is named only where it differs from the default."""
    from nap_newton.sim.scene import SceneCfg

    cfg = cfg or SceneCfg()
    tol = "1e-8" if cfg.tolerance is None else f"{cfg.tolerance:g}"
    gap = "" if cfg.contact_gap == SceneCfg.contact_gap else f", gap {cfg.contact_gap:g}"
    return f"it {cfg.iterations}, ls {cfg.ls_iterations}, tol {tol}, {cfg.cone}, jac {cfg.jacobian or 'auto'}{gap}"


def write(results: list[dict], json_path: Path, md_path: Path) -> None:
    from nap_newton.eval.results import merge_rows, write_table

    rows = merge_rows(
        json_path, results, key=lambda r: (r["device"], r["num_envs"], r["substeps"], r.get("solver", DEFAULT_SOLVER))
    )
    table = [
        "| device | worlds | substeps | solver | env control-steps/s (median) | sim s per wall s per world "
        "| overflowed worlds | deepest geom below floor (m) | date |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        table.append(
            f"| {r['device']} | {r['num_envs']} | {r['substeps']} | {r.get('solver', DEFAULT_SOLVER)} | "
            f"{r['env_steps_per_s']:,.0f} | "
            f"{r['sim_seconds_per_wall_second_per_world']} | {r['overflow_worlds']} | "
            f"{r['deepest_below_floor_m']} | {r['date']} |"
        )
    write_table(md_path, "sim_throughput", table, "## Simulation throughput (scripts/bench_sim.py)")


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument(
        "--num-envs", type=positive_int, nargs="+", default=None, help="default: 16 64 on cpu, 1024 4096 8192 on cuda"
    )
    p.add_argument("--substeps", type=positive_int, default=4)
    p.add_argument(
        "--steps", type=positive_int, default=None, help="timed control steps per repeat (default 30 cpu, 300 cuda)"
    )
    p.add_argument("--repeats", type=positive_int, default=3)
    p.add_argument("--iterations", type=positive_int, default=None, help="solver iterations (default: SceneCfg's)")
    p.add_argument(
        "--ls-iterations", type=positive_int, default=None, help="line-search iterations (default: SceneCfg's)"
    )
    p.add_argument("--tolerance", type=positive_float, default=None, help="solver tolerance (default: MuJoCo's 1e-8)")
    p.add_argument("--jacobian", choices=["dense", "sparse"], default=None, help="default: MuJoCo's auto")
    p.add_argument(
        "--contact-gap", type=nonneg_float, default=None, help="contact detection gap in m (default: SceneCfg's)"
    )
    p.add_argument("--json", default=str(ROOT / "docs/results/sim_throughput.json"))
    p.add_argument("--md", default=str(ROOT / "docs/benchmarks.md"))
    args = p.parse_args(argv)
    cuda = args.device.startswith("cuda")
    sizes = args.num_envs or ([1024, 4096, 8192] if cuda else [16, 64])
    steps = args.steps or (300 if cuda else 30)
    solver = {
        k: v
        for k, v in dict(
            iterations=args.iterations,
            ls_iterations=args.ls_iterations,
            tolerance=args.tolerance,
            jacobian=args.jacobian,
            contact_gap=args.contact_gap,
        ).items()
        if v is not None
    }
    results = []
    for n in sizes:
        r = bench(n, args.device, args.substeps, steps, args.repeats, solver)
        print(json.dumps(r), flush=True)
        results.append(r)
    write(results, Path(args.json), Path(args.md))
    print(f"wrote {args.json} and {args.md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
