"""Builds the humanoid from ``spec`` into a ``newton.ModelBuilder`` (one articulation, one world)."""

from __future__ import annotations

from dataclasses import dataclass

import newton
import numpy as np
import warp as wp

from nap_newton.config import ranged
from nap_newton.humanoid import spec


@dataclass
class HumanoidBuildCfg:
    """Options for the humanoid model; defaults are the reference model of the spec."""

    anatomical_limits: bool = False
    armature: float = ranged(spec.ARMATURE, ge=0.0)
    torque_limit: float = ranged(spec.TORQUE_LIMIT, gt=0.0)
    friction: float = ranged(1.0, ge=0.0)
    self_collision: bool = True
    kp_scale: float = ranged(1.0, gt=0.0)
    kd_scale: float = ranged(1.0, ge=0.0)
    fixed_base: bool = False  # weld the pelvis to the world at ``base_height`` (joint tests, debugging)
    base_height: float = 1.5


def _z_to(direction: np.ndarray) -> wp.quat:
    """Shortest rotation taking +Z to ``direction`` (Newton capsules lie along their local Z)."""
    d = direction / np.linalg.norm(direction)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return wp.quat_identity() if d[2] > 0 else wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), np.pi)
    angle = np.arctan2(s, float(np.dot(z, d)))
    return wp.quat_from_axis_angle(wp.vec3(*(axis / s)), float(angle))


def _add_geom(builder: newton.ModelBuilder, body: int, b: spec.BodySpec, cfg: HumanoidBuildCfg) -> int:
    """The body's one collision shape (a box or a capsule) with its density and the configured friction."""
    shape_cfg = newton.ModelBuilder.ShapeConfig(density=b.density, mu=cfg.friction, restitution=0.0)
    g = b.geom
    if isinstance(g, spec.Box):
        return builder.add_shape_box(
            body,
            xform=wp.transform(wp.vec3(*g.center), wp.quat_identity()),
            hx=g.half[0],
            hy=g.half[1],
            hz=g.half[2],
            cfg=shape_cfg,
            label=f"{b.name}_geom",
        )
    p0, p1 = np.array(g.p0), np.array(g.p1)
    return builder.add_shape_capsule(
        body,
        xform=wp.transform(wp.vec3(*(0.5 * (p0 + p1))), _z_to(p1 - p0)),
        radius=g.radius,
        half_height=0.5 * float(np.linalg.norm(p1 - p0)),
        cfg=shape_cfg,
        label=f"{b.name}_geom",
    )


def _hinge_axes(i: int, cfg: HumanoidBuildCfg, kp: np.ndarray, kd: np.ndarray, limits: np.ndarray) -> list:
    """Body ``i``'s three angular D6 axes (X, Y, Z) with their limits, PD gains and actuator settings."""
    axes = []
    for k, axis in enumerate((newton.Axis.X, newton.Axis.Y, newton.Axis.Z)):
        d = 3 * (i - 1) + k
        axes.append(
            newton.ModelBuilder.JointDofConfig(
                axis=axis,
                limit_lower=float(limits[d, 0]),
                limit_upper=float(limits[d, 1]),
                target_ke=float(kp[d] * cfg.kp_scale),
                target_kd=float(kd[d] * cfg.kd_scale),
                armature=cfg.armature,
                effort_limit=cfg.torque_limit,
                actuator_mode=newton.JointTargetMode.POSITION,
            )
        )
    return axes


def add_humanoid(builder: newton.ModelBuilder, cfg: HumanoidBuildCfg | None = None) -> list[int]:
    """Add one humanoid (free root + 23 D6 joints with X, Y, Z angular axes) to ``builder``.

    The root is placed at the origin in the zero pose (scenes move it with the joint coordinates), or welded
    to the world at ``cfg.base_height`` with ``cfg.fixed_base``.
    Returns the body indices in depth-first order.
    """
    cfg = cfg or HumanoidBuildCfg()
    kp, kd = spec.pd_gains()
    limits = spec.joint_limits(cfg.anatomical_limits)
    bodies: list[int] = []
    shapes: list[int] = []
    joints: list[int] = []
    world_pos: list[np.ndarray] = []
    for i, b in enumerate(spec.BODIES):
        root = np.array([0.0, 0.0, cfg.base_height if cfg.fixed_base else 0.0])
        pos = root if b.parent < 0 else world_pos[b.parent] + np.array(b.offset)
        world_pos.append(pos)
        body = builder.add_link(xform=wp.transform(wp.vec3(*pos), wp.quat_identity()), label=b.name)
        shape = _add_geom(builder, body, b, cfg)
        if b.parent < 0 and cfg.fixed_base:
            joint = builder.add_joint_fixed(
                -1, body, parent_xform=wp.transform(wp.vec3(*root), wp.quat_identity()), label=f"{b.name}_root"
            )
        elif b.parent < 0:
            joint = builder.add_joint_free(body, label=f"{b.name}_root")
        else:
            joint = builder.add_joint_d6(
                parent=bodies[b.parent],
                child=body,
                angular_axes=_hinge_axes(i, cfg, kp, kd, limits),
                label=b.name,
                parent_xform=wp.transform(wp.vec3(*b.offset), wp.quat_identity()),
                child_xform=wp.transform_identity(),
                collision_filter_parent=True,
            )
        bodies.append(body)
        shapes.append(shape)
        joints.append(joint)
    builder.add_articulation(joints, label="humanoid")
    if cfg.self_collision:
        for a, c in spec.EXTRA_COLLISION_EXCLUSIONS:
            builder.add_shape_collision_filter_pair(shapes[spec.BODY_NAMES.index(a)], shapes[spec.BODY_NAMES.index(c)])
    else:
        for s in range(len(shapes)):
            for t in range(s + 1, len(shapes)):
                builder.add_shape_collision_filter_pair(shapes[s], shapes[t])
    return bodies
