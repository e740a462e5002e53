"""Seeded terrain generation: one heightfield over a grid of tiles (rows = levels, columns = types).

The surface is a heightfield because under MuJoCo a triangle mesh collides as its convex hull; the same surface
is exported as a trimesh mesh. World layout: the field covers x in [0, size_x], y in [0, size_y]; tile
(level r, column c) spans x in border + r * tile, y in border + c * tile; every tile has a flat platform at its
centre where characters spawn.

Tile shapes, as seen by a character leaving the centre platform:
    smooth_slope / rough_slope  a pyramid, centre high: walking out goes downhill (noise on the rough one)
    stairs_up                   an inverted stepped pyramid, centre low: walking out climbs steps
    (on the heightfield grid each riser is a one-cell ramp, so treads are flat over width - spacing)
    stairs_down                 a stepped pyramid, centre high: walking out descends steps
    discrete_blocks             square blocks of random height in [-h, h] around a flat platform
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nap_newton.terrain.spec import SubTerrainCfg, TerrainCfg


@dataclass
class TerrainData:
    cfg: TerrainCfg
    seed: int
    heights: np.ndarray  # (ny, nx) float32; heights[j, i] is the surface at x = i * h, y = j * h
    origins: np.ndarray  # (levels, columns, 3) spawn points on each tile's platform
    column_types: list[str]  # sub-terrain name per column
    tile_params: list[list[dict[str, float]]]  # [level][column] -> the parameters used

    @property
    def spacing(self) -> float:
        return self.cfg.horizontal_scale

    @property
    def size(self) -> tuple[float, float]:
        ny, nx = self.heights.shape
        return (nx - 1) * self.spacing, (ny - 1) * self.spacing

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear surface height at world (x, y), clamped to the field's edge (numpy reference)."""
        h = self.spacing
        ny, nx = self.heights.shape
        fx = np.clip(np.asarray(x) / h, 0, nx - 1 - 1e-6)
        fy = np.clip(np.asarray(y) / h, 0, ny - 1 - 1e-6)
        i, j = np.floor(fx).astype(int), np.floor(fy).astype(int)
        ax, ay = fx - i, fy - j
        z = self.heights
        return (
            (1 - ax) * (1 - ay) * z[j, i]
            + ax * (1 - ay) * z[j, i + 1]
            + (1 - ax) * ay * z[j + 1, i]
            + ax * ay * z[j + 1, i + 1]
        )

    def mesh(self, stride: int = 1):
        """The surface as a trimesh.Trimesh (every ``stride``-th grid point)."""
        import trimesh

        z = self.heights[::stride, ::stride]
        ny, nx = z.shape
        xs, ys = np.meshgrid(np.arange(nx) * self.spacing * stride, np.arange(ny) * self.spacing * stride)
        verts = np.stack((xs.ravel(), ys.ravel(), z.ravel()), -1)
        idx = np.arange(nx * ny).reshape(ny, nx)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
        faces = np.concatenate((np.stack((a, b, d), -1), np.stack((a, d, c), -1)))
        return trimesh.Trimesh(vertices=verts, faces=faces, process=False)


def _tile(sub: SubTerrainCfg, d: float, n: int, h: float, platform: float, rng: np.random.Generator):
    """Heights (n, n) of one tile at difficulty d at its grid points (the tile's own lower-left corner included,
    the next tile's excluded), and the parameters used."""
    size = n * h
    uv = np.arange(n) * h - size / 2
    u, v = np.meshgrid(uv, uv)
    cheb = np.maximum(np.abs(u), np.abs(v))  # distance from the centre, square rings
    half, p = size / 2, platform / 2
    params = {k: sub.value(k, d) for k in sub.params}
    t = sub.type
    if t == "flat":
        z = np.zeros((n, n))
    elif t in ("smooth_slope", "rough_slope"):
        z = math.tan(math.radians(params["slope_deg"])) * (half - np.maximum(cheb, p))
        if t == "rough_slope":
            z = z + rng.uniform(-1.0, 1.0, z.shape) * params["noise_amplitude"] * (cheb > p)
    elif t in ("stairs_up", "stairs_down"):
        # the epsilon keeps step edges that fall exactly on grid points on the same side everywhere
        step = np.floor((half - np.maximum(cheb, p)) / params["step_width"] + 1e-9)
        z = step * params["step_height"] * (1.0 if t == "stairs_down" else -1.0)
    elif t == "discrete_blocks":
        b = params["block_size"]
        cells = math.ceil(size / b)
        block = rng.uniform(-params["block_height"], params["block_height"], (cells, cells))
        iu = np.clip(((u + half) / b).astype(int), 0, cells - 1)
        iv = np.clip(((v + half) / b).astype(int), 0, cells - 1)
        z = np.where(cheb > p, block[iv, iu], 0.0)
    else:  # validated in TerrainCfg
        raise ValueError(t)
    return z, params


def generate(cfg: TerrainCfg, seed: int) -> TerrainData:
    """The whole terrain for ``cfg``; the same seed always gives the same terrain."""
    cfg.validate()
    rng = np.random.default_rng(seed)
    h = cfg.horizontal_scale
    n = round(cfg.tile_size / h)
    nb = round(cfg.border / h)
    cols = cfg.column_types()
    nx = 2 * nb + cfg.num_levels * n + 1
    ny = 2 * nb + len(cols) * n + 1
    z = np.zeros((ny, nx), dtype=np.float64)
    origins = np.zeros((cfg.num_levels, len(cols), 3))
    params: list[list[dict[str, float]]] = []
    for r in range(cfg.num_levels):
        d = cfg.difficulty(r)
        row = []
        for c, name in enumerate(cols):
            tile, used = _tile(cfg.sub_terrains[name], d, n, h, cfg.platform, rng)
            i0, j0 = nb + r * n, nb + c * n
            z[j0 : j0 + n, i0 : i0 + n] = tile
            centre = (np.array([i0, j0]) + n / 2) * h
            origins[r, c] = (centre[0], centre[1], tile[n // 2, n // 2])
            row.append(used)
        params.append(row)
    return TerrainData(cfg, seed, z.astype(np.float32), origins, cols, params)
