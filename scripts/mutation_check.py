#!/usr/bin/env python3
"""Plant plausible bugs one at a time in a temporary copy of the checkout, run the tests that should catch each,
and print which survive. A test suite that lets a plant survive does not test what it claims to.

Each mutation replaces one exact snippet of one file (it must occur exactly once, so a refactor that moves the
code makes the mutation fail loudly rather than pass silently). Exit status 1 when fewer than --min-caught of
the mutations are caught. Developer tooling: it lives in scripts/, not in the installed package.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    name: str
    area: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]  # pytest arguments: files, node ids, -k expressions


M = Mutation
MUTATIONS: tuple[Mutation, ...] = (
    # the six the issue found surviving
    M("knees swapped in the SMPL name table", "humanoid", "nap_newton/humanoid/spec.py",
      '    "L_Knee",\n    "R_Knee",\n', '    "R_Knee",\n    "L_Knee",\n',
      ("tests/test_values.py::test_smpl_order_and_maps_are_the_literal_tables",)),
    M("tracking angular-velocity kernel with its exponent's sign flipped", "tasks", "nap_newton/envs/tasks/track.py",
      "c.w_ang * torch.exp(-c.k_ang * dw)", "c.w_ang * torch.exp(c.k_ang * dw)",
      ("tests/test_track.py", "-k", "by_hand")),
    M("knee's 5-rad action scale on the Z hinge", "humanoid", "nap_newton/humanoid/spec.py",
      "scale[3 * (BODY_NAMES.index(name) - 1) + 1] = 5.0", "scale[3 * (BODY_NAMES.index(name) - 1) + 2] = 5.0",
      ("tests/test_values.py", "-k", "action_scale")),
    M("proprioception in the full root frame, not the heading frame", "features", "nap_newton/humanoid/features.py",
      "heading_inv = yaw_quat(-heading_angle(root_rot))[:, None, :]", "heading_inv = quat_conj(root_rot)[:, None, :]",
      ("tests/test_values.py", "-k", "proprioception")),
    M("tracking observation's reference-minus-current reversed", "tasks", "nap_newton/envs/tasks/track.py",
      "(ref_pos - cur_pos).reshape(n, -1)", "(cur_pos - ref_pos).reshape(n, -1)",
      ("tests/test_track.py", "-k", "sign_and_frame")),
    M("compact state's joint rotations as tan-norm instead of 6-D", "features", "nap_newton/humanoid/features.py",
      "joints = quat_to_6d(local_rotations(dof_pos))", "joints = quat_to_tan_norm(local_rotations(dof_pos))",
      ("tests/test_values.py", "-k", "compact_state")),
    # simulation
    M("a fixed-base humanoid's hinge views offset by the free root's coordinates", "sim", "nap_newton/sim/scene.py",
      "self._rq, self._rqd = (0, 0) if self.fixed_base else (ROOT_Q, ROOT_QD)",
      "self._rq, self._rqd = (ROOT_Q, ROOT_QD)",
      ("tests/test_values.py", "-k", "holding")),
    M("left toe gains copied from the ankle row", "humanoid", "nap_newton/humanoid/spec.py",
      '1000.0, 500, 50),\n    BodySpec("R_Hip"', '1000.0, 800, 80),\n    BodySpec("R_Hip"',
      ("tests/test_humanoid.py", "-k", "spec_table")),
    M("one of the ten extra collision exclusions dropped", "humanoid", "nap_newton/humanoid/spec.py",
      '    ("L_Knee", "R_Toe"),\n', "",
      ("tests/test_humanoid.py", "-k", "compiled_model")),
    M("physics substep one fifth of the control step, not a quarter", "sim", "nap_newton/sim/scene.py",
      "self.sim_dt = self.control_dt / cfg.substeps", "self.sim_dt = self.control_dt / (cfg.substeps + 1)",
      ("tests/test_values.py", "-k", "free_fall")),
    M("the task's PD offset not added", "sim", "nap_newton/envs/base.py",
      "self.scene.pd_targets.copy_(pd_targets if offset is None else pd_targets + offset)",
      "self.scene.pd_targets.copy_(pd_targets)",
      ("tests/test_track.py", "-k", "action_zero_means")),
    M("divergence guard needs every symptom at once", "sim", "nap_newton/envs/base.py",
      "return ~finite | fast | far | overflowed", "return ~finite & fast & far & overflowed",
      ("tests/test_env.py", "-k", "diverged")),
    M("the contact-overflow flags never read", "sim", "nap_newton/sim/scene.py",
      "flags = wp.to_torch(self._overflow).reshape(-1)",
      "flags = torch.zeros(self.num_envs, dtype=torch.int32, device=self.torch_device)",
      ("tests/test_sim.py", "-k", "overflowed_contact_pool")),
    M("the dataset judges failure at the training's 0.25 m", "data", "nap_newton/cli/collect_latent_dataset.py",
      "max(task_cfg.max_error, EVAL_FAIL_ERROR_M)", "task_cfg.max_error",
      ("tests/test_prior.py", "-k", "judges_failure")),
    M("a time-capped run's progress line gives the ETA of iterations that will not run", "train",
      "nap_newton/rl/runner.py", "if cap is not None and elapsed + left > cap:", "if False:",
      ("tests/test_train.py", "-k", "counts_down")),
    M("a clean pass's identical copies of a clip all kept", "data", "nap_newton/data/collect.py",
      "for i, name in enumerate(names * (copies if _random(p) else 1)):", "for i, name in enumerate(names * copies):",
      ("tests/test_prior.py", "-k", "repeats")),
    M("the prior stage's dataset repeats not given to the collector", "chain", "nap_newton/chain/stages.py",
      '"--repeats", str(st.dataset_repeats)]', '"--repeats", "1"]',
      ("tests/test_chain.py", "-k", "trains_every_window")),
    M("only a control step's last substep read for overflow", "sim", "nap_newton/sim/scene.py",
      "    acc[i] = acc[i] | flags[i]", "    acc[i] = flags[i]",
      ("tests/test_sim.py", "-k", "overflowed_contact_pool")),
    M("frames with a contact overflow not counted for the training log", "sim", "nap_newton/envs/base.py",
      "self._overflow_count[1] += overflowed.any()", "self._overflow_count[1] += 0",
      ("tests/test_env.py", "-k", "contact_overflow")),
    M("an evaluation's contact overflows not reported", "eval", "nap_newton/eval/episodes.py",
      'return {"contact_overflow_frames": over}', 'return {"contact_overflow_frames": 0}',
      ("tests/test_env.py", "-k", "contact_overflow")),
    M("the NaP configs' contact capacity back to the tracker's 96", "sim", "rsl_configs/nap_base.yaml",
      "    nconmax: 160\n", "    nconmax: 96\n",
      ("tests/test_sim.py", "-k", "lying_down")),
    M("a diverged world's NaN reward passed on", "sim", "nap_newton/envs/base.py",
      "terms = {k: torch.where(diverged, 0.0, v) for k, v in self.task.reward().items()}",
      "terms = dict(self.task.reward())",
      ("tests/test_env.py", "-k", "diverged")),
    # features
    M("proprioception's velocities left in the world frame", "features", "nap_newton/humanoid/features.py",
      "lin = quat_rotate(heading_inv, body_lin_vel)", "lin = body_lin_vel",
      ("tests/test_values.py", "-k", "proprioception")),
    M("canonical frame origin keeps the root height", "features", "nap_newton/humanoid/features.py",
      "origin[..., 2] = 0.0", "origin[..., 2] = origin[..., 2]",
      ("tests/test_values.py", "-k", "compact_state")),
    # tasks
    M("tracking reference clock frozen", "tasks", "nap_newton/envs/tasks/track.py",
      "self.frame += 1", "self.frame += 0",
      ("tests/test_track.py", "-k", "fresh_run")),
    M("tracking termination threshold doubled", "tasks", "nap_newton/envs/tasks/track.py",
      "return self.error > self.cfg.max_error", "return self.error > 2 * self.cfg.max_error",
      ("tests/test_track.py", "-k", "termination")),
    M("failure-rate EMA moves one step however many episodes ended", "tasks", "nap_newton/envs/tasks/track.py",
      "keep = self.cfg.fail_weight_momentum**count", "keep = self.cfg.fail_weight_momentum ** count.clamp(max=1)",
      ("tests/test_track.py", "-k", "failing_clips")),
    M("a reset leaves the shared next-frame reference in place", "tasks", "nap_newton/envs/tasks/track.py",
      "        self._ahead = self._ref = None\n", "        self._ref = None\n",
      ("tests/test_track.py", "-k", "shared_reference")),
    M("a frame keeps the last frame's next-frame reference", "tasks", "nap_newton/envs/tasks/track.py",
      "self._ref, self._ahead = self._ahead, None", "self._ref = self._ahead",
      ("tests/test_track.py", "-k", "shared_reference")),
    M("the on-tile share counts frames a world no longer lives", "eval", "nap_newton/eval/episodes.py",
      "on = alive & frame_env.curriculum.on_own_tile", "on = frame_env.curriculum.on_own_tile",
      ("tests/test_nap_terrain.py", "-k", "share_of_an_episode")),
    M("a tile's rows and columns swapped", "eval", "nap_newton/terrain/curriculum.py",
      "return (cell[:, 0] == self.levels) & (cell[:, 1] == self.columns)",
      "return (cell[:, 1] == self.levels) & (cell[:, 0] == self.columns)",
      ("tests/test_terrain.py", "-k", "grid_of_the_generator")),
    M("stand's stillness kernel ten times softer", "tasks", "nap_newton/envs/tasks/stand.py",
      "torch.exp(-2.0 * (s.root_lin_vel[:, :2] ** 2)", "torch.exp(-0.2 * (s.root_lin_vel[:, :2] ** 2)",
      ("tests/test_values.py", "-k", "stand_reward")),
    M("pushes spin the root instead of moving it", "tasks", "nap_newton/envs/tasks/stand.py",
      "self.scene.joint_qd[due, 0:2] += dv", "self.scene.joint_qd[due, 3:5] += dv",
      ("tests/test_values.py", "-k", "push")),
    M("success taken from the time-out, not the task's rule", "tasks", "nap_newton/envs/chunked.py",
      "success=fe.task.success(ids, fell[ids]),", "success=~fell[ids],",
      ("tests/test_compose.py", "-k", "success")),
    M("task's static geometry never added", "tasks", "nap_newton/envs/base.py",
      "statics.append(lambda b: task_cls.add_static(task_cfg, b, self.num_envs))", "pass",
      ("tests/test_compose.py", "-k", "box")),
    # chunking
    M("frames inside a chunk discounted by gamma per frame", "chunking", "nap_newton/envs/chunked.py",
      "reward += self.frame_weights[i] * live * out.reward", "reward += self.gamma**i * live * out.reward",
      ("tests/test_env.py", "-k", "chunk_of_four")),
    M("a world keeps collecting reward after it ended mid-chunk", "chunking", "nap_newton/envs/chunked.py",
      "            alive &= ~ended\n", "            alive = alive\n",
      ("tests/test_env.py", "-k", "stops_accumulating")),
    # rsl-rl bridge
    M("observations handed to rsl-rl without a copy", "rl", "nap_newton/rl/vecenv.py",
      "{k: v.clone() for k, v in obs.items()}", "{k: v for k, v in obs.items()}",
      ("tests/test_env.py", "tests/test_terrain.py", "-k", "clones or spawns_on_tiles")),
    M("random initial lengths written in chunks, not frames", "rl", "nap_newton/rl/vecenv.py",
      "fe.frame_count.copy_(value.to(fe.frame_count) * self.unwrapped.chunk)",
      "fe.frame_count.copy_(value.to(fe.frame_count))",
      ("tests/test_env.py", "-k", "episode_length_buf")),
    M("tensorboard steps of a killed run kept", "rl", "nap_newton/rl/runner.py",
      "runner.purge_step = runner.current_learning_iteration", "runner.purge_step = None",
      ("tests/test_reliability.py", "-k", "tensorboard")),
    M("ledger counts iterations as samples", "rl", "nap_newton/rl/ledger.py",
      "env_frames=iterations * self.frames_per_iteration,", "env_frames=iterations,",
      ("tests/test_train.py", "-k", "two_iterations")),
    M("config ranges never checked", "rl", "nap_newton/config.py",
      "            check_range(kwargs[key], bounds, path)\n", "            pass\n",
      ("tests/test_config_and_cli.py", "-k", "out_of_range_numbers")),
    # motion
    M("resampling snaps to the nearest frame", "motion", "nap_newton/motion/retarget.py",
      "a = (t - i0)[:, None]", "a = np.round(t - i0)[:, None]",
      ("tests/test_values.py", "-k", "non_integer")),
    M("library linear velocities of the body origins, not the centres of mass", "motion",
      "nap_newton/humanoid/features.py",
      "v = torch.stack(lin_origin, dim=-2) + torch.cross(w, quat_rotate(rot, com.expand_as(pos)), dim=-1)",
      "v = torch.stack(lin_origin, dim=-2)",
      ("tests/test_motion.py", "-k", "velocities")),
    M("ASF/AMC reader lets nan through", "motion", "nap_newton/motion/asf_amc.py",
      "if not all(math.isfinite(v) for v in vals):", "if False:",
      ("tests/test_motion.py", "-k", "asf_amc_errors")),
    # terrain
    M("height-map samples at cell corners, not centres", "terrain", "nap_newton/terrain/heightmap.py",
      "g = (np.arange(n) + 0.5) * spacing - size / 2", "g = np.arange(n) * spacing - size / 2",
      ("tests/test_values.py", "-k", "height_map_offsets")),
    M("terrain slopes of any steepness accepted", "terrain", "nap_newton/terrain/spec.py",
      'if k == "slope_deg" and max(abs(v) for v in rng) > MAX_SLOPE_DEG:', "if False:",
      ("tests/test_terrain.py", "-k", "malformed")),
    # evaluation
    M("jerk from the second difference", "eval", "nap_newton/eval/episodes.py",
      "d3 = body_pos[3:] - 3 * body_pos[2:-1] + 3 * body_pos[1:-2] - body_pos[:-3]",
      "d3 = body_pos[3:] - 2 * body_pos[2:-1] + body_pos[1:-2] - 0 * body_pos[:-3]",
      ("tests/test_values.py", "-k", "jerk")),
    M("running jerk meter counts frames after the episode ended", "eval", "nap_newton/eval/episodes.py",
      "use = alive & (self.count >= 3)", "use = self.count >= 3",
      ("tests/test_compose.py", "-k", "jerk_meter")),
    # NaP: PPO with the bound loss, the tasks
    M("bound loss on the excess's absolute value, not its square", "nap", "nap_newton/rl/ppo.py",
      "return (over.square() + under.square()).sum(dim=-1).mean()",
      "return (over.abs() + under.abs()).sum(dim=-1).mean()",
      ("tests/test_nap_ppo.py", "-k", "by_hand")),
    M("bound loss applied with a small coefficient where 0 was asked", "nap", "nap_newton/rl/ppo.py",
      "self.symmetry = BoundLoss(bound_loss_coef, action_bound)",
      "self.symmetry = BoundLoss(bound_loss_coef + 1e-3, action_bound)",
      ("tests/test_nap_ppo.py", "-k", "bit_for_bit")),
    M("no LayerNorm before the middle layers", "nap", "nap_newton/rl/models.py",
      "layers += [nn.LayerNorm(a), nn.Linear(a, b), resolve_nn_activation(activation)]",
      "layers += [nn.Linear(a, b), resolve_nn_activation(activation)]",
      ("tests/test_nap_ppo.py", "-k", "layout")),
    M("far-goal stability penalty outside 6 m too", "nap", "nap_newton/envs/tasks/goal.py",
      "torch.where(d < c.far_radius, c.beta2, 0.0)", "torch.where(d < c.far_radius, c.beta2, c.beta2)",
      ("tests/test_nap_tasks.py", "-k", "goal")),
    M("far-goal speed threshold ignored", "nap", "nap_newton/envs/tasks/goal.py",
      "torch.where(v > c.v_threshold, v, 0.0)", "v",
      ("tests/test_nap_tasks.py", "-k", "goal_reward")),
    M("hold timer does not restart after a break", "nap", "nap_newton/envs/tasks/common.py",
      "self.count = torch.where(condition, self.count + 1, torch.zeros_like(self.count))",
      "self.count = self.count + condition.long()",
      ("tests/test_nap_tasks.py", "-k", "fifteenth")),
    M("velocity reward's heading weight without the 0.05", "nap", "nap_newton/envs/tasks/velocity.py",
      "lam = e / (e + c.heading_eps)", "lam = e",
      ("tests/test_nap_tasks.py", "-k", "velocity_reward")),
    M("velocity error counted during the transition", "nap", "nap_newton/envs/tasks/velocity.py",
      "after = self.env.frame_count > c.transition_frames", "after = self.env.frame_count >= 0",
      ("tests/test_nap_tasks.py", "-k", "transition")),
    M("sofa behind the character on the wrong side", "nap", "nap_newton/envs/tasks/sit.py",
      "xy=dist[:, None] * unit_xy(yaw)", "xy=-dist[:, None] * unit_xy(yaw)",
      ("tests/test_nap_tasks.py", "-k", "sofa_placement")),
    # motion clean-up
    M("planting adds the slip instead of removing it", "motion", "nap_newton/motion/contacts.py",
      "step = -np.where(total > 0, mean * np.minimum(total, 1.0), 0.0)",
      "step = np.where(total > 0, mean * np.minimum(total, 1.0), 0.0)",
      ("tests/test_contacts.py", "-k", "pinned")),
    M("a rotation jump bridged wherever it lands", "motion", "nap_newton/motion/retarget.py",
      "q[a + 2 : min(n, a + 2 + longest), j]) < max_step_rad / 2", "q[a + 2 : min(n, a + 2 + longest), j]) < 10.0",
      ("tests/test_values.py", "-k", "come_back")),
    M("a rotation spike bridged one frame short of its end", "motion", "nap_newton/motion/retarget.py",
      "[:, None] / (c - a)", "[:, None] / (c - a + 1)",
      ("tests/test_values.py", "-k", "spike_is_bridged")),
    M("rotation spikes up to 0.5 s less one frame", "motion", "nap_newton/motion/retarget.py",
      "min(n, a + 2 + longest)", "min(n, a + 1 + longest)",
      ("tests/test_values.py", "-k", "come_back")),
    M("a flip a clip ends in left as it is", "motion", "nap_newton/motion/retarget.py",
      "elif n - 1 - a <= longest:", "elif False:",
      ("tests/test_values.py", "-k", "gradually")),
    M("a flip a clip starts in repaired one frame short", "motion", "nap_newton/motion/retarget.py",
      "out[: a + 1, j] = q[a + 1, j]", "out[:a, j] = q[a + 1, j]",
      ("tests/test_values.py", "-k", "gradually")),
    M("the loader skips the rotation-spike bridging", "motion", "nap_newton/motion/loaders.py",
      "clip = ground(despike(resample(clip, fps)))", "clip = ground(resample(clip, fps))",
      ("tests/test_motion.py", "-k", "flipped_toe")),
    M("contact speed threshold ignored", "motion", "nap_newton/motion/contacts.py",
      "feet.append((p[:, 2] - floor < height_m) & (_speed(p, fps) < speed_m_s) & on_floor)",
      "feet.append((p[:, 2] - floor < height_m) & on_floor)",
      ("tests/test_contacts.py", "-k", "synthetic_step")),
    M("swing feet never lifted", "motion", "nap_newton/motion/contacts.py",
      "lift = np.where(contacts.astype(bool), 0.0, np.maximum(clearance_m - low[..., 2], 0.0))",
      "lift = np.zeros_like(low[..., 2])",
      ("tests/test_contacts.py", "-k", "skimming")),
    M("the leg IK's ankle chain with the knee hung on the pelvis", "motion", "nap_newton/motion/contacts.py",
      "forward_kinematics([-1, 0, 1, 2], offsets,", "forward_kinematics([-1, 0, 0, 2], offsets,",
      ("tests/test_contacts.py", "-k", "leg_ik_chain")),
    M("seat top at the pelvis alone, the thighs left out", "motion", "nap_newton/motion/seats.py",
      'SITTING_BODIES = [spec.BODY_NAMES.index(n) for n in ("Pelvis", "L_Hip", "R_Hip")]',
      'SITTING_BODIES = [spec.BODY_NAMES.index(n) for n in ("Pelvis",)]',
      ("tests/test_seats.py", "-k", "thighs")),
    M("a seat back to a block from the floor", "motion", "nap_newton/motion/seats.py",
      "thick = min(SEAT_THICKNESS, self.top)", "thick = self.top",
      ("tests/test_seats.py", "-k", "stool_top")),
    M("seats never put in the tracking scene", "motion", "nap_newton/envs/tasks/track.py",
      "for i, (centre, half) in enumerate(cls.seat_boxes(cfg)):",
      "for i, (centre, half) in enumerate(cls.seat_boxes(cfg)[:0]):",
      ("tests/test_seats.py", "-k", "tracking_world")),
    M("near lock only exact triples (the knee swings its X and Z)", "motion", "nap_newton/motion/retarget.py",
      "ok = np.arccos(cos) <= tol", "ok = np.arccos(cos) <= 1e-12",
      ("tests/test_motion.py", "-k", "wobbling")),
    M("hinge branches on travel alone (no pull toward the zero pose)", "motion", "nap_newton/motion/retarget.py",
      "tol: float = 0.01, rest: float = 0.05)", "tol: float = 0.01, rest: float = 0.0)",
      ("tests/test_motion.py", "-k", "far_branch")),
    M("hinge decomposition without the second branch", "motion", "nap_newton/motion/retarget.py",
      "cands[:, 0], cands[:, 1], cands[:, 2] = one, other, one",
      "cands[:, 0], cands[:, 1], cands[:, 2] = one, one, one",
      ("tests/test_motion.py", "-k", "singularity")),
    M("skating counted at a lift-off step (one frame on the floor is enough)", "motion", "nap_newton/motion/quality.py",
      "both = low & np.concatenate(([False], low[:-1]))", "both = low",
      ("tests/test_contacts.py", "-k", "skating_counts")),
    M("hinge branches chosen greedily (the Viterbi pass never looks back)", "motion", "nap_newton/motion/retarget.py",
      "back[t] = total.argmin(0)", "back[t] = cost.argmin(0)[None].expand_as(back[t])",
      ("tests/test_motion.py", "-k", "180_degrees or singularity")),
    M("a reset keeps the solver's warm start of a diverged world", "sim", "nap_newton/sim/scene.py",
      "self.solver.reset(self.state, world_mask=self._solver_reset_mask, flags=0)", "pass",
      ("tests/test_reliability.py", "-k", "cleanly")),
    # the diffusion prior's internals and the NaP layer's hand-over (issue 27)
    M("history tokens at level 0, not scaled to their stabilisation level", "prior", "nap_newton/prior/diffusion.py",
      "ctx = Context().then(history * scale, at_stab(history))",
      "ctx = Context().then(history, torch.zeros_like(at_stab(history)))",
      ("tests/test_prior_math.py", "-k", "stabilisation")),
    M("the cached context's frames renumbered from 0 in every call", "prior", "nap_newton/prior/diffusion.py",
      "h = h + self.frame_embedding[start : start + n]", "h = h + self.frame_embedding[:n]",
      ("tests/test_prior_math.py", "-k", "cached")),
    M("autoregressive sampling: finished frames never join the context", "prior", "nap_newton/prior/diffusion.py",
      "        ctx.then(frame * scale, at_stab(frame))", "        pass",
      ("tests/test_prior_math.py", "-k", "cached")),
    M("guidance in blocks: every block starts from the first block's noise", "prior", "nap_newton/actions/guidance.py",
      "hist[b], starts[b]", "hist[b], starts[: len(hist[b])]",
      ("tests/test_prior.py", "-k", "blocks")),
    M("a partial inference benchmark drops the other rows of its device", "reliability",
      "nap_newton/cli/bench_inference.py",
      "out = [fresh.pop(key(r), r) for r in old]", "out = [fresh.pop(key(r)) for r in old if key(r) in fresh]",
      ("tests/test_deploy.py", "-k", "partial")),
    M("one noise level per window instead of per frame", "prior", "nap_newton/prior/diffusion.py",
      "k = torch.randint(0, model.cfg.steps, (b, t), generator=generator, device=x0.device)",
      "k = torch.randint(0, model.cfg.steps, (b, 1), generator=generator, device=x0.device).expand(b, t)",
      ("tests/test_prior_math.py", "-k", "independently")),
    M("loss weight SNR without the clip at 5", "prior", "nap_newton/prior/diffusion.py",
      "weight = model.schedule.snr(k).clamp(max=model.cfg.snr_clip)", "weight = model.schedule.snr(k)",
      ("tests/test_prior_math.py", "-k", "min_snr")),
    M("DDIM step re-noises to the current level instead of the next", "prior", "nap_newton/prior/diffusion.py",
      "x = ab_next.sqrt() * x0 + (1 - ab_next).sqrt() * eps", "x = ab.sqrt() * x0 + (1 - ab).sqrt() * eps",
      ("tests/test_prior_math.py", "-k", "oracle")),
    M("token statistics' std without the mean removed", "prior", "nap_newton/prior/dataset.py",
      "std = (s2 / n - mean**2).clamp_min(0).sqrt()", "std = (s2 / n).clamp_min(0).sqrt()",
      ("tests/test_prior_math.py", "-k", "statistics")),
    M("tokens with the state before the latent", "prior", "nap_newton/prior/tokens.py",
      "return torch.cat((z, canonical_states(frames)), dim=-1)",
      "return torch.cat((canonical_states(frames), z), dim=-1)",
      ("tests/test_prior_math.py", "-k", "layout")),
    M("the decoder given normalised latents", "prior", "nap_newton/actions/nap.py",
      "out = self.stats.denormalise(self.sample(history, noise, anchor, env))",
      "out = self.sample(history, noise, anchor, env)",
      ("tests/test_prior_math.py", "-k", "decoder")),
    M("a reset world's stale history read as real frames", "prior", "nap_newton/actions/nap.py",
      "have = self.count.clamp(max=h)", "have = torch.full_like(self.count, h)",
      ("tests/test_prior.py", "-k", "decodes_the_priors or share_one")),
    M("guidance anchored at the live root, not the first real frame", "prior", "nap_newton/actions/nap.py",
      'pos[ids], rot[ids] = past["root_pos"][:, 0], past["root_rot"][:, 0]', "pass",
      ("tests/test_prior.py", "-k", "share_one")),
    # reliability (issue 28)
    M("a fresh run accepted into a folder holding a run", "reliability", "nap_newton/rl/rundir.py",
      "    if resume is None:\n        raise RunDirError(", "    if False:\n        raise RunDirError(",
      ("tests/test_reliability.py", "-k", "fresh_run")),
    M("the ledger keeps the iterations of an unreadable checkpoint", "reliability", "nap_newton/cli/train.py",
      "        ledger.keep_until(runner.current_learning_iteration)", "        pass",
      ("tests/test_reliability.py", "-k", "truncated")),
    M("a root faster than 50 m/s let through", "reliability", "nap_newton/motion/skeleton.py",
      "bad = np.flatnonzero(~np.isfinite(speed) | (speed > MAX_SPEED))", "bad = np.flatnonzero(~np.isfinite(speed))",
      ("tests/test_motion.py", "-k", "absurd")),
    M("a NaP policy's chunk and prior not checked on load", "reliability", "nap_newton/rl/checkpoints.py",
      "if k in made and made[k] != v}", "if k in made and made[k] != v and not k.endswith(('_id', 'chunk'))}",
      ("tests/test_nap_tasks.py", "-k", "another_chunk")),
    M("PPO's time limit read only at a chunk's end", "reliability", "nap_newton/rl/runner.py",
      "                and not self.is_distributed\n", "                and self.is_distributed\n",
      ("tests/test_reliability.py", "-k", "time_limit")),
    M("the prior's time limit read only at a save", "reliability", "nap_newton/prior/train.py",
      "if step % cfg.save_every == 0 or step == end or out_of_time:", "if step % cfg.save_every == 0 or step == end:",
      ("tests/test_prior.py", "-k", "deadline")),
    # the training subset (issue 26)
    M("a training subset that keeps every category", "motion", "nap_newton/motion/quality.py",
      "(wanted is None or lib.categories[c] in wanted)", "(wanted is None or True)",
      ("tests/test_motion.py", "-k", "training_subset")),
    M("a tracker that samples outside its subset", "tasks", "nap_newton/envs/tasks/track.py",
      "usable_clips(self.lib, self.cfg.exclude_flags, self.cfg.categories)",
      "usable_clips(self.lib, self.cfg.exclude_flags)",
      ("tests/test_track.py", "-k", "training_subset")),
    M("the prior's dataset collected beyond the latent model's subset", "prior",
      "nap_newton/cli/collect_latent_dataset.py",
      "usable_clips(lib, task_cfg.exclude_flags, task_cfg.categories)", "usable_clips(lib, task_cfg.exclude_flags)",
      ("tests/test_prior.py", "-k", "training_subset")),
    M("the subset's summary over the rest's clips", "eval", "nap_newton/eval/track.py",
      'summarise([r for r in rows if r["category"] in wanted], training_error_m)',
      'summarise([r for r in rows if r["category"] not in wanted], training_error_m)',
      ("tests/test_track.py", "-k", "subset_by_hand")),
    M("tracking evaluated at the training's termination, not PHC's 0.5 m", "eval", "nap_newton/compose.py",
      "worlds_for_clips(cfg, task_cfg, library, clips, worlds, max_error=fail)",
      "worlds_for_clips(cfg, task_cfg, library, clips, worlds)",
      ("tests/test_track.py", "-k", "half_metre")),
    M("the success at the training threshold ignoring the clip's largest error", "eval", "nap_newton/eval/track.py",
      'strict = [r for r in ok if r["max_error_m"] <= training_error_m]', "strict = ok",
      ("tests/test_track.py", "-k", "subset_by_hand")),
    M("a clip's largest error without the frame that ended it", "eval", "nap_newton/eval/track.py",
      "worst[j] = torch.maximum(worst[j], task.error[m])",
      "worst[j] = torch.maximum(worst[j], torch.where(task.error[m] > task.cfg.max_error, 0.0, task.error[m]))",
      ("tests/test_track.py", "-k", "half_metre")),
    M("repeated tracking runs played without their perturbation", "eval", "nap_newton/eval/track.py",
      "return a + std * torch.randn(a.shape, generator=gen[0], device=a.device, dtype=a.dtype)", "return a",
      ("tests/test_track.py", "-k", "spread_under_perturbed")),
    M("one noise draw reused every frame of a perturbed run", "eval", "nap_newton/eval/track.py",
      "        if not gen:  # on the device the actions come from\n",
      "        gen.clear()\n        if not gen:  # on the device the actions come from\n",
      ("tests/test_values.py", "-k", "perturbed_policy")),
    M("a clip that passes every repeated run counted as changing", "eval", "nap_newton/eval/track.py",
      "if 0 < w < len(runs)]", "if 0 < w <= len(runs)]",
      ("tests/test_values.py", "-k", "spread_over_repeated")),
    M("the spread's median taken as the mean", "eval", "nap_newton/eval/track.py",
      '"median": float(np.median(values))', '"median": float(np.mean(values))',
      ("tests/test_values.py", "-k", "spread_over_repeated")),
    M("a subset target's spread looked up beside the subset, where none is", "chain", "nap_newton/chain/config.py",
      'parent, leaf = parent[:-1], f"subset_{leaf}"', "pass",
      ("tests/test_chain.py", "-k", "spread")),
    M("a ratio target's spread from the numerator's runs alone", "chain", "nap_newton/chain/config.py",
      "ratios = [a / b for a, b in", "ratios = [a + 0 * b for a, b in",
      ("tests/test_chain.py", "-k", "ratio")),
    M("a target judged without float slack (0.72 / 0.80 misses >= 0.9)", "chain", "nap_newton/chain/config.py",
      "slack = 1e-9 * max(1.0, abs(v))", "slack = 0.0",
      ("tests/test_chain.py", "-k", "ratio")),
    M("the results table without the targets' spread", "chain", "nap_newton/cli/results_table.py",
      "{t['value']}{spread_text(t)} (", "{t['value']} (",
      ("tests/test_chain.py", "-k", "spread")),
    M("clips taken in their given order by fewer worlds, not the longest first", "eval", "nap_newton/envs/clips.py",
      "order = list(range(count)) if n == count else sorted(range(count), key=lambda j: -lengths[j])",
      "order = list(range(count))",
      ("tests/test_track.py", "-k", "in_turn")),
    M("a clip's largest error judged under the clip its world played before", "eval", "nap_newton/eval/track.py",
      "        on_clip[ids] = True\n        playing.copy_(job)\n", "        on_clip[ids] = True\n",
      ("tests/test_track.py", "-k", "in_turn")),
    M("a clip's frames recorded under its world's index", "eval", "nap_newton/eval/track.py",
      "for i, j in zip(live.nonzero().flatten().tolist(), job[live].tolist(), strict=True):",
      "for i, j in zip(live.nonzero().flatten().tolist(), live.nonzero().flatten().tolist(), strict=True):",
      ("tests/test_track.py", "-k", "in_turn")),
    M("the chain's subset not passed to the tracker's evaluation", "chain", "nap_newton/chain/stages.py",
      'cmd += ["--subset", *self.cfg.subset]', "pass",
      ("tests/test_chain.py", "-k", "subset")),
    M("a safety export packs the train.log as committed, without the command's lines", "chain",
      "nap_newton/chain/stages.py",
      'so_far = _kept(self.log.read_text()) if self.log.is_file() else ""', 'so_far = ""',
      ("tests/test_chain.py", "-k", "safety_export")),
    M("a device command's minutes counted from chain.py's start, not the command's", "chain", "nap_newton/cli/chain.py",
      "start = now if args.started is None else args.started", "start = now",
      ("tests/test_chain.py", "-k", "minutes_count")),
    M("a stale stage's input taken from the newest commit, whatever its identity", "chain",
      "nap_newton/chain/history.py", "if blob and content_id(blob) == want:", "if blob:",
      ("tests/test_chain.py", "-k", "stale_stage_is_played")),
    M("the committed train.log without the update's losses", "chain", "nap_newton/chain/stages.py",
      "|Mean \\w+ loss:|", "|", ("tests/test_chain.py", "-k", "keeps_where")),
    M("the far goal registered with another task's classes", "house", "nap_newton/envs/registry.py",
      '"goal": _shipped("goal", "Goal", "nap_goal.yaml")', '"goal": _shipped("reach", "Reach", "nap_goal.yaml")',
      ("tests/test_config_and_cli.py", "-k", "registered_task")),
    M("the error handler imports torch before any work", "house", "nap_newton/cli/errors.py",
      "from nap_newton.rl.rundir import RunDirError",
      "from nap_newton.rl.checkpoints import CheckpointError as _C\nfrom nap_newton.rl.rundir import RunDirError",
      ("tests/test_config_and_cli.py", "-k", "wait_for_the_simulator")),
    M("train.py builds everything before it refuses an unknown task", "house", "nap_newton/cli/train.py",
      "    get_task(args.task)  # an unknown task", "    pass  # an unknown task",
      ("tests/test_config_and_cli.py", "-k", "wait_for_the_simulator")),
    M("a CheckpointError from a script ends in a traceback", "reliability", "nap_newton/cli/errors.py",
      "return checkpoints is not None and isinstance(error, checkpoints.CheckpointError)", "return False",
      ("tests/test_reliability.py", "-k", "yaml_passed")),
    M("the student's teacher network from track.yaml, not from the committed tracker", "chain",
      "nap_newton/chain/stages.py", 'fixed["actor"] = teacher["actor"]', "pass",
      ("tests/test_chain.py", "-k", "every_window")),
    M("a stage's train.log without the iterations' collection and learning seconds", "chain",
      "nap_newton/chain/stages.py", '_PER_ITERATION = r"/track/|(Collection|Learning) time|',
      '_PER_ITERATION = r"/track/|',
      ("tests/test_chain.py", "-k", "keeps_where")),
    M("a device command's output crowded with the per-iteration lines", "chain", "nap_newton/chain/stages.py",
      "and not _LOG_QUIET.search(line)", 'and "Mean" not in line',
      ("tests/test_chain.py", "-k", "keeps_where")),
    M("the far goal's progress counted away from the goal", "tasks", "nap_newton/envs/tasks/goal.py",
      '"goal_progress": self.start_distance[env_ids] - self._ground_distance(env_ids)',
      '"goal_progress": self._ground_distance(env_ids) - self.start_distance[env_ids]',
      ("tests/test_nap_tasks.py", "-k", "goal_progress")),
    M("a waypoint's progress counted from the episode's first goal", "tasks", "nap_newton/envs/tasks/goal.py",
      "        self.goal[env_ids, 2] = self.env.ground_height(xy) + height\n"
      "        self.start_distance[env_ids] = self._ground_distance(env_ids)\n",
      "        self.goal[env_ids, 2] = self.env.ground_height(xy) + height\n",
      ("tests/test_nap_tasks.py", "-k", "goal_progress")),
    M("a stage's train.log without the tasks' episode metrics", "chain", "nap_newton/chain/stages.py",
      '|/episode/(success|fell|diverged):|/episode_metric/"', '|/episode/(success|fell|diverged):"',
      ("tests/test_chain.py", "-k", "keeps_where")),
    M("the results table's MDP steps counted as frames", "chain", "nap_newton/cli/results_table.py",
      "({frames // chunk:,} MDP steps", "({frames:,} MDP steps",
      ("tests/test_nap_tasks.py", "-k", "two_iterations_of_nap")),
    M("the results table's stages by name, not in the chain's order", "chain", "nap_newton/cli/results_table.py",
      'sorted(checkpoints.glob("*/stage.json"), key=rank)', 'sorted(checkpoints.glob("*/stage.json"))',
      ("tests/test_chain.py", "-k", "follows_the_chains_order")),
    M("the plan's focus ignored: next starts a missing stage outside it", "chain", "nap_newton/chain/stages.py",
      "return only or self.cfg.focus", "return only",
      ("tests/test_chain.py", "-k", "focus")),
    M("running a stage that meets its target trains it afresh", "chain", "nap_newton/chain/stages.py",
      'resume = status.state in ("unevaluated", "below", "met")', 'resume = status.state in ("unevaluated", "below")',
      ("tests/test_chain.py", "-k", "every_window")),
    M("a device's unlanded stage not landed again by the next command", "chain", "nap_newton/chain/stages.py",
      'if states is None or tree == states["sent"] or tree != states["base"]:',
      'if states is None or tree == states["sent"]:',
      ("tests/test_chain.py", "-k", "lands_again")),
    M("a stage landed again on the device but not sent back", "chain", "nap_newton/chain/stages.py",
      "shutil.copy(tgz, self.out / tgz.name)", "pass",
      ("tests/test_chain.py", "-k", "lands_again")),
    M("a trained controller's prior not named by its preset", "reliability", "nap_newton/cli/bench_inference.py",
      "CausalDenoiser(c).num_parameters() == params]", "CausalDenoiser(c).num_parameters() == params + 1]",
      ("tests/test_deploy.py", "-k", "trained_controller")),
    M("a scene of one world gets the config's contact capacity, which a fallen humanoid overflows", "reliability",
      "nap_newton/sim/scene.py", "FALLEN_CONTACTS = 160", "FALLEN_CONTACTS = 96",
      ("tests/test_sim.py", "-k", "fallen")),
    # faithful to the paper (issue 27)
    M("terrain curriculum by survival, not by the task's verdict", "faithful", "nap_newton/envs/base.py",
      "self.curriculum.update(env_ids, self.task.success(env_ids, failed))",
      "self.curriculum.update(env_ids, ~failed)",
      ("tests/test_nap_terrain.py", "-k", "verdict")),
    M("far-goal distance not growing with the terrain level", "faithful", "nap_newton/envs/tasks/goal.py",
      "dist = dist * cur.level_fraction(env_ids)", "dist = dist",
      ("tests/test_nap_terrain.py", "-k", "verdict")),
    M("velocity targets never change within an episode", "faithful", "nap_newton/envs/tasks/velocity.py",
      "ids = (self.env.frame_count >= self.next_change)", "ids = (self.env.frame_count < 0)",
      ("tests/test_nap_tasks.py", "-k", "change_within")),
    M("autoregressive guidance blind to the finished frames", "faithful", "nap_newton/prior/guidance.py",
      "cost(torch.cat((done.clone(), x0), 1))", "cost(x0)",
      ("tests/test_prior_math.py", "-k", "identity")),
    # terrain evaluation
    M("a terrain policy evaluated on the curriculum's flat first level", "eval", "nap_newton/envs/base.py",
      "enabled=cfg.terrain_curriculum", "enabled=True",
      ("tests/test_nap_terrain.py", "-k", "every_level")),
    M("a held tile type played on its first column only", "eval", "nap_newton/terrain/curriculum.py",
      "mine[torch.arange(len(self.columns), device=self.device) % len(mine)]", "mine[0]",
      ("tests/test_terrain.py", "-k", "held")),
    M("held worlds moved by their episodes' verdicts", "eval", "nap_newton/terrain/curriculum.py",
      "if env_ids.numel() == 0 or self.held:", "if env_ids.numel() == 0:",
      ("tests/test_terrain.py", "-k", "held")),
    # the device kit
    M("precompiled kernels filed under the module name cut at its first dot", "device",
      "scripts/device/precompile_kernels.py",
      'return f"wcache/{version}/{folder.group(1)}/{file_name}" if folder else None',
      'return f"wcache/{version}/{file_name.split(\'.\')[0]}/{file_name}" if folder else None',
      ("tests/test_config_and_cli.py", "-k", "precompiled_kernels")),
)  # fmt: skip


def _copy_checkout(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files"], cwd=REPO_ROOT, capture_output=True, text=True, check=True).stdout
    for rel in files.splitlines():
        src = REPO_ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)


def run_one(m: Mutation, copy: Path, timeout: float) -> tuple[str, float]:
    """'caught', 'survived', 'timeout' or 'stale' (the snippet is not in the file exactly once)."""
    path = copy / m.file
    text = path.read_text()
    if text.count(m.old) != 1:
        return "stale", 0.0
    path.write_text(text.replace(m.old, m.new))
    env = {**os.environ, "NAP_SHARED": str(REPO_ROOT.parent / "shared"), "PYTHONDONTWRITEBYTECODE": "1"}
    t0 = time.monotonic()
    try:
        r = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly", *m.tests],
            cwd=copy,
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
        )
        outcome = "survived" if r.returncode == 0 else "caught"
        if r.returncode == 5:  # no test collected: the mutation's test list is wrong
            outcome = "stale"
    except subprocess.TimeoutExpired:
        outcome = "timeout"
    finally:
        path.write_text(text)
    return outcome, time.monotonic() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--only", nargs="*", default=None, help="substrings of mutation names or areas to run")
    p.add_argument("--list", action="store_true", help="list the mutations and exit")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds per mutation's test run")
    p.add_argument("--min-caught", type=float, default=0.9, help="fraction that must be caught (exit 1 below it)")
    args = p.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or any(s in m.name or s == m.area for s in args.only)]
    if args.list:
        for m in chosen:
            print(f"[{m.area}] {m.name}: {m.file} -> {' '.join(m.tests)}")
        return 0
    if not chosen:
        print("error: no mutation matches --only", file=sys.stderr)
        return 2
    results: list[tuple[Mutation, str, float]] = []
    with tempfile.TemporaryDirectory(prefix="nap-mutation-") as tmp:
        copy = Path(tmp)
        _copy_checkout(copy)
        for i, m in enumerate(chosen, 1):
            outcome, secs = run_one(m, copy, args.timeout)
            results.append((m, outcome, secs))
            print(f"[{i}/{len(chosen)}] {outcome:>8}  {secs:5.1f} s  [{m.area}] {m.name}", flush=True)
    caught = sum(o == "caught" for _, o, _ in results)
    bad = [(m, o) for m, o, _ in results if o != "caught"]
    print(f"\ncaught {caught} of {len(results)} ({caught / len(results):.0%})")
    for m, o in bad:
        print(f"  {o}: [{m.area}] {m.name} ({m.file})")
    return 0 if caught / len(results) >= args.min_caught else 1


if __name__ == "__main__":
    sys.exit(main())
