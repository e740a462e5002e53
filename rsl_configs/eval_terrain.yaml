# Overlay (play.py --overlay, after the task's own, e.g. eval_goal.yaml): a terrain policy judged on every tile
# alike. Each episode is played on a level and a column drawn uniformly (rows: the five difficulty levels; columns:
# the types in the terrain's proportions), not on the training curriculum, which starts every world on level 0
# (flat) and would report flat-ground success for a terrain policy. `success_by_terrain` breaks it down by tile.
env:
  terrain_curriculum: false
