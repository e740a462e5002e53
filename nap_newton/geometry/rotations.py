"""Batched rotation math in torch. Quaternions are (x, y, z, w), the convention of Warp and Newton.

All functions broadcast over leading dimensions and never leave the input's device or dtype.
"""

from __future__ import annotations

import torch


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b (apply b first, then a)."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        dim=-1,
    )


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    return torch.cat((-q[..., :3], q[..., 3:]), dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v by unit quaternions q (Rodrigues form, no matrix)."""
    xyz, w = q[..., :3], q[..., 3:]
    t = 2.0 * torch.cross(xyz.expand_as(v), v, dim=-1)
    return v + w * t + torch.cross(xyz.expand_as(v), t, dim=-1)


def quat_rotate_inv(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return quat_rotate(quat_conj(q), v)


def quat_from_axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """axis (..., 3) unit, angle (...) radians."""
    half = 0.5 * angle.unsqueeze(-1)
    return torch.cat((axis * torch.sin(half), torch.cos(half)), dim=-1)


def quat_normalize(q: torch.Tensor) -> torch.Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-9)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) -> (..., 3, 3)."""
    x, y, z, w = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    # fmt: off
    return torch.stack(
        (
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ),
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)
    # fmt: on


def quat_to_tan_norm(q: torch.Tensor) -> torch.Tensor:
    """Two columns of the rotation matrix, the rotated x ("tangent") and z ("normal") axes: (..., 6).

    PHC's proprioception encodes body rotations this way because it is continuous, unlike a quaternion.
    """
    ref_tan = torch.zeros_like(q[..., :3])
    ref_tan[..., 0] = 1.0
    ref_norm = torch.zeros_like(q[..., :3])
    ref_norm[..., 2] = 1.0
    return torch.cat((quat_rotate(q, ref_tan), quat_rotate(q, ref_norm)), dim=-1)


def quat_to_6d(q: torch.Tensor) -> torch.Tensor:
    """The first two columns of the rotation matrix (Zhou et al. 6-D), flattened column-wise: (..., 6)."""
    m = quat_to_matrix(q)
    return torch.cat((m[..., :, 0], m[..., :, 1]), dim=-1)


def matrix_from_6d(d6: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3): the inverse of ``quat_to_6d`` (its two columns, Gram-Schmidt, their cross
    product); differentiable, so a cost on a predicted pose can reach its 6-D features."""
    a, b = d6[..., :3], d6[..., 3:6]
    x = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    return torch.stack((x, y, torch.cross(x, y, dim=-1)), dim=-1)


def heading_angle(q: torch.Tensor) -> torch.Tensor:
    """Yaw of the rotated x axis projected on the ground plane (Z up)."""
    fwd = quat_rotate(q, torch.tensor([1.0, 0.0, 0.0], device=q.device, dtype=q.dtype).expand(*q.shape[:-1], 3))
    return torch.atan2(fwd[..., 1], fwd[..., 0])


def yaw_quat(angle: torch.Tensor) -> torch.Tensor:
    """Rotation about +Z by ``angle``."""
    z = torch.zeros_like(angle)
    half = 0.5 * angle
    return torch.stack((z, z, torch.sin(half), torch.cos(half)), dim=-1)


def euler_xyz_to_quat(angles: torch.Tensor) -> torch.Tensor:
    """Intrinsic X-then-Y-then-Z rotation, R = Rx(a) Ry(b) Rz(c): three hinges in a chain, as MuJoCo and
    Newton's D6 joint compose their angular axes. angles (..., 3) -> (..., 4)."""
    a, b, c = angles.unbind(-1)
    z = torch.zeros_like(a)
    qx = torch.stack((torch.sin(a / 2), z, z, torch.cos(a / 2)), -1)
    qy = torch.stack((z, torch.sin(b / 2), z, torch.cos(b / 2)), -1)
    qz = torch.stack((z, z, torch.sin(c / 2), torch.cos(c / 2)), -1)
    return quat_mul(quat_mul(qx, qy), qz)


def quat_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """Rotation vector (axis * angle) of q, with the angle in [0, pi]."""
    q = torch.where(q[..., 3:] < 0, -q, q)
    s = q[..., :3].norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., 3:])
    scale = torch.where(s > 1e-8, angle / s.clamp_min(1e-12), torch.full_like(s, 2.0))
    return q[..., :3] * scale


def quat_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angle (rad) of the rotation from unit quaternion ``a`` to ``b``, whichever signs they carry."""
    return 2 * torch.acos((a * b).sum(-1).abs().clamp(max=1.0))


def quat_slerp(q0: torch.Tensor, q1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Shortest-path spherical interpolation; ``t`` broadcasts as (..., 1)."""
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    s = torch.sin(theta)
    small = s < 1e-6
    safe = torch.where(small, torch.ones_like(s), s)
    w0 = torch.where(small, 1 - t, torch.sin((1 - t) * theta) / safe)
    w1 = torch.where(small, t, torch.sin(t * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)
