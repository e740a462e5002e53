# Flat ground as a terrain: one level, one column (the default scene without a terrain is a plane).
name: flat
tile_size: 8.0
num_levels: 1
num_columns: 1
horizontal_scale: 0.1
border: 2.0
platform: 1.5
curriculum: false
sub_terrains:
  flat:
    type: flat
    proportion: 1.0
