"""Generate a terrain from a spec: writes the mesh (OBJ or PLY), the heightfield (npz) and a PNG preview."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nap_newton.cli.args import positive_int
from nap_newton.cli.errors import command


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--config", required=True, help="terrain spec, e.g. terrains/nap_uneven.yaml")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--mesh-format", choices=["ply", "obj"], default="ply")
    p.add_argument("--mesh-stride", type=positive_int, default=1, help="keep every n-th grid point in the mesh")
    args = p.parse_args(argv)

    from nap_newton.terrain.generator import generate
    from nap_newton.terrain.preview import save_preview
    from nap_newton.terrain.spec import load_terrain_cfg

    cfg = load_terrain_cfg(args.config)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t = generate(cfg, args.seed)
    stem = f"{cfg.name}_seed{args.seed}"
    np_path = out / f"{stem}_heightfield.npz"
    import numpy as np

    np.savez_compressed(
        np_path,
        heights=t.heights,
        spacing=np.array(t.spacing),
        origins=t.origins,
        column_types=np.array(t.column_types),
        seed=np.array(args.seed),
    )
    mesh_path = out / f"{stem}.{args.mesh_format}"
    t.mesh(args.mesh_stride).export(mesh_path)
    png = save_preview(t, out / f"{stem}_preview.png")
    (out / f"{stem}_tiles.json").write_text(
        json.dumps(
            {
                "levels": cfg.num_levels,
                "columns": t.column_types,
                "params": t.tile_params,
                "origins": t.origins.round(4).tolist(),
            },
            indent=1,
        )
        + "\n"
    )
    sx, sy = t.size
    print(
        f"{cfg.name} seed {args.seed}: {sx:.0f} x {sy:.0f} m, {t.heights.shape[1]} x {t.heights.shape[0]} "
        f"points at {t.spacing} m, heights {t.heights.min():.2f}..{t.heights.max():.2f} m"
    )
    for f in (mesh_path, np_path, png):
        print(f"  wrote {f} ({f.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
