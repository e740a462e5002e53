# Sofa sitting (envs/tasks/sit.py): the sofa 0.95-1.05 m behind the character, turned within +-30 deg.
base: nap_base.yaml
runner:
  experiment_name: nap_sit
env:
  scene:
    nconmax: 160  # the sofa's four boxes add contacts (MjWarp asks for at least 150)
