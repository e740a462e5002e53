#!/usr/bin/env python3
"""Height-map cost per control step vs the physics control step, on the default uneven terrain.

Times the batched Warp height-map kernel (4 x 4 m, 0.125 m, 1024 samples per world) and the physics control
step of the same worlds standing on the terrain; reports medians and the ratio, merges into
docs/results/heightmap_cost.json and the table in docs/benchmarks.md."""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-envs", type=int, nargs="+", default=None, help="default: 64 on cpu, 4096 on cuda")
    p.add_argument("--terrain", default=str(ROOT / "terrains/nap_uneven.yaml"))
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--json", default=str(ROOT / "docs/results/heightmap_cost.json"))
    p.add_argument("--md", default=str(ROOT / "docs/benchmarks.md"))
    args = p.parse_args()
    import torch
    from bench_sim import device_name

    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.tasks.stand import StandCfg, StandTask
    from nap_newton.sim.scene import SceneCfg

    cuda = args.device.startswith("cuda")
    rows = []
    for n in args.num_envs or ([4096] if cuda else [64]):
        steps = args.steps or (200 if cuda else 20)
        env = FrameEnv(
            EnvCfg(scene=SceneCfg(num_envs=n, device=args.device), terrain=args.terrain),
            StandTask,
            StandCfg(push_velocity=0.0),
        )
        sync = torch.cuda.synchronize if cuda else (lambda: None)
        for _ in range(5):
            env.scene.step()
            env.height_map()
        phys, hmap = [], []
        for _ in range(steps):
            sync()
            t = time.perf_counter()
            env.scene.step()
            sync()
            phys.append(time.perf_counter() - t)
            t = time.perf_counter()
            env.height_map()
            sync()
            hmap.append(time.perf_counter() - t)
        r = {
            "device": device_name(args.device),
            "num_envs": n,
            "samples_per_world": env.sensor.num_samples,
            "physics_step_ms": round(1e3 * statistics.median(phys), 3),
            "height_map_ms": round(1e3 * statistics.median(hmap), 3),
            "date": time.strftime("%Y-%m-%d"),
        }
        r["ratio"] = round(r["height_map_ms"] / r["physics_step_ms"], 4)
        print(json.dumps(r), flush=True)
        rows.append(r)
    from nap_newton.eval.results import merge_rows, write_table

    jp, md = Path(args.json), Path(args.md)
    allrows = merge_rows(jp, rows, key=lambda o: (o["device"], o["num_envs"]))
    table = [
        "| device | worlds | samples/world | physics control step ms | height map ms | ratio | date |",
        "|---|---|---|---|---|---|---|",
    ]
    table += [
        f"| {o['device']} | {o['num_envs']} | {o['samples_per_world']} | {o['physics_step_ms']} | "
        f"{o['height_map_ms']} | {o['ratio']:.2%} | {o['date']} |"
        for o in allrows
    ]
    write_table(
        md,
        "heightmap",
        table,
        "## Height-map cost (scripts/bench_heightmap.py)\n\nTarget: under 10% of a physics control step. Medians.",
    )
    print(f"wrote {jp} and {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
