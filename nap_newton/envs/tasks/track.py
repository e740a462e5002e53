"""``track``: a PHC-style motion tracker. The character follows motion-library clips from reference-state
initialisation at random clip times; the episode ends at the clip's end (a time-out), on a fall, or when the
mean body position error exceeds ``max_error`` (a failure). Clips that fail are sampled more often.

Observations: ``policy`` = proprioception (358) + for each future frame in ``future_frames`` the PHC task
features (576): reference-minus-current body positions (72), rotations (tan-norm of ref * cur^-1, 144),
linear (72) and angular (72) velocities, and reference body positions (72) and rotations (144) relative to the
character; all in the character's heading frame. ``critic`` sees the same.
Reward (PHC's): w_pos exp(-k_pos mean dp^2) + w_rot exp(-k_rot mean angle^2) + w_vel exp(-k_vel mean dv^2)
        + w_ang exp(-k_ang mean dw^2), every term in [0, w]; the means run over bodies *and* x, y, z (PHC's
        ``.mean(-1).mean(-1)``), so 5 cm of error on every body along one axis gives exp(-100 * 0.05^2 / 3) = 0.92.
Clock: the reference time is the clip time the world started at plus the task's own frame counter, which only
``reset_to`` and ``pre_frame`` change: rsl-rl's random initial episode lengths (written into the env's frame
counter to spread time limits) must not move the reference away from the state the world was reset to.
Actions: with ``residual_actions`` the PD targets are the reference's next-frame joint angles plus the
layer's targets (``pd_offset``), so action 0 means open-loop PD on the reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from nap_newton.config import one_of, ranged
from nap_newton.envs.base import PlaysClips, Task
from nap_newton.geometry.rotations import (
    heading_angle,
    quat_conj,
    quat_mul,
    quat_rotate,
    quat_to_axis_angle,
    quat_to_tan_norm,
    yaw_quat,
)
from nap_newton.humanoid import spec
from nap_newton.humanoid.pd import unscale_targets
from nap_newton.motion.categories import CATEGORIES
from nap_newton.motion.library import MotionLibrary, MotionState, read_seats
from nap_newton.paths import project_path

TASK_OBS_PER_FRAME = 72 + 144 + 72 + 72 + 72 + 144  # 576


@dataclass
class TrackCfg:
    motion_library: str = "runs/motion/cmu.npz"  # build it with scripts/build_motion_library.py
    exclude_flags: list[str] = field(default_factory=lambda: ["off the ground plane"])  # report flags to skip
    seats: bool = True  # the library's seats (sitting takes) as static stool tops in every world
    future_frames: list[int] = ranged(ge=1, default_factory=lambda: [1])
    max_error: float = ranged(0.25, gt=0.0)  # mean body position error (m) that ends an episode
    # Actions as residuals on the reference's next-frame joint angles (action 0 = open-loop reference PD),
    # instead of absolute PD targets.
    residual_actions: bool = False
    w_pos: float = ranged(0.5, ge=0.0)
    w_rot: float = ranged(0.3, ge=0.0)
    w_vel: float = ranged(0.1, ge=0.0)
    w_ang: float = ranged(0.1, ge=0.0)
    k_pos: float = ranged(100.0, gt=0.0)
    k_rot: float = ranged(10.0, gt=0.0)
    k_vel: float = ranged(0.1, gt=0.0)
    k_ang: float = ranged(0.1, gt=0.0)
    # per-clip failure rate EMA; sampling weight = failure rate + floor
    fail_weight_momentum: float = ranged(0.9, ge=0.0, lt=1.0)
    fail_weight_floor: float = ranged(0.05, gt=0.0)
    # An observation group "pd_offset": the reference's next-frame joint angles in action units (/ action scale),
    # what a teacher with residual actions adds to label absolute actions (distillation).
    offset_observation: bool = False
    # A fraction of episode starts perturbed (hinge-angle noise, a root velocity kick) so that recoveries are
    # visited and labelled too (distillation).
    perturb_fraction: float = ranged(0.0, ge=0.0, le=1.0)
    perturb_dof_noise: float = ranged(0.1, ge=0.0)  # rad, std
    perturb_root_velocity: float = ranged(0.5, ge=0.0)  # m/s, max per horizontal axis
    start_at_clip_begin: bool = False  # evaluation: start every episode at t = 0
    # train on the usable clips of these motion categories only (motion/categories.py: walk, turn, sit, ...):
    # a subset the tracker can master in a GPU window; evaluation reports it and the rest apart. None: all
    categories: list[str] | None = one_of(None, CATEGORIES)
    # sample only these clips (evaluation); None: the usable ones (flags, categories)
    clips: list[int] | None = ranged(None, ge=0)


def _rel(state_pos, state_rot, root_pos, heading_inv):
    """Body positions/rotations relative to the character: heading frame, root-centred."""
    n, b = state_pos.shape[:2]
    h = heading_inv[:, None].expand(n, b, 4)
    return quat_rotate(h, state_pos - root_pos[:, None]), quat_mul(h, state_rot)


class TrackTask(Task, PlaysClips):
    cfg: TrackCfg

    @staticmethod
    def seat_boxes(cfg: TrackCfg) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """(centre, half extents) of every seat in the library (motion/seats.py): each seated take has its own
        spot far from the others, so all of them stand in every world and only their clip reaches them."""
        path = project_path(cfg.motion_library)
        if not cfg.seats or not path.is_file():
            return []
        return [seat.box() for seat in read_seats(path) if seat is not None]

    @classmethod
    def add_static(cls, cfg: TrackCfg, builder, num_envs: int) -> None:
        import newton
        import warp as wp

        shape = newton.ModelBuilder.ShapeConfig(mu=1.0, restitution=0.0)
        for i, (centre, half) in enumerate(cls.seat_boxes(cfg)):
            builder.add_shape_box(-1, xform=wp.transform(centre, wp.quat_identity()), hx=half[0], hy=half[1],
                                  hz=half[2], cfg=shape, label=f"seat_{i}")  # fmt: skip

    def scenery(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        return [seat.box() for seat in self.lib.seats if seat is not None] if self.cfg.seats else []

    def __init__(self, cfg: TrackCfg, env) -> None:
        super().__init__(cfg, env)
        path = project_path(cfg.motion_library)
        if not path.is_file():
            raise FileNotFoundError(
                f"motion library {cfg.motion_library} not found; build it first from motion files (docs/data.md), e.g. "
                "`python scripts/build_motion_library.py data/cmu --out runs/motion/cmu.npz`"
            )
        self.lib = MotionLibrary(path, device=env.device)
        self.usable = self._usable_clips()
        n, dev = env.num_envs, env.device
        self.clip = torch.zeros(n, dtype=torch.long, device=dev)
        self.t0 = torch.zeros(n, device=dev)
        self.frame = torch.zeros(n, dtype=torch.long, device=dev)  # frames since reset_to: the task's own clock
        self.fail_rate = torch.full((self.lib.num_clips,), 0.5, device=dev)
        self.error = torch.zeros(n, device=dev)
        # The reference one frame ahead, shared by the observation, the next frame's PD offset and that frame's
        # reward (``pre_frame`` makes it the current one): one library lookup a frame, where there were two and
        # one or two of the joint angles alone. Whatever moves the clock (a frame, a reset) drops the memos.
        self._ahead: MotionState | None = None
        self._ref: MotionState | None = None

    def _usable_clips(self) -> torch.Tensor:
        """The clips to sample: ``clips`` if given, else those ``usable_clips`` keeps (the flagged and, with
        ``categories``, the other categories left out; said on stdout)."""
        keep = torch.zeros(self.lib.num_clips, dtype=torch.bool)
        if self.cfg.clips is not None:
            keep[list(self.cfg.clips)] = True
            return keep.to(self.env.device)
        from nap_newton.motion.quality import usable_clips

        clips, flagged = usable_clips(self.lib, self.cfg.exclude_flags, self.cfg.categories)
        keep[clips] = True
        if flagged:
            names = ", ".join(Path(self.lib.sources[c]).stem for c in flagged)
            print(f"[track] leaving out {len(flagged)} of {self.lib.num_clips} clips flagged "
                  f"{self.cfg.exclude_flags}: {names}")  # fmt: skip
        if self.cfg.categories is not None:
            minutes = float(self.lib.clip_duration[clips].sum()) / 60
            print(f"[track] the {len(clips)} usable clips ({minutes:.1f} min) of the categories "
                  f"{', '.join(self.cfg.categories)}")  # fmt: skip
        return keep.to(self.env.device)

    def ref_time(self, offset_frames: int = 0) -> torch.Tensor:
        return self.t0 + (self.frame + offset_frames).float() * self.env.frame_dt

    def reference(self, offset_frames: int = 0) -> MotionState:
        if offset_frames == 1:
            return self._reference_ahead()
        return self.lib.state(self.clip, self.ref_time(offset_frames))

    def _reference_ahead(self) -> MotionState:
        """The reference at the next frame, looked up once until the clock moves."""
        if self._ahead is None:
            self._ahead = self.lib.state(self.clip, self.ref_time(1))
        return self._ahead

    def reference_targets(self) -> torch.Tensor:
        if self._ahead is not None:
            return self._ahead.dof_pos
        return self.lib.dof_pos(self.clip, self.ref_time(1))

    @property
    def residual_actions(self) -> bool:
        return self.cfg.residual_actions

    def reset(self, env_ids: torch.Tensor) -> None:
        n = len(env_ids)
        weights = (self.fail_rate + self.cfg.fail_weight_floor) * self.usable.float()
        clips = self.lib.sample_clips(n, weights=weights)
        if self.cfg.start_at_clip_begin:
            times = torch.zeros(n, device=self.env.device)
        else:
            times = self.lib.sample_times(clips, end_margin=0.5)
        self.reset_to(env_ids, clips, times)

    def reset_to(self, env_ids: torch.Tensor, clips: torch.Tensor, times: torch.Tensor) -> None:
        """Reference-state initialisation: worlds ``env_ids`` take the state of ``clips`` at ``times``."""
        self.clip[env_ids] = clips
        self.t0[env_ids] = times
        self.frame[env_ids] = 0
        self._ahead = self._ref = None
        ref = self.lib.state(clips, times)
        dof, lin = ref.dof_pos, ref.root_lin_vel
        c = self.cfg
        if c.perturb_fraction > 0 and not c.start_at_clip_begin:
            hit = (torch.rand(len(env_ids), device=dof.device) < c.perturb_fraction)[:, None].float()
            dof = dof + hit * torch.randn_like(dof) * c.perturb_dof_noise
            kick = (torch.rand_like(lin) * 2 - 1) * c.perturb_root_velocity
            kick[:, 2] = 0.0
            lin = lin + hit * kick
        self.scene.reset(
            env_ids,
            ref.root_pos,
            ref.root_rot,
            dof,
            root_lin_vel=lin,
            root_ang_vel=ref.root_ang_vel,
            dof_vel=ref.dof_vel,
        )

    def on_episode_end(self, env_ids: torch.Tensor, failed: torch.Tensor) -> None:
        """Update the per-clip failure rates that weight clip sampling: an EMA step per ended episode; the k
        episodes of a clip that end in the same step move its rate k steps toward their mean failure. Batched
        (no per-episode Python loop): at 4096 worlds hundreds of episodes can end in one step."""
        clips = self.clip[env_ids]
        count = torch.bincount(clips, minlength=self.lib.num_clips).to(self.fail_rate.dtype)
        fails = torch.bincount(clips, weights=failed.to(self.fail_rate.dtype), minlength=self.lib.num_clips)
        keep = self.cfg.fail_weight_momentum**count  # 1 where no episode of the clip ended
        self.fail_rate.mul_(keep).add_((1 - keep) * fails / count.clamp_min(1))

    # ----- per frame -----
    def pre_frame(self) -> None:
        """The frame about to be simulated: advance the reference clock (the reward and termination of this frame
        compare the state after physics with the reference one frame on)."""
        self.frame += 1
        # the last frame's "one frame ahead" (None if a reset came since) is this frame's reference
        self._ref, self._ahead = self._ahead, None

    def pd_offset(self) -> torch.Tensor | None:
        return self.reference_targets() if self.cfg.residual_actions else None

    def _current_ref(self) -> MotionState:
        if self._ref is None:
            self._ref = self.reference()
        return self._ref

    def observations(self) -> dict[str, torch.Tensor]:
        s = self.scene
        prop = self.env.proprioception()
        root, heading_inv = s.root_pos, yaw_quat(-heading_angle(s.root_rot))
        cur_pos, cur_rot = _rel(s.body_pos, s.body_rot, root, heading_inv)
        n = self.env.num_envs
        h = heading_inv[:, None].expand(n, spec.NUM_BODIES, 4)
        feats = [prop]
        for k in self.cfg.future_frames:
            ref = self.reference(k)
            ref_pos, ref_rot = _rel(ref.body_pos, ref.body_rot, root, heading_inv)
            feats += [
                (ref_pos - cur_pos).reshape(n, -1),
                quat_to_tan_norm(quat_mul(ref_rot, quat_conj(cur_rot))).reshape(n, -1),
                quat_rotate(h, ref.body_lin_vel - s.body_lin_vel).reshape(n, -1),
                quat_rotate(h, ref.body_ang_vel - s.body_ang_vel).reshape(n, -1),
                ref_pos.reshape(n, -1),
                quat_to_tan_norm(ref_rot).reshape(n, -1),
            ]
        obs = torch.cat(feats, dim=-1)
        out = {"policy": obs, "critic": obs}
        if self.cfg.offset_observation:
            out["pd_offset"] = unscale_targets(self.reference_targets())
        return out

    def reward(self) -> dict[str, torch.Tensor]:
        s, c = self.scene, self.cfg
        ref = self._current_ref()
        # PHC averages the squared components (x, y, z) and the bodies; the rotation error is one angle per body
        dp = ((ref.body_pos - s.body_pos) ** 2).mean(-1).mean(-1)
        dr = (quat_to_axis_angle(quat_mul(ref.body_rot, quat_conj(s.body_rot))) ** 2).sum(-1).mean(-1)
        dv = ((ref.body_lin_vel - s.body_lin_vel) ** 2).mean(-1).mean(-1)
        dw = ((ref.body_ang_vel - s.body_ang_vel) ** 2).mean(-1).mean(-1)
        self.error = (ref.body_pos - s.body_pos).norm(dim=-1).mean(-1)
        return {
            "pos": c.w_pos * torch.exp(-c.k_pos * dp),
            "rot": c.w_rot * torch.exp(-c.k_rot * dr),
            "vel": c.w_vel * torch.exp(-c.k_vel * dv),
            "ang_vel": c.w_ang * torch.exp(-c.k_ang * dw),
        }

    def terminated(self) -> torch.Tensor:
        return self.error > self.cfg.max_error

    def truncated(self) -> torch.Tensor:
        """The clip ends (a time-out) when the next frame's target would lie past its last frame; the margin keeps
        float32 rounding (89 * float32(1/30) > 89 / 30) from cutting the last frame off."""
        return self.ref_time(1) > self.lib.clip_duration[self.clip] + 1e-4

    def log(self) -> dict[str, torch.Tensor]:
        return {"/track/mean_error_m": self.error.mean(), "/track/clip_fail_rate": self.fail_rate[self.usable].mean()}
