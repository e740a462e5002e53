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


# The spec's body table (../shared/specs/smpl_humanoid.md), typed in: name, parent, kp / kd of its three hinges.
BODY_TABLE = (
    ("Pelvis", None, None), ("L_Hip", "Pelvis", 800), ("L_Knee", "L_Hip", 800), ("L_Ankle", "L_Knee", 800),
    ("L_Toe", "L_Ankle", 500), ("R_Hip", "Pelvis", 800), ("R_Knee", "R_Hip", 800), ("R_Ankle", "R_Knee", 800),
    ("R_Toe", "R_Ankle", 500), ("Torso", "Pelvis", 1000), ("Spine", "Torso", 1000), ("Chest", "Spine", 1000),
    ("Neck", "Chest", 500), ("Head", "Neck", 500), ("L_Thorax", "Chest", 500), ("L_Shoulder", "L_Thorax", 500),
    ("L_Elbow", "L_Shoulder", 500), ("L_Wrist", "L_Elbow", 300), ("L_Hand", "L_Wrist", 300),
    ("R_Thorax", "Chest", 500), ("R_Shoulder", "R_Thorax", 500), ("R_Elbow", "R_Shoulder", 500),
    ("R_Wrist", "R_Elbow", 300), ("R_Hand", "R_Wrist", 300),
)  # fmt: skip
# The spec's ten extra self-collision exclusions, typed in.
EXTRA_EXCLUDED = {
    ("Torso", "Chest"), ("Head", "Chest"), ("R_Knee", "R_Toe"), ("R_Knee", "L_Ankle"), ("R_Knee", "L_Toe"),
    ("L_Knee", "L_Toe"), ("L_Knee", "R_Ankle"), ("L_Knee", "R_Toe"), ("L_Shoulder", "Chest"), ("R_Shoulder", "Chest"),
}  # fmt: skip
# The spec's anatomical limits in degrees (x, y, z); joints it does not name stay at +-180.
ANATOMICAL_DEG = {
    "L_Hip": ((-90, 90),) * 3, "R_Hip": ((-90, 90),) * 3,
    "L_Knee": ((-5.6, 5.6), (0, 180), (-5.6, 5.6)), "R_Knee": ((-5.6, 5.6), (0, 180), (-5.6, 5.6)),
    "L_Ankle": ((-45, 45), (-90, 90), (-45, 45)), "R_Ankle": ((-45, 45), (-90, 90), (-45, 45)),
    "Torso": ((-60, 60),) * 3, "Spine": ((-60, 60),) * 3, "Chest": ((-60, 60),) * 3,
    "L_Thorax": ((-5.6, 5.6),) * 3, "R_Thorax": ((-5.6, 5.6),) * 3,
    "Neck": ((-5.6, 5.6), (-90, 90), (-90, 90)), "Head": ((-5.6, 5.6), (-90, 90), (-90, 90)),
    "R_Elbow": ((-5.6, 5.6), (-5.6, 5.6), (0, 180)), "L_Elbow": ((-180, 180), (-180, 180), (-180, 0)),
}  # fmt: skip


def test_body_table_names_parents_and_gains_are_the_spec_table():
    assert tuple(name for name, _, _ in BODY_TABLE) == spec.BODY_NAMES
    parents = tuple(-1 if p is None else [n for n, _, _ in BODY_TABLE].index(p) for _, p, _ in BODY_TABLE)
    assert parents == spec.PARENTS
    b = _build()
    kp = np.repeat([k for _, _, k in BODY_TABLE[1:]], 3)
    np.testing.assert_allclose(b.joint_target_ke[6:], kp)
    np.testing.assert_allclose(b.joint_target_kd[6:], kp / 10)  # kd is a tenth of kp in every row of the table


def test_full_anatomical_limit_table():
    b = _build(HumanoidBuildCfg(anatomical_limits=True))
    lower, upper = np.degrees(b.joint_limit_lower[6:]), np.degrees(b.joint_limit_upper[6:])
    for j, (name, _, _) in enumerate(BODY_TABLE[1:]):
        want = ANATOMICAL_DEG.get(name, ((-180, 180),) * 3)
        for axis in range(3):
            got = (lower[3 * j + axis], upper[3 * j + axis])
            np.testing.assert_allclose(got, want[axis], atol=1e-4, err_msg=f"{name} axis {'xyz'[axis]}")


def test_compiled_model_excludes_parent_child_and_the_ten_pairs_only(scene4):
    """In the MuJoCo model the solver compiled: the 23 parent-child pairs and the spec's ten pairs are excluded,
    nothing else; the two knees (not on the list) may still collide by their contact bits."""
    import mujoco

    m = scene4.solver.mj_model
    name = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(m.nbody)]
    got = {frozenset((name[s >> 16], name[s & 0xFFFF])) for s in m.exclude_signature}
    parent_child = {frozenset((n, p)) for n, p, _ in BODY_TABLE if p is not None}
    assert got == parent_child | {frozenset(p) for p in EXTRA_EXCLUDED}
    assert len(got) == 33
    geom = {name[m.geom_bodyid[g]]: g for g in range(m.ngeom)}
    a, c = geom["L_Knee"], geom["R_Knee"]
    assert (m.geom_contype[a] & m.geom_conaffinity[c]) or (m.geom_contype[c] & m.geom_conaffinity[a])
    assert frozenset(("L_Knee", "R_Knee")) not in got


def test_gains_armature_limits():
    b = _build()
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
