#!/usr/bin/env python3
"""Compile, on this CPU-only machine, the CUDA kernels the device's first command would otherwise compile (about
140 s of every cold window: docs/chain.md), into a Warp kernel cache that travels in the bundle (make_bundle.sh
packs .dev/wcache.tgz; gpu_session.sh unpacks it into WARP_CACHE_PATH).

Each named config's scene is built on the Warp CPU device with a few worlds and stepped a few frames, so every
Warp module a physics step uses is loaded; each loaded module is then compiled ahead of time for the GPU
architecture (--arch, 90: H100 and H200) as a CUBIN, what Warp loads when the driver is older than its toolkit
(the lent machines: driver 13.0, toolkit 13.4); with --ptx also as PTX at Warp's PTX architecture, what it loads
otherwise. A module's cache name is a hash of its code and options, not of the machine, so the device finds these
where its own scene has the same modules (a kernel specialised to the world count, like the broad phase's, compiles
there). Developer tooling for the device kit: it lives in scripts/device/, not in the installed package.

  python scripts/device/precompile_kernels.py            # track/distill and far-goal scenes -> .dev/wcache.tgz
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))  # runs from a clone without an install

# the scenes of the chain's next stages (rsl_configs/chain.yaml): the tracker's scene (seats included) serves
# track, distill and the prior's dataset; the far goal's serves goal and its baselines
DEFAULT_SCENES = ("track:track.yaml", "goal:nap_goal.yaml")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES), metavar="TASK:CONFIG",
                   help="task and rsl_configs/ file of each scene to compile for (default: %(default)s)")  # fmt: skip
    p.add_argument("--arch", type=int, default=90, help="CUDA compute capability (default 90: H100, H200)")
    p.add_argument("--ptx", action="store_true",
                   help="also PTX at Warp's PTX architecture, for a device whose driver is not older than Warp's "
                        "toolkit (the lent machines' is: CUBIN only by default, keeping the bundle a part "
                        "smaller)")  # fmt: skip
    p.add_argument("--worlds", type=int, default=4, help="worlds per scene on the CPU (default 4)")
    p.add_argument("--out", default=str(ROOT / ".dev" / "wcache.tgz"), help="archive to write")
    return p.parse_args(argv)


def cache_name(file_name: str, version: str) -> str | None:
    """Where a compiled file goes in the archive, ``wcache/<version>/<folder>/<file>``, the folder being the file's
    name less its suffixes (``wp_<module>_<hash>``: Warp's cache folder for the module, whose name may hold dots);
    None for what the device does not load (the generated .cu source)."""
    folder = re.fullmatch(r"(.+)\.(meta|sm\d+\.cubin|sm\d+\.ptx)", file_name)
    return f"wcache/{version}/{folder.group(1)}/{file_name}" if folder else None


def load_scene_modules(task: str, config: str, worlds: int) -> None:
    """Build the scene of ``config`` for ``task`` on the Warp CPU device and step it, so that Warp loads every
    module a physics step uses (the action layer is left out: it is torch)."""
    import torch

    from nap_newton.compose import load_train_cfg
    from nap_newton.envs.base import FrameEnv
    from nap_newton.envs.registry import get_task
    from nap_newton.paths import CONFIG_DIR

    cfg, task_cfg = load_train_cfg(task, CONFIG_DIR / config)
    scene = dataclasses.replace(cfg.env.scene, num_envs=worlds, device="cpu")
    env = FrameEnv(dataclasses.replace(cfg.env, scene=scene), get_task(task).task_cls, task_cfg)
    env.reset(torch.arange(worlds))
    for _ in range(3):
        env.step_frame(torch.zeros(worlds, 69))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import warp as wp
    import warp._src.context as wctx

    wp.config.log_level = wp.LOG_WARNING  # Warp 1.19: no banner, no module-load lines (its old `quiet` is gone)
    wp.init()
    for item in args.scenes:
        task, _, config = item.partition(":")
        if not config:
            print(f"--scenes: expected TASK:CONFIG, got {item!r}", file=sys.stderr)
            return 2
        t0 = time.monotonic()
        load_scene_modules(task, config, args.worlds)
        print(f"[precompile] {task} ({config}): scene built and stepped in {time.monotonic() - t0:.0f} s", flush=True)
    modules = [m for m in list(wctx.user_modules.values()) if getattr(m, "execs", None)]
    ptx_arch = min(args.arch, wctx.runtime.default_ptx_arch)
    version = Path(wp.config.kernel_cache_dir).name  # the cache's per-Warp-version folder, e.g. 1.19.0
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        for i, module in enumerate(modules):
            # one folder per module: Warp names the files after the module's cache folder (wp_<name>_<hash>)
            wp.compile_aot_module(module, arch=args.arch, module_dir=Path(tmp) / str(i), use_ptx=False)
            if args.ptx:
                wp.compile_aot_module(module, arch=ptx_arch, module_dir=Path(tmp) / str(i), use_ptx=True)
            if i % 10 == 9:
                print(f"[precompile] {i + 1}/{len(modules)} modules, {time.monotonic() - t0:.0f} s", flush=True)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with tarfile.open(args.out, "w:gz") as tar:
            for f in sorted(Path(tmp).glob("*/*")):
                # gpu_session.sh unpacks into .dev and points WARP_CACHE_PATH at .dev/wcache
                if (name := cache_name(f.name, version)) is not None:
                    tar.add(f, arcname=name)
    size = Path(args.out).stat().st_size / 1e6
    formats = f"sm_{args.arch} (CUBIN)" + (f" and compute_{ptx_arch} (PTX)" if args.ptx else "")
    print(f"[precompile] {len(modules)} modules for {formats} in {time.monotonic() - t0:.0f} s -> {args.out} "
          f"({size:.1f} MB)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
