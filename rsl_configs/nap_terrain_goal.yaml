# goal on the paper's uneven terrain (terrains/nap_uneven.yaml: five types, five levels, the reward-unlocked
# curriculum), k = 4, with the height map (4 x 4 m around the head at 0.125 m). Policy and critic: proprioception
# into the main MLP, height map + task inputs through a task MLP [512, 256] (rl/models.py TaskEncoderMLPModel).
base: nap_goal.yaml
action:
  chunk: 4
env:
  terrain: terrains/nap_uneven.yaml
runner:
  experiment_name: nap_terrain_goal
  obs_groups:
    actor: [proprio, task, height_map]
    critic: [proprio, task, height_map]
task:
  height_map: true
  alpha1: 2.0  # uneven (flat: 4.0)
  lambda1: 0.35  # uneven (flat: 0.05)
actor:
  class_name: nap_newton.rl.models:TaskEncoderMLPModel
  task_groups: [task, height_map]
  task_hidden_dims: [512, 256]
critic:
  class_name: nap_newton.rl.models:TaskEncoderMLPModel
  task_groups: [task, height_map]
  task_hidden_dims: [512, 256]
