"""Feature functions: sizes, layouts and the invariances the policies rely on."""

from __future__ import annotations

import math

import torch

from nap_newton.geometry.rotations import (
    euler_xyz_to_quat,
    quat_mul,
    quat_rotate,
    quat_to_axis_angle,
    quat_to_matrix,
    yaw_quat,
)
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import (
    COMPACT_STATE_DIM,
    PROPRIO_DIM,
    canonical_frame,
    compact_state,
    humanoid_fk,
    proprioception,
)


def _state(n: int, gen: torch.Generator):
    dof = 0.5 * torch.randn(n, spec.NUM_DOFS, generator=gen)
    rot = euler_xyz_to_quat(0.3 * torch.randn(n, 3, generator=gen))
    pos = torch.randn(n, 3, generator=gen)
    bpos, brot = humanoid_fk(pos, rot, dof)
    lin, ang = torch.randn(n, 24, 3, generator=gen), torch.randn(n, 24, 3, generator=gen)
    return pos, rot, dof, bpos, brot, lin, ang


def test_known_rotation_gives_known_positions():
    """Bending the left elbow 90 deg about Z moves the wrist from along +y to along -x of the elbow."""
    dof = torch.zeros(1, spec.NUM_DOFS)
    elbow = spec.BODY_NAMES.index("L_Elbow")
    dof[0, 3 * (elbow - 1) + 2] = math.pi / 2
    pos, _ = humanoid_fk(torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 0.0, 1.0]]), dof)
    off = torch.tensor(spec.OFFSETS[elbow + 1], dtype=torch.float32)
    expect = pos[0, elbow] + torch.stack((-off[1], off[0], off[2]))
    torch.testing.assert_close(pos[0, elbow + 1], expect, atol=1e-6, rtol=0)


def test_euler_matches_matrix_product():
    a = torch.tensor([[0.3, -0.7, 1.1]])

    def rx(t):
        return torch.tensor([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])

    def ry(t):
        return torch.tensor([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])

    def rz(t):
        return torch.tensor([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])

    ref = rx(0.3) @ ry(-0.7) @ rz(1.1)
    torch.testing.assert_close(quat_to_matrix(euler_xyz_to_quat(a))[0], ref.float(), atol=1e-6, rtol=0)
    torch.testing.assert_close(
        quat_to_axis_angle(euler_xyz_to_quat(torch.tensor([[0.0, 0.0, 1.0]]))), torch.tensor([[0.0, 0.0, 1.0]])
    )


def test_proprioception_layout_and_heading_invariance():
    gen = torch.Generator().manual_seed(0)
    _pos, _rot, _dof, bpos, brot, lin, ang = _state(3, gen)
    p = proprioception(bpos, brot, lin, ang)
    assert p.shape == (3, PROPRIO_DIM) == (3, 358)
    torch.testing.assert_close(p[:, 0], bpos[:, 0, 2])
    # turning and shifting the whole character on the ground plane changes nothing
    q = yaw_quat(torch.tensor([1.3, -2.0, 0.4]))[:, None].expand(3, 24, 4)
    shift = torch.tensor([2.0, -1.0, 0.0])
    p2 = proprioception(quat_rotate(q, bpos) + shift, quat_mul(q, brot), quat_rotate(q, lin), quat_rotate(q, ang))
    torch.testing.assert_close(p2, p, atol=2e-5, rtol=0)


def test_compact_state_layout_and_canonicalisation():
    gen = torch.Generator().manual_seed(1)
    pos, rot, dof, *_ = _state(2, gen)
    lin, ang, dvel = (
        torch.randn(2, 3, generator=gen),
        torch.randn(2, 3, generator=gen),
        torch.randn(2, 69, generator=gen),
    )
    origin, to_canon = canonical_frame(pos, rot)
    s = compact_state(pos, rot, lin, ang, dof, dvel, origin, to_canon)
    assert s.shape == (2, COMPACT_STATE_DIM) == (2, 222)
    # the window's first frame sits above the origin, facing +y
    torch.testing.assert_close(s[:, 0:2], torch.zeros(2, 2), atol=1e-6, rtol=0)
    torch.testing.assert_close(s[:, 2], pos[:, 2])
    fwd = s[:, 3:6]  # first rotation column = the rotated x axis (the character's forward)
    assert (fwd[:, 0].abs() < 1e-5).all() and (fwd[:, 1] > 0).all()
    torch.testing.assert_close(s[:, 153:], dvel)
    # yaw + translation of the whole window leaves the compact state unchanged
    q = yaw_quat(torch.tensor([0.7, -1.9]))
    pos2, rot2 = quat_rotate(q, pos) + torch.tensor([3.0, 1.0, 0.0]), quat_mul(q, rot)
    o2, c2 = canonical_frame(pos2, rot2)
    s2 = compact_state(pos2, rot2, quat_rotate(q, lin), quat_rotate(q, ang), dof, dvel, o2, c2)
    torch.testing.assert_close(s2, s, atol=2e-5, rtol=0)
