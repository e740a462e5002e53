"""A PNG a person can read: heights as colour, the tile grid, and each tile's level and type."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nap_newton.terrain.generator import TerrainData

SHORT = {
    "flat": "flat",
    "smooth_slope": "slope",
    "rough_slope": "rough",
    "stairs_up": "up",
    "stairs_down": "down",
    "discrete_blocks": "blocks",
}


def _colormap(t: np.ndarray) -> np.ndarray:
    """Blue (low) -> green -> yellow -> red (high) for t in [0, 1]; (..., 3) uint8."""
    stops = np.array([[40, 60, 150], [60, 160, 120], [230, 220, 90], [200, 60, 40]], dtype=float)
    x = np.clip(t, 0, 1) * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    a = (x - i)[..., None]
    return ((1 - a) * stops[i] + a * stops[i + 1]).astype(np.uint8)


def save_preview(terrain: TerrainData, path: str | Path, px_per_m: float = 8.0) -> Path:
    from PIL import Image, ImageDraw

    cfg = terrain.cfg
    z = terrain.heights
    lo, hi = float(z.min()), float(z.max())
    img = _colormap((z - lo) / max(hi - lo, 1e-6))[::-1]  # y up in the picture
    sx, sy = terrain.size
    w, h = max(1, round(sx * px_per_m)), max(1, round(sy * px_per_m))
    im = Image.fromarray(img).resize((w, h), Image.NEAREST)
    legend = 40
    canvas = Image.new("RGB", (w, h + legend), (255, 255, 255))
    canvas.paste(im, (0, 0))
    d = ImageDraw.Draw(canvas)
    t = cfg.tile_size * px_per_m
    b = cfg.border * px_per_m
    cols = terrain.column_types
    for r in range(cfg.num_levels + 1):
        x = b + r * t
        d.line([(x, h - b), (x, h - b - len(cols) * t)], fill=(0, 0, 0), width=1)
    for c in range(len(cols) + 1):
        y = h - b - c * t
        d.line([(b, y), (b + cfg.num_levels * t, y)], fill=(0, 0, 0), width=1)
    for r in range(cfg.num_levels):
        for c, name in enumerate(cols):
            x0, y0 = b + r * t + 3, h - b - (c + 1) * t + 3
            d.text((x0, y0), f"L{r} {SHORT.get(cfg.sub_terrains[name].type, name)}", fill=(0, 0, 0))
    d.text(
        (4, h + 4),
        f"{cfg.name}  seed {terrain.seed}  {sx:.0f} x {sy:.0f} m  rows = levels (x), columns = types (y)",
        fill=(0, 0, 0),
    )
    bar = _colormap(np.linspace(0, 1, 200))[None].repeat(10, 0)
    canvas.paste(Image.fromarray(bar), (4, h + 22))
    d.text((210, h + 20), f"{lo:.2f} m .. {hi:.2f} m", fill=(0, 0, 0))
    path = Path(path)
    canvas.save(path)
    return path
