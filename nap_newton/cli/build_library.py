"""Build a motion library from motion files or folders (AMASS .npz, CMU .amc with its .asf, .bvh).

Every clip is retargeted onto the humanoid, resampled to 30 fps, grounded and given its foot contacts (standing
feet on the floor and planted, swing feet clear of it; --no-plant skips that). Files load in parallel processes
(--workers). A file that fails stops the build with a message naming it, unless --skip-bad is given; skipped
files are then listed in the summary.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from pathlib import Path

from nap_newton.cli.args import positive_float, positive_int, writable_file
from nap_newton.cli.errors import command, error_exit
from nap_newton.motion.loaders import SUFFIXES, cmu_descriptions, load_motion


def find_files(sources: list[str]) -> list[Path]:
    files: list[Path] = []
    for s in sources:
        p = Path(s)
        if p.is_dir():
            files += sorted(f for f in p.rglob("*") if f.suffix.lower() in SUFFIXES)
        elif p.is_file():
            files.append(p)
        else:
            raise FileNotFoundError(f"no such file or folder: {s}")
    if not files:
        raise FileNotFoundError(f"no motion files ({', '.join(SUFFIXES)}) under {', '.join(sources)}")
    return files


def progress(i: int, n: int, name: str, t0: float) -> None:
    width = 30
    done = int(width * i / n)
    eta = (time.monotonic() - t0) / max(i, 1) * (n - i)
    sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {i}/{n} {name[:40]:<40} eta {eta:4.0f}s")
    sys.stderr.flush()


def speed_histogram(lib, bins=(0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, float("inf"))) -> str:
    import numpy as np

    v = np.linalg.norm(lib.frames["body_lin_vel"][:, 0, :2].cpu().numpy(), axis=-1)
    counts, _ = np.histogram(v, bins=bins)
    lines = []
    for lo, hi, c in zip(bins[:-1], bins[1:], counts, strict=True):
        bar = "#" * int(40 * c / max(counts.max(), 1))
        lines.append(f"  {lo:4.2f}-{hi:<4.2f} m/s {100 * c / len(v):5.1f}% {bar}")
    return "\n".join(lines)


def _load(job: tuple) -> tuple[object, str | None]:
    """One file -> (clip, None) or (None, the error naming it); runs in a worker process."""
    import torch

    from nap_newton.motion.skeleton import MotionFormatError

    torch.set_num_threads(1)
    f, bone_map, fps, description, plant = job
    try:
        return load_motion(f, bone_map=bone_map, fps=fps, description=description, plant_feet=plant), None
    except (MotionFormatError, ValueError, FileNotFoundError) as e:
        return None, str(e)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("sources", nargs="+", help="motion files or folders (searched recursively)")
    p.add_argument("--out", type=writable_file, required=True, help="library file to write (.npz)")
    p.add_argument("--bone-map", default=None, help="BVH/ASF bone map: a shipped name or a YAML path")
    p.add_argument("--mirror", action="store_true", help="also add the left-right mirror of every clip")
    p.add_argument("--fps", type=positive_float, default=30.0)
    p.add_argument(
        "--index",
        default=None,
        help="CMU index CSV for descriptions (default: cmu_index.csv found next to or above the sources)",
    )
    p.add_argument("--skip-bad", action="store_true", help="skip files that fail to load (listed at the end)")
    p.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    p.add_argument(
        "--no-plant", action="store_true", help="skip the contact clean-up (feet on the floor, lifted, planted)"
    )
    return p.parse_args(argv)


def _index(args: argparse.Namespace, files: list[Path]) -> Path | None:
    """--index, else a cmu_index.csv next to or above the first source."""
    if args.index:
        return Path(args.index)
    return next((q / "cmu_index.csv" for f in files[:1] for q in [f.parent, *f.parents]
                 if (q / "cmu_index.csv").is_file()), None)  # fmt: skip


def _load_all(args: argparse.Namespace, files: list[Path], desc: dict[str, str], t0: float):
    """Every file loaded on ``--workers`` processes, in order: (clips, skipped files with their reasons). A file
    that fails ends the build (``ValueError``) unless --skip-bad."""
    from nap_newton.motion.retarget import mirror

    clips, skipped = [], []
    jobs = [(f, args.bone_map, args.fps, desc.get(f.stem, ""), not args.no_plant) for f in files]
    workers = min(args.workers, len(files))
    with ProcessPoolExecutor(workers) if workers > 1 else nullcontext() as pool:
        results = pool.map(_load, jobs, chunksize=2) if pool is not None else map(_load, jobs)
        for i, (f, (clip, err)) in enumerate(zip(files, results, strict=True)):
            progress(i, len(files), f.name, t0)
            if err is not None:
                if not args.skip_bad:
                    sys.stderr.write("\n")
                    if pool is not None:
                        pool.shutdown(cancel_futures=True)
                    raise ValueError(err)
                skipped.append((f, err))
                continue
            clips.append(clip)
            if args.mirror:
                clips.append(mirror(clip))
    progress(len(files), len(files), "done", t0)
    sys.stderr.write("\n")
    return clips, skipped


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.motion.library import MotionLibrary, save_library

    files = find_files(args.sources)
    index = _index(args, files)
    t0 = time.monotonic()
    clips, skipped = _load_all(args, files, cmu_descriptions(index) if index else {}, t0)
    if not clips:
        return error_exit("no clip loaded")
    save_library(clips, args.out)
    lib = MotionLibrary(args.out)
    print(f"wrote {args.out}: {lib.num_clips} clips from {len(files) - len(skipped)} files, "
          f"{lib.total_duration / 60:.1f} min at {args.fps:g} fps ({time.monotonic() - t0:.0f} s)")  # fmt: skip
    print("root horizontal speed over all frames:")
    print(speed_histogram(lib))
    if skipped:
        print(f"skipped {len(skipped)} files:")
        for f, e in skipped:
            print(f"  {f}: {e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
