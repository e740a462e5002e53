"""The built humanoid matches ../shared/specs/smpl_humanoid.md."""

from __future__ import annotations

import math

import newton
import numpy as np
import pytest

from nap_newton.humanoid import spec
from nap_newton.humanoid.builder import HumanoidBuildCfg, add_humanoid


def _build(cfg: HumanoidBuildCfg | None = None) -> newton.ModelBuilder:
    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    add_humanoid(b, cfg)
    return b


def test_counts_and_mass():
    b = _build()
    assert b.body_count == 24
    assert b.joint_count == 24  # free root + 23 D6
    assert b.joint_dof_count == 6 + 69
    assert b.joint_coord_count == 7 + 69
    assert sum(b.body_mass) == pytest.approx(63.3, abs=0.05)
    # per-body masses from the spec table
    table = [
        5.125,
        7.472,
        3.548,
        1.524,
        0.379,
        7.337,
        3.549,
        1.598,
        0.408,
        4.400,
        3.895,
        9.604,
        0.645,
        4.252,
        1.086,
        1.896,
        1.050,
        0.298,
        0.398,
        1.060,
        1.983,
        1.086,
        0.316,
        0.408,
    ]
    np.testing.assert_allclose(b.body_mass, table, atol=2e-3)


def test_gains_armature_limits():
    b = _build()
    ke = np.array(b.joint_target_ke[6:])
    kd = np.array(b.joint_target_kd[6:])
    kp_ref, kd_ref = spec.pd_gains()
    np.testing.assert_allclose(ke, kp_ref)
    np.testing.assert_allclose(kd, kd_ref)
    np.testing.assert_allclose(b.joint_armature[6:], 0.02)
    np.testing.assert_allclose(b.joint_effort_limit[6:], 500.0)
    np.testing.assert_allclose(b.joint_limit_upper[6:], math.pi)
    b2 = _build(HumanoidBuildCfg(anatomical_limits=True))
    knee_y = 3 * (spec.BODY_NAMES.index("L_Knee") - 1) + 1
    assert b2.joint_limit_lower[6 + knee_y] == pytest.approx(0.0)
    assert b2.joint_limit_upper[6 + knee_y] == pytest.approx(math.pi)


def test_order_maps_are_inverse_and_tree_is_depth_first():
    smpl_to_dfs = np.array(spec.SMPL_TO_DFS)
    dfs_to_smpl = np.array(spec.DFS_TO_SMPL)
    np.testing.assert_array_equal(smpl_to_dfs[dfs_to_smpl], np.arange(24))
    assert [spec.SMPL_NAMES[i] for i in spec.SMPL_TO_DFS] == list(spec.BODY_NAMES)
    for i, p in enumerate(spec.PARENTS[1:], start=1):
        assert p < i  # parents precede children
    # depth-first: each subtree is contiguous
    for i in range(24):
        sub = [j for j in range(24) if _is_descendant(j, i)]
        assert sub == list(range(i, i + len(sub)))


def _is_descendant(j: int, i: int) -> bool:
    while j != -1:
        if j == i:
            return True
        j = spec.PARENTS[j]
    return False


def test_collision_exclusions_registered():
    b = _build()
    pairs = set(b.shape_collision_filter_pairs)
    for a, c in spec.EXTRA_COLLISION_EXCLUSIONS:
        sa, sc = spec.BODY_NAMES.index(a), spec.BODY_NAMES.index(c)  # one shape per body, same index
        assert (min(sa, sc), max(sa, sc)) in pairs
