"""Physics on the Warp CPU device: PD tracking, FK agreement, masked resets, state views."""

from __future__ import annotations

import math

import newton
import numpy as np
import torch
import warp as wp

from nap_newton.geometry.rotations import quat_mul, yaw_quat
from nap_newton.humanoid import spec
from nap_newton.humanoid.builder import HumanoidBuildCfg, add_humanoid
from nap_newton.humanoid.features import humanoid_fk, lowest_points


def test_fixed_base_pd_reaches_targets_within_2_percent():
    """All 69 hinges of a pelvis-welded humanoid (no gravity, no ground) settle at random targets."""
    b = newton.ModelBuilder(gravity=(0.0, 0.0, 0.0))
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    add_humanoid(b, HumanoidBuildCfg(fixed_base=True, self_collision=False))
    model = b.finalize(device="cpu")
    solver = newton.solvers.SolverMuJoCo(model, iterations=20, ls_iterations=10)
    s0, s1, control = model.state(), model.state(), model.control()
    rng = np.random.default_rng(0)
    target = rng.uniform(0.2, 0.6, spec.NUM_DOFS) * rng.choice([-1.0, 1.0], spec.NUM_DOFS)
    control.joint_target_q.assign(target.astype(np.float32))
    for _ in range(2 * 120):  # 2 s at 120 Hz
        solver.step(s0, s1, control, None, 1.0 / 120.0)
        s0, s1 = s1, s0
    q = s0.joint_q.numpy()
    rel = np.abs(q - target) / np.abs(target)
    assert rel.max() < 0.02, f"worst hinge {int(rel.argmax())}: {q[rel.argmax()]:.4f} vs {target[rel.argmax()]:.4f}"


def _random_pose(n: int, gen: torch.Generator):
    dof = 0.4 * torch.randn(n, spec.NUM_DOFS, generator=gen)
    rot = quat_mul(yaw_quat(torch.rand(n, generator=gen) * 6.28), torch.tensor([[0.1, 0.05, 0.0, 0.9937]]))
    rot = rot / rot.norm(dim=-1, keepdim=True)
    pos = torch.rand(n, 3, generator=gen) + torch.tensor([0.0, 0.0, 1.0])
    return pos, rot, dof


def test_torch_fk_matches_simulator(scene4):
    gen = torch.Generator().manual_seed(1)
    ids = torch.arange(4)
    scene4.reset(ids, *_random_pose(4, gen))
    for _ in range(3):  # also after simulation, where the solver wrote the joint and body state
        pos, rot = humanoid_fk(scene4.root_pos, scene4.root_rot, scene4.dof_pos)
        assert (pos - scene4.body_pos).abs().max() < 1e-4
        dot = (rot * scene4.body_rot).sum(-1).abs()
        assert (1 - dot).max() < 1e-5
        scene4.step()


def test_masked_reset_changes_only_chosen_worlds(scene4):
    gen = torch.Generator().manual_seed(2)
    scene4.reset(torch.arange(4), *_random_pose(4, gen))
    for _ in range(5):
        scene4.step()
    before_q, before_body = scene4.joint_q.clone(), scene4.body_q.clone()
    ids = torch.tensor([1, 3])
    pos, rot, dof = _random_pose(2, gen)
    lin = torch.tensor([[0.5, 0.0, 0.0], [0.0, -0.3, 0.2]])
    scene4.reset(ids, pos, rot, dof, root_lin_vel=lin)
    keep = torch.tensor([0, 2])
    assert torch.equal(scene4.joint_q[keep], before_q[keep])
    assert torch.equal(scene4.body_q[keep], before_body[keep])
    # chosen worlds hold exactly the requested pose, and their bodies follow it
    torch.testing.assert_close(scene4.root_pos[ids], pos)
    torch.testing.assert_close(scene4.dof_pos[ids], dof)
    torch.testing.assert_close(scene4.root_lin_vel[ids], lin)
    fk_pos, _ = humanoid_fk(pos, rot, dof)
    assert (scene4.body_pos[ids] - fk_pos).abs().max() < 1e-4
    torch.testing.assert_close(scene4.pd_targets[ids], dof)


def test_standing_pose_is_stable_and_rests_on_the_floor(scene4):
    n = 4
    z = torch.zeros(n, 3)
    rot = torch.tensor([[0.0, 0.0, 0.0, 1.0]]).repeat(n, 1)
    dof = torch.zeros(n, spec.NUM_DOFS)
    pos, brot = humanoid_fk(z, rot, dof)
    z[:, 2] = 0.002 - lowest_points(pos, brot).min(1).values
    scene4.reset(torch.arange(n), z, rot, dof)
    for _ in range(60):  # 2 s
        scene4.step()
    assert (scene4.root_pos[:, 2] > 0.9).all()
    low = lowest_points(scene4.body_pos, scene4.body_rot).min(1).values
    assert (low > -0.02).all() and (low < 0.01).all(), low  # resting on the floor, < 2 cm penetration


def test_views_alias_warp_memory(scene4):
    """The torch views are the simulator's memory: a write shows in the Warp array and survives a step."""
    assert scene4.joint_q.data_ptr() == wp.to_torch(scene4.state.joint_q).data_ptr()
    scene4.step()
    assert scene4.joint_q.data_ptr() == wp.to_torch(scene4.state.joint_q).data_ptr()
    assert scene4.body_q.shape == (4, 24, 7) and scene4.body_qd.shape == (4, 24, 6)
    assert scene4.dof_pos.shape == (4, 69) and scene4.dof_vel.shape == (4, 69)
    assert math.isclose(scene4.control_dt, 1 / 30) and math.isclose(scene4.sim_dt, 1 / 120)


def test_a_fallen_humanoid_alone_in_its_scene_keeps_every_contact():
    """A humanoid shoved over and thrashing on the ground makes more contacts than a config's 96 per world (105
    measured); alone in its scene (the standalone player, batch-1 benchmarks) nothing averages them, so the pooled
    buffer must hold them all: the contact count stays below the capacity (mujoco-warp counts past it when it
    overflows, and drops the contacts beyond it)."""
    from nap_newton.sim.scene import Scene, SceneCfg

    scene = Scene(SceneCfg(num_envs=1, nconmax=96))
    data = scene.solver.mjw_data
    peak = 0
    for i in range(240):
        if i < 5:
            scene.joint_qd[:, 0:3] = torch.tensor([2.5, 0.0, 0.0])  # a shove
        scene.pd_targets[:] = torch.sin(torch.arange(69) * 1.0 + i * 0.2) if i > 20 else 0.0
        scene.step()
        peak = max(peak, int(data.nacon.numpy()[0]))
    assert float(scene.root_pos[0, 2]) < 0.5  # down
    assert 96 < peak < data.naconmax


def test_an_overflowed_contact_pool_flags_every_world_on_the_cpu_too():
    """mujoco-warp pools the contact buffer over the worlds, and an overflow of the pool marks every world (which
    ones lost contacts is not known). 65 humanoids lying in tangled poses (random hinges of up to 2 rad) make about
    90 broadphase pairs each: 75 a world (mujoco-warp's minimum for this model) overflows, 160 does not. The scene
    reports it on the Warp CPU device as on CUDA, so evaluations there count it as diverged."""
    from nap_newton.sim.scene import FEW_WORLDS, Scene, SceneCfg, overflow_kinds

    n = FEW_WORLDS + 1  # above the few-worlds floor: the config's capacity applies
    gen = torch.Generator().manual_seed(0)
    dof = 2.0 * (2 * torch.rand(n, spec.NUM_DOFS, generator=gen) - 1)
    rot = torch.tensor([[0.7071068, 0.0, 0.0, 0.7071068]]).repeat(n, 1)  # on its side
    pos = torch.zeros(n, 3)
    pos[:, 2] = 0.02 - lowest_points(*humanoid_fk(pos, rot, dof)).min(1).values
    for cap, flagged in ((75, n), (160, 0)):
        scene = Scene(SceneCfg(num_envs=n, nconmax=cap))
        assert scene.contact_capacity == cap
        scene.reset(torch.arange(n), pos, rot, dof)
        scene.step()
        assert scene.overflow_worlds() == flagged
        assert scene.overflowed().tolist() == [flagged > 0] * n
        assert overflow_kinds(int(scene.overflow_bits().max())) == (["BROADPHASE"] if flagged else [])
    # milder tangles (hinges up to 1.6 rad) thrown up at 10 m/s (75 a world): stepped one physics step at a time,
    # they overflow on the ground (about 59 contacts a world) and not once in the air (about 42); a control step of
    # those 4 physics steps must count as overflowed, though the observable keeps only its last one
    milder = 0.8 * dof
    pos = torch.zeros(n, 3)
    pos[:, 2] = 0.02 - lowest_points(*humanoid_fk(pos, rot, milder)).min(1).values
    seen = {}
    for substeps, steps in ((1, 4), (4, 1)):  # the same 1/120-s physics steps, read after each or after all four
        thrown = Scene(SceneCfg(num_envs=n, nconmax=75, substeps=substeps, control_hz=120.0 / substeps))
        thrown.reset(torch.arange(n), pos, rot, milder)
        thrown.joint_qd[:, 2] = 10.0
        seen[substeps] = []
        for _ in range(steps):
            thrown.step()
            seen[substeps].append(thrown.overflow_worlds())
    assert seen[1][0] == n and seen[1][-1] == 0
    assert seen[4] == [n]


def test_configs_whose_episodes_go_on_after_a_fall_hold_every_world_lying_down():
    """The NaP tasks and their baselines end an episode on the pelvis height only, so most worlds may lie on the
    ground at once: 100 worlds of the 12-21 far-goal policy, 95% down, needed 97 broadphase pairs a world (one
    humanoid up to 117 contacts), over the 96 the tracker's configs give, and an overflow ended every episode.
    Each such config asks for at least 117 a world. The tracker and the distillation end an episode once the body
    leaves the reference, and `stand` on any non-foot contact, so a fallen world is reset before it piles up."""
    from nap_newton.config import load_yaml
    from nap_newton.paths import CONFIG_DIR

    checked = []
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        env = load_yaml(path).get("env") or {}
        if (env.get("termination") or {}).get("contact", True) or path.name in ("track.yaml", "distill.yaml"):
            continue
        checked.append(path.name)
        assert env["scene"]["nconmax"] >= 117, path.name
    assert {"nap_goal.yaml", "raw_goal.yaml", "latent_goal.yaml", "guidance_goal.yaml", "nap_sit.yaml",
            "nap_terrain_velocity.yaml"} <= set(checked)  # fmt: skip
    assert load_yaml(CONFIG_DIR / "eval_goal.yaml")["env"]["scene"]["nconmax"] >= 117  # older checkpoints' too
