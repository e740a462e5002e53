"""The terrain in the simulator: the heightfield shape for Newton, and the batched height-map sensor (Warp).

Height map: for every world a square window around the head (default 4 x 4 m at 0.125 m: 32 x 32 samples at
the cell centres), rotated with the root's heading, holding terrain height minus root height. One Warp kernel
launch over (worlds, samples) reads the heightfield with bilinear interpolation; CPU and CUDA alike.
Sample order: row-major over (forward, left) offsets, forward slowest, both from negative to positive.
"""

from __future__ import annotations

import newton
import numpy as np
import torch
import warp as wp

from nap_newton.terrain.generator import TerrainData


def add_terrain(builder: newton.ModelBuilder, terrain: TerrainData, friction: float = 1.0) -> int:
    """Add the terrain as one static heightfield shape covering x in [0, size_x], y in [0, size_y]."""
    z = terrain.heights
    ny, nx = z.shape
    sx, sy = terrain.size
    lo, hi = float(z.min()), float(z.max())
    if hi - lo < 1e-6:  # a flat field still needs a height range
        hi = lo + 1e-3
    hf = newton.Heightfield(data=z, nrow=ny, ncol=nx, hx=sx / 2, hy=sy / 2, min_z=lo, max_z=hi)
    cfg = newton.ModelBuilder.ShapeConfig(mu=friction, restitution=0.0)
    return builder.add_shape_heightfield(
        xform=wp.transform(wp.vec3(sx / 2, sy / 2, 0.0), wp.quat_identity()),
        heightfield=hf,
        cfg=cfg,
        label=f"terrain_{terrain.cfg.name}",
    )


@wp.func
def _sample(z: wp.array2d[wp.float32], x: float, y: float, inv_h: float) -> float:
    ny = z.shape[0]
    nx = z.shape[1]
    fx = wp.clamp(x * inv_h, 0.0, float(nx - 1) - 1.0e-4)
    fy = wp.clamp(y * inv_h, 0.0, float(ny - 1) - 1.0e-4)
    i = int(wp.floor(fx))
    j = int(wp.floor(fy))
    ax = fx - float(i)
    ay = fy - float(j)
    return (
        (1.0 - ax) * (1.0 - ay) * z[j, i]
        + ax * (1.0 - ay) * z[j, i + 1]
        + (1.0 - ax) * ay * z[j + 1, i]
        + ax * ay * z[j + 1, i + 1]
    )


@wp.kernel
def _height_map_kernel(
    z: wp.array2d[wp.float32],
    inv_h: float,
    centre: wp.array[wp.vec3],
    root_z: wp.array[wp.float32],
    heading: wp.array[wp.float32],
    offsets: wp.array[wp.vec2],
    out: wp.array2d[wp.float32],
):
    w, k = wp.tid()
    c = wp.cos(heading[w])
    s = wp.sin(heading[w])
    o = offsets[k]
    x = centre[w][0] + c * o[0] - s * o[1]
    y = centre[w][1] + s * o[0] + c * o[1]
    out[w, k] = _sample(z, x, y, inv_h) - root_z[w]


@wp.kernel
def _heights_kernel(z: wp.array2d[wp.float32], inv_h: float, xy: wp.array[wp.vec2], out: wp.array[wp.float32]):
    k = wp.tid()
    out[k] = _sample(z, xy[k][0], xy[k][1], inv_h)


def window_offsets(size: float = 4.0, spacing: float = 0.125) -> np.ndarray:
    """(n*n, 2) sample offsets (forward, left) at the cell centres of a size x size window."""
    n = round(size / spacing)
    g = (np.arange(n) + 0.5) * spacing - size / 2
    fwd, left = np.meshgrid(g, g, indexing="ij")
    return np.stack((fwd.ravel(), left.ravel()), -1).astype(np.float32)


class TerrainSensor:
    """Terrain heights on a device: the height-map observation and point queries (for falls, spawns)."""

    def __init__(
        self, terrain: TerrainData, num_envs: int, device: str, size: float = 4.0, spacing: float = 0.125
    ) -> None:
        self.terrain = terrain
        self.device = wp.get_device(device)
        self.torch_device = torch.device("cpu" if self.device.is_cpu else f"cuda:{self.device.ordinal}")
        self.z = wp.array(terrain.heights, dtype=wp.float32, device=self.device)
        self.inv_h = 1.0 / terrain.spacing
        off = window_offsets(size, spacing)
        self.num_samples = len(off)
        self.offsets = wp.array(off, dtype=wp.vec2, device=self.device)
        self.out = wp.zeros((num_envs, len(off)), dtype=wp.float32, device=self.device)
        self.out_t = wp.to_torch(self.out)

    def _sync_in(self) -> None:
        if self.torch_device.type == "cuda":
            torch.cuda.current_stream(self.torch_device).synchronize()

    def height_map(self, centre: torch.Tensor, root_z: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
        """(N, samples) terrain height minus root height around ``centre`` (N, 3), rotated by ``heading`` (N,).
        The returned tensor is the sensor's buffer (overwritten by the next call): clone to keep it."""
        self._sync_in()
        wp.launch(
            _height_map_kernel,
            dim=(len(centre), self.num_samples),
            inputs=[
                self.z,
                self.inv_h,
                wp.from_torch(centre.contiguous().float(), dtype=wp.vec3),
                wp.from_torch(root_z.contiguous().float()),
                wp.from_torch(heading.contiguous().float()),
                self.offsets,
            ],
            outputs=[self.out],
            device=self.device,
        )
        if not self.device.is_cpu:
            wp.synchronize_device(self.device)
        return self.out_t[: len(centre)]

    def heights(self, xy: torch.Tensor) -> torch.Tensor:
        """Terrain height under points ``xy`` (..., 2)."""
        flat = xy.reshape(-1, 2).contiguous().float()
        out = torch.empty(len(flat), device=self.torch_device)
        self._sync_in()
        wp.launch(
            _heights_kernel,
            dim=len(flat),
            inputs=[self.z, self.inv_h, wp.from_torch(flat, dtype=wp.vec2)],
            outputs=[wp.from_torch(out)],
            device=self.device,
        )
        if not self.device.is_cpu:
            wp.synchronize_device(self.device)
        return out.reshape(xy.shape[:-1])
