"""The frame-level environment: a Scene plus a Task, stepping one frame (one control step) of PD targets.

Tasks compute per-frame observations, rewards and terminations; they never see policies, chunks or rsl-rl.
The chunked action interface (``envs/chunked.py``) sits on top and turns one policy action into k frames.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import newton
import torch

from nap_newton.config import ranged
from nap_newton.geometry.rotations import heading_angle
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import lowest_points, proprioception
from nap_newton.paths import project_path
from nap_newton.sim.scene import (
    OVERFLOW_FIELD,
    UNCONVERGED,
    Scene,
    SceneCfg,
    or_over_worlds,
    overflow_kinds,
)

FOOT_IDS = tuple(spec.BODY_NAMES.index(n) for n in spec.FOOT_BODIES)
NON_FOOT_IDS = tuple(i for i in range(spec.NUM_BODIES) if i not in FOOT_IDS)
HEAD_ID = spec.BODY_NAMES.index("Head")


@dataclass
class TerminationCfg:
    """Reference early termination: pelvis below ``fall_height`` or a non-foot body touching the ground."""

    fall_height: float = ranged(0.15, ge=0.0)
    contact: bool = True
    # a geom whose lowest point is within this of the ground is touching it
    contact_margin: float = ranged(0.01, ge=0.0)
    # Divergence guard: a world whose state is non-finite, whose bodies move faster than these, whose root is
    # this far from the origin, or whose contacts overflowed is a failure that frame (and is reset).
    max_lin_speed: float = ranged(50.0, gt=0.0)  # m/s (a sprinter's hand peaks near 20)
    max_ang_speed: float = ranged(200.0, gt=0.0)  # rad/s
    max_extent: float = ranged(1.0e4, gt=0.0)  # m


@dataclass
class EnvCfg:
    scene: SceneCfg = field(default_factory=SceneCfg)
    episode_length_s: float = ranged(10.0, gt=0.0)
    termination: TerminationCfg = field(default_factory=TerminationCfg)
    terrain: str | None = None  # a terrains/*.yaml curriculum; None: flat ground plane
    terrain_seed: int = 0
    # False: every episode on a tile drawn uniformly from every level and column, whatever the terrain YAML's
    # `curriculum` says (evaluation: rsl_configs/eval_terrain.yaml); a curriculum would start every world on
    # its first level, which is flat
    terrain_curriculum: bool = True


@dataclass
class FrameOutput:
    """What one frame step returns: per-world reward, termination (failure) and truncation (time limit)."""

    reward: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    reward_terms: dict[str, torch.Tensor]
    diverged: torch.Tensor  # the part of ``terminated`` that is the divergence guard's (rewards zeroed there)
    completed: torch.Tensor  # the task was accomplished: the episode ends in a terminal state that is no failure


@dataclass
class Overflows:
    """The solver's overflows over some frames (``FrameEnv.take_overflow_count``): frames simulated, frames in
    which some world lost contacts or constraints to a full buffer, those worlds summed over the frames, the kinds
    seen (``overflow_kinds``), and the same two counts for worlds whose solver only stopped at an iteration limit
    (``UNCONVERGED``: the step stands, the episode goes on)."""

    frames: int
    frames_over: int
    world_frames: int
    kinds: list[str]
    unconverged_frames: int = 0
    unconverged_world_frames: int = 0

    @property
    def any(self) -> bool:
        return bool(self.frames_over or self.unconverged_frames)


@dataclass
class PredictedMotion:
    """A motion model's forecast for the next k frames of some worlds, in the world frame: what a guided sampler
    (actions/guidance.py) asks a task to score, without the task knowing where the forecast came from."""

    root_pos: torch.Tensor  # (m, k, 3) pelvis positions
    root_lin_vel: torch.Tensor  # (m, k, 3) pelvis linear velocities
    body_pos: torch.Tensor | None = None  # (m, k, 24, 3) every body's position, where the forecast has the pose


class Task:
    """Per-frame task logic. Subclasses set ``cfg`` and implement the hooks; ``env`` gives scene access."""

    cfg: Any

    def __init__(self, cfg: Any, env: FrameEnv) -> None:
        self.cfg = cfg
        self.env = env

    @property
    def scene(self) -> Scene:
        return self.env.scene

    def reset(self, env_ids: torch.Tensor) -> None:
        """Place the chosen worlds at a fresh initial state (calls ``scene.reset``)."""
        raise NotImplementedError

    def pre_frame(self) -> None:
        """Events applied before the physics of a frame (pushes, target resampling). Default: none."""

    def observations(self) -> dict[str, torch.Tensor]:
        """Observation groups of the current frame, each (num_envs, dim)."""
        raise NotImplementedError

    def reward(self) -> dict[str, torch.Tensor]:
        """Weighted reward terms of the current frame; their sum is the frame reward."""
        raise NotImplementedError

    def terminated(self) -> torch.Tensor:
        """Task-specific failure on top of the falls the env checks. Default: none."""
        return torch.zeros(self.env.num_envs, dtype=torch.bool, device=self.env.device)

    def completed(self) -> torch.Tensor:
        """Worlds whose task is accomplished this frame (a goal reached and held): the episode ends there as a
        terminal state (no value bootstrap) that is not a failure. Default: none."""
        return torch.zeros(self.env.num_envs, dtype=torch.bool, device=self.env.device)

    def truncated(self) -> torch.Tensor:
        """Task-specific time limits (e.g. the reference clip ended): a time-out, not a failure. Default: none."""
        return torch.zeros(self.env.num_envs, dtype=torch.bool, device=self.env.device)

    @classmethod
    def add_static(cls, cfg: Any, builder: newton.ModelBuilder, num_envs: int) -> None:
        """Static geometry the task needs in the scene (a sofa, a seat), added to the builder before the scene
        is finalised; the task object does not exist yet. A shape added with ``body=-1`` is in every world.
        Default: none."""

    def on_episode_end(self, env_ids: torch.Tensor, failed: torch.Tensor) -> None:
        """Worlds ``env_ids`` finished an episode (``failed``: terminated rather than timed out). Default: none."""

    def success(self, env_ids: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
        """Whether the episodes ending now in ``env_ids`` succeeded, by the task's own rule (called before
        ``on_episode_end`` and the reset, with the state of the frame that ended them). Default: the episode
        ran to its time limit without failing (``stand``, ``track``); goal tasks judge whether the goal was
        reached."""
        return ~failed

    def metrics(self, env_ids: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-episode numbers (one per world in ``env_ids``) for evaluation, e.g. a velocity error, taken when
        the episodes end. Default: none."""
        return {}

    def log(self) -> dict[str, torch.Tensor]:
        """Per-step numbers for the training log (keys start with '/'). Default: none."""
        return {}

    def markers(self) -> dict[str, torch.Tensor]:
        """World positions (num_envs, 3) of the task's targets, for rendering. Default: none."""
        return {}

    def guidance_cost(self, env_ids: torch.Tensor, motion: PredictedMotion) -> torch.Tensor:
        """(m,) a differentiable cost of a forecast motion for worlds ``env_ids`` (lower is better), for
        test-time guidance. Default: the task has none."""
        raise NotImplementedError(f"{type(self).__name__} has no guidance cost (test-time guidance needs one)")

    def scenery(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """Static boxes (centre, half extents; world frame, axis-aligned) to draw in renderings: what
        ``add_static`` put in the scene, for a renderer that never sees the scene. Default: none."""
        return []

    def pd_offset(self) -> torch.Tensor | None:
        """PD targets (num_envs, 69) that the frame env adds to the action layer's targets this frame, e.g. a
        reference pose, so that action 0 means "follow it". Default: none (the layer's targets are absolute)."""
        return None


class SteerableByGoals:
    """What a waypoint commander may ask of a task: goals it sets, a flag telling when one is reached, and an
    episode that goes on after a goal is reached (the commander moves the goal instead). Declared so that a
    commander is refused by name on a task without goals, rather than failing on a missing attribute."""

    reached: torch.Tensor  # (num_envs,) bool: the goal is reached this frame

    def set_goals(self, env_ids: torch.Tensor, xy: torch.Tensor) -> None:
        raise NotImplementedError

    def keep_going_after_goals(self) -> None:
        raise NotImplementedError


class SteerableByVelocity:
    """What a velocity commander may ask of a task: the target ground-plane velocity of some worlds."""

    def set_command(self, env_ids: torch.Tensor, velocity: torch.Tensor) -> None:
        raise NotImplementedError


class PlaysClips:
    """A task that follows clips of a motion library, what the one-world-per-clip rollout (envs/clips.py) and the
    reference-PD baseline need: put worlds at a clip time, the reference, and how actions are read."""

    lib: Any  # motion.library.MotionLibrary
    clip: torch.Tensor  # (num_envs,) the clip each world follows

    def reset_to(self, env_ids: torch.Tensor, clips: torch.Tensor, times: torch.Tensor) -> None:
        raise NotImplementedError

    def reference(self, offset_frames: int = 0) -> Any:
        """The reference state (body positions and rotations, joint angles) ``offset_frames`` ahead."""
        raise NotImplementedError

    def reference_targets(self) -> torch.Tensor:
        """(num_envs, 69) the reference's joint angles one frame ahead: PD targets that replay the clip."""
        raise NotImplementedError

    @property
    def residual_actions(self) -> bool:
        """True when the env already adds the reference to the policy's targets (action 0 replays the clip)."""
        raise NotImplementedError


class FrameEnv:
    """N worlds of one task, stepped frame by frame; knows nothing of actions beyond PD targets. It owns what
    spans episodes: the frame counter for the time limit, the terrain curriculum, and the end-of-episode
    bookkeeping (task hooks, curriculum update, reset)."""

    def __init__(self, cfg: EnvCfg, task_cls: type[Task], task_cfg: Any) -> None:
        self.cfg = cfg
        self.num_envs = cfg.scene.num_envs
        self.terrain = self.sensor = self.curriculum = None
        scene_cfg = cfg.scene
        statics: list[Callable[[newton.ModelBuilder], None]] = []
        if cfg.terrain:
            from nap_newton.terrain.generator import generate
            from nap_newton.terrain.heightmap import add_terrain
            from nap_newton.terrain.spec import load_terrain_cfg

            self.terrain = generate(load_terrain_cfg(project_path(cfg.terrain)), cfg.terrain_seed)
            # heightfield pairs need more contact slots per world: mujoco-warp asks for >= 217 with the
            # spec's geoms, and raises nconmax itself with a warning when it is smaller
            scene_cfg = dataclasses.replace(
                cfg.scene, ground_plane=False, nconmax=max(cfg.scene.nconmax, 256), njmax=max(cfg.scene.njmax, 1024)
            )
            friction = cfg.scene.humanoid.friction
            terrain = self.terrain
            statics.append(lambda b: add_terrain(b, terrain, friction))
        statics.append(lambda b: task_cls.add_static(task_cfg, b, self.num_envs))
        self.scene = Scene(scene_cfg, add_static=lambda b: [add(b) for add in statics])
        self.device = self.scene.torch_device
        if self.terrain is not None:
            from nap_newton.terrain.curriculum import TerrainCurriculum
            from nap_newton.terrain.heightmap import TerrainSensor

            self.sensor = TerrainSensor(self.terrain, self.num_envs, cfg.scene.device)
            self.curriculum = TerrainCurriculum(
                self.terrain, self.num_envs, self.device, enabled=cfg.terrain_curriculum, seed=cfg.terrain_seed
            )
        self.spawn_xy = torch.zeros(self.num_envs, 2, device=self.device)
        self.frame_dt = self.scene.control_dt
        self.max_episode_frames = round(cfg.episode_length_s / self.frame_dt)
        self.frame_count = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._non_foot = torch.tensor(NON_FOOT_IDS, device=self.device)
        self.frame_hooks: list[Callable[[FrameEnv], None]] = []  # called after every frame (recording, ...)
        # frames simulated; frames in which a world lost contacts to an overflow, and in which one only stopped at an
        # iteration limit; the worlds of each summed over the frames (an overflow of the pooled contact buffer flags
        # every world); and each world's bits ORed over the frames (the kinds). Kept on the device (no sync a frame)
        # for the training log: a world that lost contacts ends its episode (``diverged``), an unconverged one not
        self._overflow_count = torch.zeros(5, dtype=torch.long, device=self.device)
        self._overflow_seen = torch.zeros(self.num_envs, dtype=torch.int32, device=self.device)  # each world's bits
        self.task = task_cls(task_cfg, self)
        self.reset(torch.arange(self.num_envs, device=self.device))

    def reset(self, env_ids: torch.Tensor) -> None:
        """Start new episodes in ``env_ids``: at the world's terrain tile (or the origin), then the task's reset."""
        if self.curriculum is not None:
            self.spawn_xy[env_ids] = self.curriculum.origins(env_ids)[:, :2]
        self.task.reset(env_ids)
        self.frame_count[env_ids] = 0

    def end_episodes(self, env_ids: torch.Tensor, failed: torch.Tensor, returns: torch.Tensor) -> None:
        """Episodes in ``env_ids`` ended (``failed``: terminated; ``returns``: undiscounted). The task learns of
        it, the curriculum moves each world by the task's verdict on its episode and hears the returns, and the
        worlds reset."""
        if env_ids.numel() == 0:
            return
        if self.curriculum is not None:  # the task judges the episode, before its end hook and the reset
            self.curriculum.update(env_ids, self.task.success(env_ids, failed))
            self.curriculum.record_returns(returns)
        self.task.on_episode_end(env_ids, failed)
        self.reset(env_ids)

    def spawn_points(self, env_ids: torch.Tensor) -> torch.Tensor:
        """Where new episodes start (n, 3): the world's terrain tile centre, or the origin on flat ground."""
        if self.curriculum is None:
            return torch.zeros(len(env_ids), 3, device=self.device)
        return self.curriculum.origins(env_ids)

    def on_terrain(self, xy: torch.Tensor, margin: float = 0.5) -> torch.Tensor:
        """Points (..., 2) moved inside the terrain's field (``margin`` from its edge), so a target drawn near an
        edge tile stays on ground that exists; unchanged on the flat plane."""
        if self.terrain is None:
            return xy
        sx, sy = self.terrain.size
        lo = torch.tensor([margin, margin], device=xy.device)
        hi = torch.tensor([sx - margin, sy - margin], device=xy.device)
        return torch.maximum(torch.minimum(xy, hi), lo)

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height under points (..., 2): the terrain's, or 0 on the plane."""
        if self.sensor is None:
            return torch.zeros(xy.shape[:-1], device=self.device)
        return self.sensor.heights(xy)

    def height_map(self) -> torch.Tensor:
        """(N, 1024) terrain height minus root height in a 4 x 4 m heading-aligned window around the head
        (zeros minus root height on flat ground, i.e. the same observation a flat terrain gives)."""
        s = self.scene
        head = s.body_pos[:, HEAD_ID]
        heading = heading_angle(s.root_rot)
        if self.sensor is None:
            return (-s.root_pos[:, 2:3]).expand(self.num_envs, 1024)
        return self.sensor.height_map(head, s.root_pos[:, 2], heading)

    def fallen(self) -> torch.Tensor:
        """The configured fall rule: the reference's with ``termination.contact``, else the pelvis alone (the
        paper's, which the NaP tasks end episodes on)."""
        return self.reference_fallen() if self.cfg.termination.contact else self.pelvis_low()

    def reference_fallen(self) -> torch.Tensor:
        """(num_envs,) bool: the reference's fall rule (smpl_humanoid.md): the pelvis low or a non-foot body on
        the ground; evaluations count it (``eval/episodes.py``) whatever the task ends episodes on."""
        return self.pelvis_low() | self.ground_contact()

    def pelvis_low(self) -> torch.Tensor:
        """(num_envs,) bool: the pelvis below the fall height (above the terrain under it, when there is one)."""
        s, t = self.scene, self.cfg.termination
        return s.root_pos[:, 2] - self.ground_height(s.root_pos[:, :2]) < t.fall_height

    def ground_contact(self) -> torch.Tensor:
        """(num_envs,) bool: a non-foot body's lowest point within ``contact_margin`` of the ground under it."""
        s = self.scene
        low = lowest_points(s.body_pos, s.body_rot)[:, self._non_foot]
        if self.sensor is not None:
            low = low - self.ground_height(s.body_pos[:, self._non_foot, :2])
        return (low < self.cfg.termination.contact_margin).any(dim=1)

    def diverged(self, overflowed: torch.Tensor) -> torch.Tensor:
        """(num_envs,) bool: worlds the solver lost (non-finite or absurd state, or ``overflowed``: the scene's
        contact-overflow flags of the frame). The fall test is false for NaN, so without this a lost world would run
        to its time-out and poison PPO's batch."""
        t, s = self.cfg.termination, self.scene
        finite = torch.isfinite(s.body_q).flatten(1).all(1) & torch.isfinite(s.body_qd).flatten(1).all(1)
        fast = (s.body_lin_vel.norm(dim=-1).amax(1) > t.max_lin_speed) | (
            s.body_ang_vel.norm(dim=-1).amax(1) > t.max_ang_speed
        )
        far = s.root_pos.abs().amax(1) > t.max_extent
        return ~finite | fast | far | overflowed

    def take_overflow_count(self) -> Overflows:
        """The frames simulated since the last call and the solver's overflows in them; one device sync."""
        frames, over, slow, worlds, slow_worlds = self._overflow_count.tolist()
        mask = int(or_over_worlds(self._overflow_seen))  # the OR across worlds here, once, not every frame
        self._overflow_count.zero_()
        self._overflow_seen.zero_()
        return Overflows(frames, over, worlds, overflow_kinds(mask), slow, slow_worlds)

    def overflow_message(self, o: Overflows) -> str:
        """The log line's words for the frames of ``o`` in which the solver overflowed: which kind, how many worlds,
        and the config key that gives it room."""

        def fix(kinds: list[str]) -> str:
            keys = sorted({f"env.scene.{OVERFLOW_FIELD[k]}" for k in kinds if k in OVERFLOW_FIELD})
            return f"raise {' or '.join(keys)}" if keys else "see mujoco_warp.OverflowType, SolverMuJoCo.OverflowBits"

        of, total = f"of {o.frames} frames", o.frames * self.num_envs
        lost = [k for k in o.kinds if k not in UNCONVERGED]
        slow = [k for k in o.kinds if k in UNCONVERGED]
        parts = []
        if o.frames_over:
            parts.append(f"the solver overflowed ({', '.join(lost)}) in {o.frames_over} {of}, {o.world_frames} "
                         f"world-frames of {total} ({self.scene.contact_capacity} contacts a world): "
                         f"those worlds' episodes ended there as diverged; {fix(lost)}")  # fmt: skip
        if o.unconverged_frames:
            parts.append(f"the solver stopped at its iteration limit ({', '.join(slow)}) in {o.unconverged_frames} "
                         f"{of}, {o.unconverged_world_frames} world-frames of {total}: those steps "
                         f"stand, less converged (no contacts lost, no episode ended); {fix(slow)} to converge "
                         "them")  # fmt: skip
        return "; ".join(parts)

    def step_frame(self, pd_targets: torch.Tensor) -> FrameOutput:
        """Apply one frame of PD targets (num_envs, 69) on top of the task's offset (``Task.pd_offset``, taken
        before the frame: the reference one frame ahead), simulate, and judge the frame. No auto-reset here."""
        offset = self.task.pd_offset()
        self.scene.pd_targets.copy_(pd_targets if offset is None else pd_targets + offset)
        self.task.pre_frame()
        self.scene.step()
        self.frame_count += 1
        bits = self.scene.overflow_bits()
        slow = self.scene.unconverged_mask
        flagged = torch.stack(((bits & ~slow) != 0, (bits & slow) != 0))  # lost contacts, only unconverged
        self._overflow_count[0] += 1
        self._overflow_count[1:3] += flagged.any(1)
        self._overflow_count[3:5] += flagged.sum(1)
        self._overflow_seen |= bits
        diverged = self.diverged(flagged[0])
        terms = {k: torch.where(diverged, 0.0, v) for k, v in self.task.reward().items()}
        reward = torch.stack(list(terms.values())).sum(0) if terms else torch.zeros(self.num_envs, device=self.device)
        terminated = self.fallen() | self.task.terminated() | diverged
        completed = self.task.completed() & ~terminated
        truncated = (self.frame_count >= self.max_episode_frames) | self.task.truncated()
        for hook in self.frame_hooks:
            hook(self)
        return FrameOutput(reward, terminated, truncated, terms, diverged, completed)

    def observations(self) -> dict[str, torch.Tensor]:
        return self.task.observations()

    def proprioception(self) -> torch.Tensor:
        s = self.scene
        return proprioception(s.body_pos, s.body_rot, s.body_lin_vel, s.body_ang_vel)
