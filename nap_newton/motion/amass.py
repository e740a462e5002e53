"""AMASS npz reader (SMPL / SMPL-H / SMPL-X body parameters): ``poses``, ``trans``, ``mocap_framerate``."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from nap_newton.motion.retarget import HumanoidClip, from_smpl
from nap_newton.motion.skeleton import MotionFormatError, check_speed


def load_amass(path: str | Path, description: str = "") -> HumanoidClip:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no AMASS file at {path}")
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile) as e:
        raise MotionFormatError(path, "file", f"not a readable npz archive ({e})") from None
    with data:
        for key in ("poses", "trans"):
            if key not in data.files:
                raise MotionFormatError(path, key, f"missing array (found: {', '.join(data.files) or 'none'})")
        fps_key = next((k for k in ("mocap_framerate", "mocap_frame_rate") if k in data.files), None)
        if fps_key is None:
            raise MotionFormatError(path, "mocap_framerate", "missing frame rate")
        poses, trans, fps = (
            np.asarray(data["poses"], np.float64),
            np.asarray(data["trans"], np.float64),
            float(data[fps_key]),
        )
    if poses.ndim != 2 or poses.shape[1] < 66 or poses.shape[1] % 3:
        raise MotionFormatError(path, "poses", f"expected (T, 3*J) with J >= 22, got shape {poses.shape}")
    if trans.shape != (len(poses), 3):
        raise MotionFormatError(path, "trans", f"expected shape ({len(poses)}, 3), got {trans.shape}")
    if not np.isfinite(poses).all() or not np.isfinite(trans).all():
        raise MotionFormatError(path, "poses", "contains NaN or inf")
    if fps <= 0:
        raise MotionFormatError(path, fps_key, f"must be positive, got {fps}")
    check_speed(path, trans, fps, "trans")
    return from_smpl(poses, trans, fps, str(path), description)
