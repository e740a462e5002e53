# The trained chain, one stage at a time (scripts/chain.py; the plan and its numbers: docs/chain.md).
# Each stage reads only the committed checkpoints of the stages it needs (checkpoints/<stage>/model.pt), trains
# for `minutes` of one device command (resuming from its own committed checkpoint when that is fresh), keeps
# `reserve_minutes` for its scene build, export and evaluation, and is judged by `targets` on its evaluation.
#   python scripts/chain.py status
#   python scripts/chain.py next --minutes 9.5 --device cuda:0 --out $OUT     # on a device: whatever is next
library: runs/motion/cmu.npz
checkpoints: checkpoints
work: runs/chain
export_every_s: 90.0
# Locomotion and sitting (motion/categories.py; docs/chain.md): 152 of the 203 usable CMU clips, 10.2 minutes,
# what the far-goal, velocity and sofa tasks ask of the prior. The 2026-12-17 tracker, trained on every clip,
# tracks them at 0.70 (walk 0.92, turn 0.72, run 0.37, sit 0 of 5) against 0.31 on the other 51 (jump 0 of 14).
subset: [walk, turn, run, start/stop, sit]
# What `next` improves (docs/chain.md, "After the first chain" and "The second window"): after the first 2026-12-21
# H100 window [distill, prior, goal], the stages NaP's noise steers; the second resumed the student (learned-prior
# rollouts 0.15 -> 0.30 of 10 s, 320 iterations) and remade the prior from it, which moved the prior's stay-up only
# 0.290 -> 0.300 and left the far goal at 0.002 after 34 iterations, retrained from scratch in every window. So the
# far goal now resumes window after window on the committed prior (docs/chain.md's table: --scale 1.6); widen the
# focus again once its learning curve flattens. The tracker (0.82 on the subset) stays out: training it would
# make every later stage stale. The fourth window (2026-12-22) fed the prior 20 times the data for 0.300 -> 0.324
# and retrained the far goal on it; the fifth resumed the far goal to 137 iterations, which keeps the character up
# (28 falls in 1000 episodes) but does not walk (goal_progress -0.06 m; random noise through the same prior carries
# it +1.3 m forward before it falls). The sixth trained the latent model on to 1314 iterations, which evaluated
# worse on everything (learned-prior rollouts 0.30 -> 0.16), so the 320-iteration one stays; and it found the
# start to blame for much of it: from arms down (`pose: rest`, now every task's start) that model's learned
# prior, at its mean, keeps 74 of 100 up, not 45, while the diffusion prior keeps 36 from either start. So the far
# goal resumes now, from the rest pose (docs/chain.md, "The next window"). Leave `focus` out for every stage.
focus: [goal]
stages:
  track:
    kind: track
    config: track.yaml
    num_envs: 4096
    minutes: 8.0  # 2026-12-17 H200: 450 iterations (59 M frames) in 639 s reached success 0.616
    reserve_minutes: 1.5  # per-clip evaluation of the 203 usable clips, 3 runs: ~20 s each on a GPU
    overrides:
      runner: {save_interval: 25}  # ~35 s a chunk at 4096 worlds (H200): a stop wastes little
    # the clips twice more under action noise 0.001: outcomes near the 0.5 m limit flip with float-level
    # differences (docs/chain.md), the spread says by how much (~20 s a run on a GPU, ~1.5 min on 2 CPU cores)
    eval: {repeats: 3}
    eval_out: docs/results/tracker_eval.json
    targets:
      - {key: library.subset.success_rate, min: 0.95}
      - {key: library.subset.mpjpe_mm, max: 60.0}
  distill:
    kind: distill
    config: distill.yaml
    needs: [track]
    num_envs: 4096
    minutes: 4.5
    reserve_minutes: 2.5  # student and teacher over every clip three times (~20 s a run), 100 prior rollouts
    overrides:
      runner: {save_interval: 25}
      algorithm:
        # between the CPU preset (small) and PULSE's (reference: 17 M parameters, 34 MB in fp16): 2 M parameters,
        # a 7 MB compact checkpoint with the teacher, for a 31-minute library
        model: {encoder_dims: [512, 256], prior_dims: [512, 256], decoder_dims: [1024, 512]}
    # like the tracker's: the clips twice more under action noise 0.001, student and teacher alike, so that the
    # 0.9x target's ratio has a spread (run by run; ~4.5 min more on 2 CPU cores, where windows evaluate)
    eval: {episodes: 100, repeats: 3}
    eval_out: docs/results/latent_eval.json
    targets:
      - {key: tracking.student.subset.success_rate, over: tracking.teacher.subset.success_rate, min: 0.9}
      - {key: prior_rollouts.stay_up_fraction, min: 0.8}
  prior:
    kind: prior
    config: prior.yaml
    needs: [distill]
    minutes: 3.0
    reserve_minutes: 2.5  # collecting the dataset (three passes over the clips, ~1 min) and evaluating
    # the noisy and perturbed passes on 16 worlds a clip (2432 worlds): 11 035 frames (6.1 min) from one world a
    # clip fed the prior to 10 343 steps; 16 gave 219 824 frames in 15.4 s on an H100 and moved the prior's stay-up
    # only 0.300 -> 0.324 over 42 409 more steps (docs/chain.md, "The fourth window")
    dataset_repeats: 16
    overrides:
      warmup_steps: 1000  # prior.yaml's 10 000 would never finish warming up in one window
      save_every: 1000
    eval: {episodes: 1000, batches: "1"}  # the loop at 4096 worlds is what the goal stage trains at
    eval_out: docs/results/prior_eval.json
    targets:
      - {key: closed_loop.stay_up_fraction, min: 0.9}
  goal:
    kind: policy
    task: goal
    config: nap_goal.yaml
    needs: [prior, distill]
    num_envs: 4096
    minutes: 5.0
    reserve_minutes: 1.5  # 1000 evaluation episodes on 250 worlds
    overrides:
      runner: {save_interval: 10}
    # 250 worlds of 4 episodes each: on 2 CPU cores, where windows' stages are evaluated, the same checkpoint's
    # 1000 episodes took 1190 s against 1463 s on 1000 worlds, which all step until the longest episode ends
    eval: {overlay: [rsl_configs/eval_goal.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_goal.json
    targets:
      - {key: success_rate, min: 0.9}
  reach:
    kind: policy
    task: reach
    config: nap_reach.yaml
    needs: [prior, distill]
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {overlay: [rsl_configs/eval_reach.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_reach.json
    targets:
      - {key: success_rate, min: 0.9}
  velocity:
    kind: policy
    task: velocity
    config: nap_velocity.yaml
    needs: [prior, distill]
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {overlay: [rsl_configs/eval_velocity.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_velocity.json
    targets:
      - {key: success_rate, min: 0.9}
  sit:
    kind: policy
    task: sit
    config: nap_sit.yaml
    needs: [prior, distill]
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_sit.json
    targets:
      - {key: success_rate, min: 0.9}
  terrain_goal:
    kind: policy
    task: goal
    config: nap_terrain_goal.yaml
    needs: [prior, distill]
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    # every tile alike (eval_terrain.yaml): the curriculum would start all 250 worlds on its flat first level
    eval: {overlay: [rsl_configs/eval_goal.yaml, rsl_configs/eval_terrain.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_terrain_goal.json
    targets:
      - {key: success_rate, min: 0.9}
  terrain_reach:
    kind: policy
    task: reach
    config: nap_terrain_reach.yaml
    needs: [prior, distill]
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {overlay: [rsl_configs/eval_reach.yaml, rsl_configs/eval_terrain.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_terrain_reach.json
    targets:
      - {key: success_rate, min: 0.9}
  terrain_velocity:
    kind: policy
    task: velocity
    config: nap_terrain_velocity.yaml
    needs: [prior, distill]
    num_envs: 4096  # the paper's 1536 x 32 samples fill 3 of its 16 384-sample mini-batches; 4096 fill 8
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {overlay: [rsl_configs/eval_velocity.yaml, rsl_configs/eval_terrain.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/nap_terrain_velocity.json
    targets:
      - {key: success_rate, min: 0.9}
  latent_goal:
    kind: policy
    task: goal
    config: latent_goal.yaml
    needs: [distill]
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {overlay: [rsl_configs/eval_goal.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/latent_goal.json
    targets:
      - {key: success_rate, min: 0.9}
  raw_goal:
    kind: policy
    task: goal
    config: raw_goal.yaml
    num_envs: 4096
    minutes: 6.0
    reserve_minutes: 1.5
    overrides:
      runner: {save_interval: 10}
    eval: {overlay: [rsl_configs/eval_goal.yaml], episodes: 1000, num_envs: 250}
    eval_out: docs/results/raw_goal.json
    targets:
      - {key: success_rate, min: 0.9}
