"""One entry point for every motion format: path -> humanoid clip at 30 fps, grounded."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from nap_newton.motion.amass import load_amass
from nap_newton.motion.asf_amc import load_amc, load_asf
from nap_newton.motion.bvh import load_bvh
from nap_newton.motion.retarget import BoneMap, HumanoidClip, despike, ground, plant, resample, retarget_skeleton
from nap_newton.motion.skeleton import SkeletonMotion, check_speed, orient_up

SUFFIXES = (".amc", ".bvh", ".npz")


def guess_bone_map(joint_names: list[str]) -> str:
    if any(n.startswith("CC_Base_") for n in joint_names):
        return "character_creator"
    if "LeftUpLeg" in joint_names:
        return "cmu_bvh"
    raise ValueError("cannot tell the BVH rig from its joint names; pass a bone map (--bone-map)")


def find_asf(amc: Path) -> Path:
    """CMU layout: take NN_MM.amc next to its subject's NN.asf (or a single .asf in the folder)."""
    subject = amc.parent / f"{amc.stem.split('_')[0]}.asf"
    if subject.is_file():
        return subject
    found = sorted(amc.parent.glob("*.asf"))
    if len(found) == 1:
        return found[0]
    raise FileNotFoundError(f"{amc}: no skeleton {subject.name} beside it (pass the .asf explicitly)")


def drop_bind_frame(motion: SkeletonMotion, jump_m: float = 0.5) -> SkeletonMotion:
    """Some exports open with the rig's bind pose somewhere else: a first frame from which every joint jumps
    more than ``jump_m`` by the next one. That frame is removed, and the removal is printed and recorded."""
    if len(motion.positions) > 2:
        jump = np.linalg.norm(motion.positions[1] - motion.positions[0], axis=-1).min()
        if jump > jump_m:
            print(
                f"[motion] {motion.source}: frame 0 is a separate pose (every joint jumps >= {jump:.2f} m to "
                "frame 1); dropped it"
            )
            motion.positions = motion.positions[1:]
            motion.meta["dropped_bind_frame"] = True
    return motion


def load_motion(
    path: str | Path,
    bone_map: str | Path | None = None,
    asf: str | Path | None = None,
    fps: float = 30.0,
    description: str = "",
    plant_feet: bool = True,
) -> HumanoidClip:
    """A motion file as a humanoid clip at ``fps``: retargeted, resampled, its rotation spikes bridged
    (``retarget.despike``), grounded and, with ``plant_feet``, its stance feet planted (``retarget.plant``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        clip = load_amass(path, description)
    elif suffix == ".amc":
        skel = load_asf(asf or find_asf(path))
        bm = BoneMap.load(bone_map or "cmu_asf")
        motion = load_amc(path, skel, bm.up, bm.forward, description=description)
        check_speed(path, motion.positions[:, 0], motion.fps, "root translation")
        clip = retarget_skeleton(motion, bm)
    elif suffix == ".bvh":
        guessed = bone_map is None
        if guessed:
            from nap_newton.motion.bvh import _parse_hierarchy

            joints, _ = _parse_hierarchy(path.read_text(errors="replace").splitlines(), path)
            bone_map = guess_bone_map([j.name for j in joints])
        bm = BoneMap.load(bone_map)
        if guessed:  # say so in any error: the user named no map, and may not know one was chosen
            bm = dataclasses.replace(bm, name=f"{bm.name}, guessed from the joint names")
        auto = bm.up == "auto"
        motion = load_bvh(path, bm.unit_scale, "+z" if auto else bm.up, "+x" if auto else bm.forward, description)
        if auto:
            motion = orient_up(motion, bm.joints["Head"], [bm.joints["L_Ankle"], bm.joints["R_Ankle"]])
        motion = drop_bind_frame(motion)
        check_speed(path, motion.positions[:, 0], motion.fps, "root translation")
        clip = retarget_skeleton(motion, bm)
    else:
        raise ValueError(f"{path}: unknown motion format '{suffix}' (known: {', '.join(SUFFIXES)})")
    clip = ground(despike(resample(clip, fps)))
    return plant(clip) if plant_feet else clip


def cmu_descriptions(index_csv: str | Path) -> dict[str, str]:
    """CMU take id ("02_01", "006_01") -> description, from the database's index CSV."""
    out: dict[str, str] = {}
    with open(index_csv, newline="") as f:
        for row in csv.DictReader(f):
            try:
                s, t = int(row["Subject"]), int(row["Trial #"])
            except (KeyError, ValueError):
                continue
            desc = row.get("Motion Description", "").strip()
            out[f"{s:02d}_{t:02d}"] = desc
            out[f"{s:03d}_{t:02d}"] = desc
    return out


def library_of_files(files: list[str | Path], path: str | Path) -> Path:
    """Motion files (any format ``load_motion`` reads) written as one library at ``path``: how held-out files
    are evaluated as a set of their own."""
    from nap_newton.motion.library import save_library

    save_library([load_motion(f) for f in files], path)
    return Path(path)
