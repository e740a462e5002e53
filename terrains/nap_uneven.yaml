# The paper's uneven-terrain curriculum: five types in proportions [0.25, 0.15, 0.25, 0.25, 0.1], five levels.
# Every parameter is [value at difficulty 0 (level 0), value at difficulty 1 (last level)], linear in between.
name: nap_uneven
tile_size: 8.0
num_levels: 5
num_columns: 20
horizontal_scale: 0.1
border: 4.0
platform: 1.5
curriculum: true
unlock_rewards: [50.0, 100.0]
sub_terrains:
  smooth_slope:
    type: smooth_slope
    proportion: 0.25
    params:
      slope_deg: [0.0, 20.0]
  rough_slope:
    type: rough_slope
    proportion: 0.15
    params:
      slope_deg: [0.0, 20.0]
      noise_amplitude: [0.01, 0.06]
  stairs_up:
    type: stairs_up
    proportion: 0.25
    params:
      step_height: [0.02, 0.18]
      step_width: [0.40, 0.30]
  stairs_down:
    type: stairs_down
    proportion: 0.25
    params:
      step_height: [0.02, 0.18]
      step_width: [0.40, 0.30]
  discrete_blocks:
    type: discrete_blocks
    proportion: 0.1
    params:
      block_height: [0.02, 0.12]
      block_size: [1.0, 0.6]
