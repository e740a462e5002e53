"""N parallel Newton worlds, one humanoid each, stepped by SolverMuJoCo (mujoco-warp) on CPU or CUDA.

The scene knows physics only: no tasks, rewards or policies. Its state is exposed as torch tensors that alias
the Warp arrays (``wp.to_torch``, zero-copy); the control step (all substeps) is captured once as a graph and
replayed. Because every control step ends in the same ``State`` object, the torch views stay valid for the
scene's lifetime.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import newton
import torch
import warp as wp

from nap_newton.config import one_of, ranged
from nap_newton.humanoid import spec
from nap_newton.humanoid.builder import HumanoidBuildCfg, add_humanoid

ROOT_Q = 7  # free joint coordinates: position (3) + quaternion xyzw (4)
ROOT_QD = 6  # free joint velocities: linear (COM, world) + angular (world)
# mujoco-warp pools the contact buffer (nconmax per world x worlds), and its broadphase pairs share the pool: when
# the pool overflows, every world is flagged (and the divergence guard ends every episode). A humanoid lying on the
# ground and thrashing made up to 117 contacts with the 10 cm contact gap (a standing one 49; CPU, 2026-12-21), and
# 100 worlds of a far-goal policy, 95% of them down, averaged 85 contacts and 97 broadphase pairs a world, over the
# 96 a world the tracker's configs give (their episodes end soon after a fall). FALLEN_CONTACTS holds every world
# lying down: the NaP configs, whose episodes go on after a fall (pelvis rule), ask for it, and scenes of at most
# FEW_WORLDS worlds (the standalone player, batch-1 benchmarks: nothing averages there) always get it.
FEW_WORLDS = 64
FALLEN_CONTACTS = 160
# the SceneCfg field that gives room to each kind in the solver's per-world overflow mask (overflow_kinds):
# mujoco-warp's bits 0-15 (its iteration limits among them, which lose no contacts but leave the step unconverged)
# and Newton's 16-17 (its own contact pipeline)
OVERFLOW_FIELD = {
    "NEFC": "njmax", "NJMAX_NNZ": "njmax", "BROADPHASE": "nconmax", "NARROWPHASE": "nconmax",
    "SOLVER_NCONMAX": "nconmax", "ITERATIONS": "iterations", "LS_ITERATIONS": "ls_iterations",
}  # fmt: skip


# the kinds that lose nothing: a solver or line search that stopped at its iteration limit still applies its best
# iterate (mujoco_warp/_src/solver.py), the step is only less converged; the divergence guard's own tests (non-finite,
# absurd speed) still catch a step that went wrong
UNCONVERGED = ("ITERATIONS", "LS_ITERATIONS")


def unconverged_bits() -> int:
    """The mask of the ``UNCONVERGED`` kinds' bits (mujoco-warp's, so imported late like ``overflow_kinds``)."""
    import mujoco_warp

    return sum(int(mujoco_warp.OverflowType[k].value) for k in UNCONVERGED)


def overflow_kinds(mask: int) -> list[str]:
    """The names of the bits set in an overflow ``mask`` (``Scene.overflow_bits`` of a world, or several ORed)."""
    import mujoco_warp  # here, not at import: mujoco must not load before the renderer picks its GL backend

    kinds = (*mujoco_warp.OverflowType, *newton.solvers.SolverMuJoCo.OverflowBits)
    return [k.name for k in kinds if k.value and k.name not in ("NONE", "ALL") and mask & int(k.value)]


def or_over_worlds(bits: torch.Tensor) -> torch.Tensor:
    """The bitwise OR of the masks ``bits`` (int32, any shape) as a 0-d tensor on their device, without a sync."""
    shifts = torch.arange(32, device=bits.device, dtype=torch.int32)
    present = ((bits.reshape(-1, 1).to(torch.int32) >> shifts) & 1).amax(0)
    return (present << shifts).sum().to(torch.int32)


@wp.kernel
def _or_into(flags: wp.array(dtype=wp.int32), acc: wp.array(dtype=wp.int32)):
    i = wp.tid()
    acc[i] = acc[i] | flags[i]


@dataclass
class SceneCfg:
    """Physics settings. Contact capacities are per world (mujoco-warp)."""

    num_envs: int = ranged(16, ge=1)
    device: str = "cpu"
    control_hz: float = ranged(30.0, gt=0.0)
    substeps: int = ranged(4, ge=1)
    humanoid: HumanoidBuildCfg = field(default_factory=HumanoidBuildCfg)
    nconmax: int = ranged(96, ge=1)
    njmax: int = ranged(480, ge=1)
    iterations: int = ranged(20, ge=1)
    ls_iterations: int = ranged(10, ge=1)
    cone: str = one_of("pyramidal", ("pyramidal", "elliptic"))
    # solver convergence tolerance (None: MuJoCo's 1e-8); worlds stop iterating early
    tolerance: float | None = ranged(None, gt=0.0)
    # "dense" | "sparse" (None: MuJoCo's auto, sparse above 60 DoF)
    jacobian: str | None = one_of(None, (None, "dense", "sparse"))
    # Contacts are detected this far (m) before geoms touch (Newton's default 0.1); they cost collision work and
    # contact capacity while inactive, so a few centimetres suffice at 120 Hz substeps.
    contact_gap: float = ranged(0.1, ge=0.0)
    use_graph: bool = True
    spawn_height: float = ranged(spec.PELVIS_HEIGHT + 0.01, gt=0.0)
    ground_plane: bool = True  # off when a terrain provides the ground


def contact_capacity(cfg: SceneCfg) -> int:
    """The per-world contact capacity the solver gets: the config's, raised for a scene of few worlds."""
    return cfg.nconmax if cfg.num_envs > FEW_WORLDS else max(cfg.nconmax, FALLEN_CONTACTS)


class Scene:
    """Builds and steps the worlds; see the module docstring for the state-view contract."""

    def __init__(self, cfg: SceneCfg, add_static: Callable[[newton.ModelBuilder], None] | None = None) -> None:
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.device = wp.get_device(cfg.device)
        self.torch_device = torch.device("cpu" if self.device.is_cpu else f"cuda:{self.device.ordinal}")
        self.control_dt = 1.0 / cfg.control_hz
        self.sim_dt = self.control_dt / cfg.substeps

        template = newton.ModelBuilder()
        template.rigid_gap = cfg.contact_gap
        newton.solvers.SolverMuJoCo.register_custom_attributes(template)
        add_humanoid(template, cfg.humanoid)
        self.bodies_per_world = template.body_count
        self.coords_per_world = template.joint_coord_count
        self.dofs_per_world = template.joint_dof_count
        builder = newton.ModelBuilder()
        builder.rigid_gap = cfg.contact_gap
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        builder.replicate(template, cfg.num_envs)
        if cfg.ground_plane:
            builder.add_ground_plane(cfg=newton.ModelBuilder.ShapeConfig(mu=cfg.humanoid.friction, restitution=0.0))
        if add_static is not None:
            add_static(builder)
        self.model = builder.finalize(device=self.device)
        self.solver = newton.solvers.SolverMuJoCo(
            self.model,
            nconmax=contact_capacity(cfg),
            njmax=cfg.njmax,
            iterations=cfg.iterations,
            ls_iterations=cfg.ls_iterations,
            cone=cfg.cone,
            tolerance=cfg.tolerance,
            jacobian=cfg.jacobian,
        )
        # per world, as the solver has it (mujoco-warp raises a capacity below its model's minimum, 75 here), pooled
        self.contact_capacity = self.solver.mjw_data.naconmax // cfg.num_envs
        self.state = self.model.state()
        self._scratch = self.model.state()
        self.control = self.model.control()
        self._observables = self.solver.observables(kinds={self.solver.ObservableKind.OVERFLOW})
        # the observable holds the latest physics step only: every substep ORs it in here, so an overflow on an
        # early substep of a control step (a fall's impact) is not lost behind a clean last one
        self._overflow = wp.zeros_like(self._observables.overflow)
        self.unconverged_mask = unconverged_bits()  # the bits of ``overflow_bits`` that lose nothing (UNCONVERGED)

        n = cfg.num_envs
        # Zero-copy torch views (world-major).
        self.joint_q = wp.to_torch(self.state.joint_q).view(n, self.coords_per_world)
        self.joint_qd = wp.to_torch(self.state.joint_qd).view(n, self.dofs_per_world)
        self.body_q = wp.to_torch(self.state.body_q).view(n, self.bodies_per_world, 7)
        self.body_qd = wp.to_torch(self.state.body_qd).view(n, self.bodies_per_world, 6)
        self.joint_target = wp.to_torch(self.control.joint_target_q).view(n, self.coords_per_world)
        self._reset_mask = wp.zeros(n, dtype=bool, device=self.device)
        self._reset_mask_t = wp.to_torch(self._reset_mask)
        # the solver's own per-world reset takes one more entry (Newton's global world -1, a no-op here)
        self._solver_reset_mask = wp.zeros(n + 1, dtype=bool, device=self.device)
        self._solver_reset_mask_t = wp.to_torch(self._solver_reset_mask)

        # a fixed-base humanoid (cfg.humanoid.fixed_base, for joint tests) has no root coordinates at all
        self.fixed_base = cfg.humanoid.fixed_base
        self._rq, self._rqd = (0, 0) if self.fixed_base else (ROOT_Q, ROOT_QD)
        q0 = self.joint_q.clone()
        if not self.fixed_base:
            q0[:, 2] = cfg.spawn_height
        self.default_joint_q = q0
        self.set_default_pose()
        self.graph = None
        if cfg.use_graph:
            self._capture()

    # ----- stepping -----
    def _simulate(self) -> None:
        a, b = self.state, self._scratch
        self._overflow.zero_()
        flags = self._observables.overflow
        for _ in range(self.cfg.substeps):
            self.solver.step(a, b, self.control, None, self.sim_dt, observables=self._observables)
            wp.launch(_or_into, dim=flags.shape, inputs=[flags, self._overflow], device=self.device)
            a, b = b, a
        if a is not self.state:
            self.state.assign(a)

    def _capture(self) -> None:
        """Warm up (lazy solver buffers), restore the state, then record the control step as a graph."""
        saved = self.model.state()
        saved.assign(self.state)
        self._simulate()
        self.state.assign(saved)
        with wp.ScopedCapture(device=self.device) as cap:
            self._simulate()
        self.graph = cap.graph

    def step(self) -> None:
        """Advance one control step (``substeps`` physics steps) with the current PD targets."""
        self._torch_to_warp()
        if self.graph is not None:
            wp.capture_launch(self.graph)
        else:
            self._simulate()
        self._warp_to_torch()

    def _torch_to_warp(self) -> None:
        if self.torch_device.type == "cuda":
            torch.cuda.current_stream(self.torch_device).synchronize()

    def _warp_to_torch(self) -> None:
        if not self.device.is_cpu:
            wp.synchronize_device(self.device)

    # ----- views -----
    @property
    def root_pos(self) -> torch.Tensor:
        return self.body_q[:, 0, 0:3] if self.fixed_base else self.joint_q[:, 0:3]

    @property
    def root_rot(self) -> torch.Tensor:
        return self.body_q[:, 0, 3:7] if self.fixed_base else self.joint_q[:, 3:7]

    @property
    def root_lin_vel(self) -> torch.Tensor:
        return self.body_qd[:, 0, 0:3] if self.fixed_base else self.joint_qd[:, 0:3]

    @property
    def root_ang_vel(self) -> torch.Tensor:
        return self.body_qd[:, 0, 3:6] if self.fixed_base else self.joint_qd[:, 3:6]

    @property
    def dof_pos(self) -> torch.Tensor:
        """The 69 hinge angles, depth-first joint order, X/Y/Z per joint."""
        return self.joint_q[:, self._rq :]

    @property
    def dof_vel(self) -> torch.Tensor:
        return self.joint_qd[:, self._rqd :]

    @property
    def body_pos(self) -> torch.Tensor:
        return self.body_q[..., 0:3]

    @property
    def body_rot(self) -> torch.Tensor:
        return self.body_q[..., 3:7]

    @property
    def body_lin_vel(self) -> torch.Tensor:
        """Linear velocity of each body's centre of mass (Newton's twist convention)."""
        return self.body_qd[..., 0:3]

    @property
    def body_ang_vel(self) -> torch.Tensor:
        return self.body_qd[..., 3:6]

    @property
    def pd_targets(self) -> torch.Tensor:
        """Writable (num_envs, 69) view of the PD position targets."""
        return self.joint_target[:, self._rq :]

    def overflow_bits(self) -> torch.Tensor:
        """(num_envs,) int32: each world's overflow mask over the substeps of the last control step (mujoco-warp's
        observable, on either device; ``overflow_kinds`` names the bits). A pooled contact buffer that overflows
        flags every world (which ones lost contacts is not known); a world's own buffers and iteration limits flag
        that world."""
        flags = wp.to_torch(self._overflow).reshape(-1)
        if flags.numel() != self.num_envs:  # one mask for the whole batch: every world is suspect
            return or_over_worlds(flags).expand(self.num_envs)
        return flags

    def overflowed(self) -> torch.Tensor:
        """(num_envs,) bool: worlds where a substep of the last control step overflowed a contact or constraint
        buffer, so that their dynamics dropped contacts (an iteration limit alone, ``UNCONVERGED``, is no overflow)."""
        return (self.overflow_bits() & ~self.unconverged_mask) != 0

    def overflow_worlds(self) -> int:
        """Number of worlds where a substep of the last control step overflowed a contact/constraint buffer."""
        return int(self.overflowed().sum())

    # ----- resets -----
    def set_default_pose(self) -> None:
        self.joint_q.copy_(self.default_joint_q)
        self.joint_qd.zero_()
        self.pd_targets.zero_()
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state)

    def reset(
        self,
        env_ids: torch.Tensor,
        root_pos: torch.Tensor,
        root_rot: torch.Tensor,
        dof_pos: torch.Tensor,
        root_lin_vel: torch.Tensor | None = None,
        root_ang_vel: torch.Tensor | None = None,
        dof_vel: torch.Tensor | None = None,
    ) -> None:
        """Set the chosen worlds to a pose and velocity; all other worlds are left bit-for-bit untouched. A
        fixed-base humanoid takes the hinge state only (its root pose and velocity are ignored)."""
        if env_ids.numel() == 0:
            return
        env_ids = env_ids.to(self.torch_device, torch.long)
        if self.fixed_base:
            self.joint_q[env_ids] = dof_pos.to(self.joint_q)
            self.joint_qd[env_ids] = 0.0 if dof_vel is None else dof_vel.to(self.joint_qd)
            self.pd_targets[env_ids] = dof_pos.to(self.joint_q)
            self._apply_reset(env_ids)
            return
        q = torch.cat((root_pos, root_rot, dof_pos), dim=-1).to(self.joint_q)
        zeros3 = torch.zeros(len(env_ids), 3, device=self.torch_device)
        qd = torch.cat(
            (
                zeros3 if root_lin_vel is None else root_lin_vel.to(zeros3),
                zeros3 if root_ang_vel is None else root_ang_vel.to(zeros3),
                torch.zeros(len(env_ids), spec.NUM_DOFS, device=self.torch_device)
                if dof_vel is None
                else dof_vel.to(zeros3),
            ),
            dim=-1,
        )
        self.joint_q[env_ids] = q
        self.joint_qd[env_ids] = qd
        self.pd_targets[env_ids] = dof_pos.to(self.joint_q)
        self._apply_reset(env_ids)

    def _apply_reset(self, env_ids: torch.Tensor) -> None:
        """Body transforms of the reset worlds from their new joint coordinates (masked forward kinematics), and
        the solver's carried state of those worlds cleared: MuJoCo warm-starts every step from the last one's
        accelerations, so a world that diverged (NaN, or hinges at 1000 rad/s) would diverge again from a clean
        pose. ``flags=0``: the joint state just written is kept."""
        self._reset_mask_t.zero_()
        self._reset_mask_t[env_ids] = True
        self._solver_reset_mask_t.zero_()
        self._solver_reset_mask_t[env_ids] = True
        self._torch_to_warp()
        self.solver.reset(self.state, world_mask=self._solver_reset_mask, flags=0)
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state, mask=self._reset_mask)
        self._warp_to_torch()
