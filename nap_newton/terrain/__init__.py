"""Curriculum terrains: typed specs (terrains/*.yaml), seeded heightfield generation with trimesh export, the
Newton heightfield shape, the batched Warp height-map sensor, and the level curriculum."""
