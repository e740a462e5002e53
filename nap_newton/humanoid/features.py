"""Batched torch features of the humanoid: FK from joint angles, proprioception, compact state, ground clearance.

Pure torch over the spec: works on simulator state, on motion-library frames and inside the prior alike.

Proprioception (358, PHC / PULSE / UniPhys layout), all in the heading frame (yaw-only inverse of the root):
    [0]        root height
    [1:70]     positions of the 23 non-root bodies relative to the root (23 x 3)
    [70:214]   rotations of all 24 bodies as tan-norm (24 x 6: rotated x axis, rotated z axis)
    [214:286]  linear velocities of all 24 bodies (24 x 3)
    [286:358]  angular velocities of all 24 bodies (24 x 3)

Compact state (222, this project's version of the paper's "224-d" state; see docs/state_layouts.md):
    [0:3]      root position in the canonical frame
    [3:9]      root orientation in the canonical frame, 6-D (first two matrix columns)
    [9:12]     root linear velocity in the canonical frame
    [12:15]    root angular velocity in the canonical frame
    [15:153]   23 local joint rotations (parent-relative), 6-D each
    [153:222]  69 hinge angular velocities (X/Y/Z per joint, rad/s)
The canonical frame sits at the ground projection of the root in the window's first frame and is rotated
(about Z) so that the character's heading there points along +y, as the paper canonicalises.
"""

from __future__ import annotations

import math

import torch

from nap_newton.geometry.kinematics import forward_kinematics
from nap_newton.geometry.rotations import (
    euler_xyz_to_quat,
    heading_angle,
    quat_conj,
    quat_mul,
    quat_rotate,
    quat_to_6d,
    quat_to_tan_norm,
    yaw_quat,
)
from nap_newton.humanoid import spec

PROPRIO_DIM = 1 + 3 * (spec.NUM_BODIES - 1) + 6 * spec.NUM_BODIES + 3 * spec.NUM_BODIES * 2  # 358
COMPACT_STATE_DIM = 3 + 6 + 3 + 3 + 6 * spec.NUM_JOINTS + spec.NUM_DOFS  # 222


def local_rotations(dof_pos: torch.Tensor) -> torch.Tensor:
    """(..., 69) hinge angles -> (..., 23, 4) parent-relative joint rotations (R = Rx Ry Rz)."""
    return euler_xyz_to_quat(dof_pos.reshape(*dof_pos.shape[:-1], spec.NUM_JOINTS, 3))


def humanoid_fk(
    root_pos: torch.Tensor, root_rot: torch.Tensor, dof_pos: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Body frame positions (..., 24, 3) and rotations (..., 24, 4) of the humanoid, depth-first order."""
    offsets = torch.as_tensor(spec.OFFSETS, dtype=root_pos.dtype, device=root_pos.device)
    return forward_kinematics(spec.PARENTS, offsets, root_pos, root_rot, local_rotations(dof_pos))


def humanoid_velocities(
    root_rot: torch.Tensor,
    dof_pos: torch.Tensor,
    root_com_vel: torch.Tensor,
    root_ang_vel: torch.Tensor,
    dof_vel: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Body centre-of-mass linear velocities (..., 24, 3) and angular velocities (..., 24, 3), world frame, from
    the free root's velocity (its centre of mass, as the simulator's root joint holds it) and the hinge rates:
    the velocities the simulator reports for that state. Each D6 joint turns by Rx(a) Ry(b) Rz(c), so its
    relative angular velocity is a' x + b' Rx(a) y + c' Rx(a) Ry(b) z in the parent's frame."""
    lead = root_rot.shape[:-1]
    pos, rot = humanoid_fk(torch.zeros(*lead, 3, dtype=root_rot.dtype, device=root_rot.device), root_rot, dof_pos)
    com = torch.as_tensor(spec.body_com_offsets(), dtype=root_rot.dtype, device=root_rot.device)
    angles = dof_pos.reshape(*lead, spec.NUM_JOINTS, 3)
    rates = dof_vel.reshape(*lead, spec.NUM_JOINTS, 3)
    a, b = angles[..., 0], angles[..., 1]
    zero = torch.zeros_like(a)
    qx = torch.stack((torch.sin(a / 2), zero, zero, torch.cos(a / 2)), -1)
    qxy = quat_mul(qx, torch.stack((zero, torch.sin(b / 2), zero, torch.cos(b / 2)), -1))
    ex, ey, ez = (torch.eye(3, dtype=root_rot.dtype, device=root_rot.device)[i].expand_as(rates[..., 0, :])
                  for i in range(3))  # fmt: skip
    ang = [root_ang_vel]
    lin_origin = [
        root_com_vel - torch.cross(root_ang_vel, quat_rotate(rot[..., 0, :], com[0].expand_as(root_com_vel)), dim=-1)
    ]
    for i in range(1, spec.NUM_BODIES):
        p, j = spec.PARENTS[i], i - 1
        rel = (
            rates[..., j, 0:1] * ex
            + rates[..., j, 1:2] * quat_rotate(qx[..., j, :], ey)
            + rates[..., j, 2:3] * quat_rotate(qxy[..., j, :], ez)
        )
        ang.append(ang[p] + quat_rotate(rot[..., p, :], rel))
        lin_origin.append(lin_origin[p] + torch.cross(ang[p], pos[..., i, :] - pos[..., p, :], dim=-1))
    w = torch.stack(ang, dim=-2)
    v = torch.stack(lin_origin, dim=-2) + torch.cross(w, quat_rotate(rot, com.expand_as(pos)), dim=-1)
    return v, w


def proprioception(
    body_pos: torch.Tensor, body_rot: torch.Tensor, body_lin_vel: torch.Tensor, body_ang_vel: torch.Tensor
) -> torch.Tensor:
    """(N, 24, *) body states -> (N, 358) PHC-style proprioception (layout in the module docstring)."""
    n, b = body_pos.shape[:2]
    root_pos, root_rot = body_pos[:, 0], body_rot[:, 0]
    heading_inv = yaw_quat(-heading_angle(root_rot))[:, None, :].expand(n, b, 4)
    rel = quat_rotate(heading_inv[:, 1:], body_pos[:, 1:] - root_pos[:, None])
    rot = quat_to_tan_norm(quat_mul(heading_inv, body_rot))
    lin = quat_rotate(heading_inv, body_lin_vel)
    ang = quat_rotate(heading_inv, body_ang_vel)
    return torch.cat(
        (root_pos[:, 2:3], rel.reshape(n, -1), rot.reshape(n, -1), lin.reshape(n, -1), ang.reshape(n, -1)), dim=-1
    )


def canonical_frame(root_pos: torch.Tensor, root_rot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Origin (ground projection of the root) and the yaw rotation that maps world vectors into the canonical
    frame, where the character's heading points along +y."""
    origin = root_pos.clone()
    origin[..., 2] = 0.0
    to_canon = yaw_quat(math.pi / 2 - heading_angle(root_rot))
    return origin, to_canon


def compact_state(
    root_pos: torch.Tensor,
    root_rot: torch.Tensor,
    root_lin_vel: torch.Tensor,
    root_ang_vel: torch.Tensor,
    dof_pos: torch.Tensor,
    dof_vel: torch.Tensor,
    origin: torch.Tensor,
    to_canon: torch.Tensor,
) -> torch.Tensor:
    """(..., 222) compact state of a frame expressed in a canonical frame (``canonical_frame`` of the
    window's first frame). Inputs share their leading shape; ``origin``/``to_canon`` broadcast."""
    pos = quat_rotate(to_canon, root_pos - origin)
    rot6 = quat_to_6d(quat_mul(to_canon, root_rot))
    lin = quat_rotate(to_canon, root_lin_vel)
    ang = quat_rotate(to_canon, root_ang_vel)
    joints = quat_to_6d(local_rotations(dof_pos)).flatten(-2)
    return torch.cat((pos, rot6, lin, ang, joints, dof_vel), dim=-1)


def _geom_tables(device: torch.device, dtype: torch.dtype) -> dict[str, torch.Tensor]:
    """Per-body geom numbers as tensors: capsule end points and radius, box centre and half extents."""
    cap_idx, cap_p0, cap_p1, cap_r, box_idx, box_c, box_h = [], [], [], [], [], [], []
    for i, b in enumerate(spec.BODIES):
        if isinstance(b.geom, spec.Capsule):
            cap_idx.append(i)
            cap_p0.append(b.geom.p0)
            cap_p1.append(b.geom.p1)
            cap_r.append(b.geom.radius)
        else:
            box_idx.append(i)
            box_c.append(b.geom.center)
            box_h.append(b.geom.half)

    def t(x: list, dt: torch.dtype = dtype) -> torch.Tensor:
        return torch.tensor(x, device=device, dtype=dt)

    return {
        "cap_idx": t(cap_idx, torch.long),
        "cap_p0": t(cap_p0),
        "cap_p1": t(cap_p1),
        "cap_r": t(cap_r),
        "box_idx": t(box_idx, torch.long),
        "box_c": t(box_c),
        "box_h": t(box_h),
    }


_GEOM_CACHE: dict[tuple[torch.device, torch.dtype], dict[str, torch.Tensor]] = {}


def lowest_points(body_pos: torch.Tensor, body_rot: torch.Tensor) -> torch.Tensor:
    """Lowest world z of each body's geom, (N, 24). Exact for the capsules and boxes of the spec."""
    key = (body_pos.device, body_pos.dtype)
    if key not in _GEOM_CACHE:
        _GEOM_CACHE[key] = _geom_tables(*key)
    g = _GEOM_CACHE[key]
    out = torch.empty(body_pos.shape[:-1], device=body_pos.device, dtype=body_pos.dtype)
    ci = g["cap_idx"]
    pc, rc = body_pos[:, ci], body_rot[:, ci]
    z0 = (pc + quat_rotate(rc, g["cap_p0"].expand_as(pc)))[..., 2]
    z1 = (pc + quat_rotate(rc, g["cap_p1"].expand_as(pc)))[..., 2]
    out[:, ci] = torch.minimum(z0, z1) - g["cap_r"]
    bi = g["box_idx"]
    pb, rb = body_pos[:, bi], body_rot[:, bi]
    centre_z = (pb + quat_rotate(rb, g["box_c"].expand_as(pb)))[..., 2]
    # z extent of an oriented box: sum_j |R[2, j]| * h_j, with R[2, :] the world z row.
    inv = quat_conj(rb)
    world_z_in_body = quat_rotate(inv, torch.zeros_like(pb).index_fill_(-1, torch.tensor([2], device=pb.device), 1.0))
    out[:, bi] = centre_z - (world_z_in_body.abs() * g["box_h"]).sum(-1)
    return out
