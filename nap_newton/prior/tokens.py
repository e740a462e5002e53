"""Tokens of the diffusion prior, one layout for the dataset, training and the sampler (docs/state_layouts.md).

A token is x_t = [z_t, s_{t+1}]: the latent that produced a frame and the compact state after it (222 numbers,
``humanoid.features.compact_state``), 254 numbers, canonicalised to the window's first token (its state's root
ground projection at the origin, heading along +y) and z-scored per dimension with the dataset's statistics.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from nap_newton.humanoid.features import COMPACT_STATE_DIM, canonical_frame, compact_state

LATENT_DIM = 32
TOKEN_DIM = LATENT_DIM + COMPACT_STATE_DIM  # 254
Z = slice(0, LATENT_DIM)
STATE = slice(LATENT_DIM, TOKEN_DIM)
# feature groups of the token, for per-group errors
GROUPS: dict[str, slice] = {
    "latent": Z,
    "root_pos": slice(32, 35),
    "root_rot6d": slice(35, 41),
    "root_lin_vel": slice(41, 44),
    "root_ang_vel": slice(44, 47),
    "joint_rot6d": slice(47, 185),
    "joint_vel": slice(185, 254),
}


@dataclass
class RawFrames:
    """Per-frame simulator state in the world frame, any leading shape (..., T): what the dataset stores and the
    NaP layer keeps as history."""

    root_pos: torch.Tensor  # (..., T, 3)
    root_rot: torch.Tensor  # (..., T, 4) xyzw
    root_lin_vel: torch.Tensor  # (..., T, 3)
    root_ang_vel: torch.Tensor  # (..., T, 3)
    dof_pos: torch.Tensor  # (..., T, 69)
    dof_vel: torch.Tensor  # (..., T, 69)


# One frame record, the dataset's and the NaP history's unit (docs/state_layouts.md): the latent executed, then
# the world-frame state after it (RawFrames' fields, in their order), with each field's width.
STATE_FIELDS: dict[str, int] = {"root_pos": 3, "root_rot": 4, "root_lin_vel": 3, "root_ang_vel": 3, "dof_pos": 69,
                                "dof_vel": 69}  # fmt: skip
FRAME_FIELDS: dict[str, int] = {"z": LATENT_DIM, **STATE_FIELDS}
FRAME_DIM = sum(FRAME_FIELDS.values())  # 183
assert tuple(f.name for f in dataclasses.fields(RawFrames)) == tuple(STATE_FIELDS)


def state_record(source: Any) -> dict[str, torch.Tensor]:
    """The state fields of a frame record read off anything that holds them by name (the simulator's scene)."""
    return {k: getattr(source, k) for k in STATE_FIELDS}


def raw_frames(record: Mapping[str, torch.Tensor]) -> RawFrames:
    """A frame record's (or a batch of records') state fields as ``RawFrames``."""
    return RawFrames(**{k: record[k] for k in STATE_FIELDS})


def record_tokens(record: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """Raw tokens (..., T, 254) of frame records (..., T): ``tokens(z, states)``."""
    return tokens(record["z"], raw_frames(record))


def canonical_states(frames: RawFrames) -> torch.Tensor:
    """(..., T, 222) compact states of a window, all in the canonical frame of its first frame: invariant to a
    translation and a yaw of the whole window in the world."""
    origin, to_canon = canonical_frame(frames.root_pos[..., 0, :], frames.root_rot[..., 0, :])
    return compact_state(
        frames.root_pos,
        frames.root_rot,
        frames.root_lin_vel,
        frames.root_ang_vel,
        frames.dof_pos,
        frames.dof_vel,
        origin[..., None, :],
        to_canon[..., None, :],
    )


def tokens(z: torch.Tensor, frames: RawFrames) -> torch.Tensor:
    """Raw tokens (..., T, 254) = [z_t, canonical s_{t+1}] from latents (..., T, 32) and the states after them."""
    return torch.cat((z, canonical_states(frames)), dim=-1)


class TokenStats(torch.nn.Module):
    """Per-dimension mean and std of raw tokens over the training windows (z and s alike), as buffers so a
    prior checkpoint carries them."""

    def __init__(self, mean: torch.Tensor | None = None, std: torch.Tensor | None = None) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(TOKEN_DIM) if mean is None else mean.float())
        self.register_buffer("std", torch.ones(TOKEN_DIM) if std is None else std.float().clamp_min(1e-4))

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean
