"""Batched forward kinematics of a kinematic tree whose body frames sit at the joints (torch)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from nap_newton.geometry.rotations import quat_mul, quat_rotate


def forward_kinematics(
    parents: Sequence[int],
    offsets: torch.Tensor,
    root_pos: torch.Tensor,
    root_rot: torch.Tensor,
    local_rots: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """World body positions and rotations from a root transform and per-joint local rotations.

    Args:
        parents: parent index per body, -1 for the root; parents precede children (depth- or breadth-first).
        offsets: (B, 3) joint position of each body in its parent's frame (row 0 unused).
        root_pos: (..., 3); root_rot: (..., 4) xyzw.
        local_rots: (..., B - 1, 4) rotation of each non-root body relative to its parent.

    Returns:
        positions (..., B, 3) and rotations (..., B, 4).
    """
    offsets = offsets.to(root_pos)
    pos: list[torch.Tensor] = [root_pos]
    rot: list[torch.Tensor] = [root_rot]
    for i in range(1, len(parents)):
        p = parents[i]
        pos.append(pos[p] + quat_rotate(rot[p], offsets[i].expand_as(root_pos)))
        rot.append(quat_mul(rot[p], local_rots[..., i - 1, :]))
    return torch.stack(pos, dim=-2), torch.stack(rot, dim=-2)


def forward_kinematics_matrices(
    parents: Sequence[int],
    offsets: torch.Tensor,
    root_pos: torch.Tensor,
    root_mat: torch.Tensor,
    local_mats: torch.Tensor,
) -> torch.Tensor:
    """World body positions (..., B, 3) from a root position (..., 3), root rotation matrix (..., 3, 3) and
    per-joint local rotation matrices (..., B - 1, 3, 3): ``forward_kinematics`` for poses given as matrices
    (e.g. decoded from 6-D features), differentiable throughout."""
    offsets = offsets.to(root_pos)
    pos: list[torch.Tensor] = [root_pos]
    mat: list[torch.Tensor] = [root_mat]
    for i in range(1, len(parents)):
        p = parents[i]
        pos.append(pos[p] + (mat[p] @ offsets[i].expand_as(root_pos)[..., None])[..., 0])
        mat.append(mat[p] @ local_mats[..., i - 1, :, :])
    return torch.stack(pos, dim=-2)
