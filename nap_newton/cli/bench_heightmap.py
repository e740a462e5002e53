"""Height-map cost per control step vs the physics control step, on the default uneven terrain.

Times the batched Warp height-map kernel (4 x 4 m, 0.125 m, 1024 samples per world) and the physics control
step of the same worlds standing on the terrain; reports medians and the ratio, merges into
docs/results/heightmap_cost.json and the table in docs/benchmarks.md.

--sensor-only skips the physics (and its ~140 s first kernel compile on a GPU): the kernel runs on random
head positions and headings over the terrain, and the ratio is taken against the physics control step that
scripts/bench_sim.py measured at the same size on the same device (its random-walk load), if that row exists."""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_int
from nap_newton.cli.errors import command
from nap_newton.paths import REPO_ROOT as ROOT


def _pct(ratio: float | None) -> str:
    return "n/a" if ratio is None else f"{ratio:.2%}"


def sensor_only(n: int, device: str, terrain_path: str, steps: int, sim_json: Path) -> dict:
    """The height-map kernel on random poses over the terrain; the physics step from a bench_sim row."""
    import torch

    from nap_newton.cli.bench_sim import DEFAULT_SOLVER, device_name, solver_label
    from nap_newton.terrain.generator import generate
    from nap_newton.terrain.heightmap import TerrainSensor
    from nap_newton.terrain.spec import load_terrain_cfg

    terrain = generate(load_terrain_cfg(terrain_path), 0)
    sensor = TerrainSensor(terrain, n, device)
    dev = sensor.torch_device
    extent = torch.tensor(terrain.size, dtype=torch.float32, device=dev) - 4.0  # the field is [0, size]
    centre = torch.zeros(n, 3, device=dev)
    centre[:, :2] = 2.0 + torch.rand(n, 2, device=dev) * extent
    centre[:, 2] = 1.5
    root_z = torch.full((n,), 0.9, device=dev)
    heading = (torch.rand(n, device=dev) * 2 - 1) * torch.pi
    for _ in range(5):
        sensor.height_map(centre, root_z, heading)
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        sensor.height_map(centre, root_z, heading)  # synchronises on a GPU before returning
        times.append(time.perf_counter() - t)
    name, default = device_name(device), solver_label()  # the physics this project runs by default
    rows = json.loads(sim_json.read_text()) if sim_json.exists() else []
    match = [
        r for r in rows if r["device"] == name and r["num_envs"] == n and r.get("solver", DEFAULT_SOLVER) == default
    ]
    phys_ms = round(1e3 * n / match[0]["env_steps_per_s"], 3) if match else None
    hm_ms = round(1e3 * statistics.median(times), 3)
    if phys_ms is None:
        print(f"no bench_sim row for {name} at {n} worlds in {sim_json}: ratio left empty", flush=True)
    return {
        "device": name,
        "num_envs": n,
        "samples_per_world": sensor.num_samples,
        "physics_step_ms": phys_ms,
        "height_map_ms": hm_ms,
        "ratio": round(hm_ms / phys_ms, 4) if phys_ms else None,
        "physics": f"bench_sim.py row ({match[0]['date']}, random-walk load)" if match else "none",
        "date": time.strftime("%Y-%m-%d"),
    }


def write(rows: list[dict], jp: Path, md: Path) -> None:
    """Merge ``rows`` into the JSON (one row per device, size and physics source) and rewrite the table."""
    from nap_newton.eval.results import merge_rows, write_table

    allrows = merge_rows(
        jp, rows, key=lambda o: (o["device"], o["num_envs"], o.get("physics", "measured").startswith("measured"))
    )
    table = [
        "| device | worlds | samples/world | physics control step ms | height map ms | ratio | physics step from "
        "| date |",
        "|---|---|---|---|---|---|---|---|",
    ]
    table += [
        f"| {o['device']} | {o['num_envs']} | {o['samples_per_world']} | {o['physics_step_ms'] or 'n/a'} | "
        f"{o['height_map_ms']} | {_pct(o['ratio'])} | {o.get('physics', 'measured here')} | {o['date']} |"
        for o in allrows
    ]
    write_table(
        md,
        "heightmap",
        table,
        "## Height-map cost (scripts/bench_heightmap.py)\n\nTarget: under 10% of a physics control step. Medians.",
    )


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--num-envs", type=positive_int, nargs="+", default=None, help="default: 64 on cpu, 4096 on cuda")
    p.add_argument("--terrain", default=str(ROOT / "terrains/nap_uneven.yaml"))
    p.add_argument("--steps", type=positive_int, default=None)
    p.add_argument("--sensor-only", action="store_true", help="time the kernel alone; physics from bench_sim rows")
    p.add_argument("--sim-json", default=str(ROOT / "docs/results/sim_throughput.json"), help="for --sensor-only")
    p.add_argument("--json", default=str(ROOT / "docs/results/heightmap_cost.json"))
    p.add_argument("--md", default=str(ROOT / "docs/benchmarks.md"))
    args = p.parse_args(argv)
    import torch

    from nap_newton.cli.bench_sim import device_name
    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.tasks.stand import StandCfg, StandTask
    from nap_newton.sim.scene import SceneCfg

    cuda = args.device.startswith("cuda")
    rows = []
    for n in args.num_envs or ([4096] if cuda else [64]):
        steps = args.steps or (200 if cuda else 20)
        if args.sensor_only:
            rows.append(sensor_only(n, args.device, args.terrain, steps, Path(args.sim_json)))
            print(json.dumps(rows[-1]), flush=True)
            continue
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
            "physics": "measured here (standing on the terrain)",
            "date": time.strftime("%Y-%m-%d"),
        }
        r["ratio"] = round(r["height_map_ms"] / r["physics_step_ms"], 4)
        print(json.dumps(r), flush=True)
        rows.append(r)
    jp, md = Path(args.json), Path(args.md)
    write(rows, jp, md)
    print(f"wrote {jp} and {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
