"""Terrain curricula as typed configs (terrains/*.yaml): a grid of tiles, rows = difficulty levels, columns =
sub-terrain types in given proportions; every parameter maps linearly from a difficulty in [0, 1]."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from nap_newton.config import ConfigError, from_dict, load_yaml

# type -> the parameters it takes (each a [value at difficulty 0, value at difficulty 1] range)
TYPES: dict[str, tuple[str, ...]] = {
    "flat": (),
    "smooth_slope": ("slope_deg",),
    "rough_slope": ("slope_deg", "noise_amplitude"),
    "stairs_up": ("step_height", "step_width"),
    "stairs_down": ("step_height", "step_width"),
    "discrete_blocks": ("block_height", "block_size"),
}
NON_NEGATIVE = {"noise_amplitude", "step_height", "block_height"}
POSITIVE = {"step_width", "block_size"}
WITHIN_TILE = {"step_width", "block_size"}  # horizontal features: at most a tile wide
MAX_SLOPE_DEG = 60.0  # steeper slopes are walls the humanoid cannot climb and heights blow up toward 90
MAX_CELLS = 50_000_000  # heightfield samples (200 MB as float32), far above the paper's 5 x 20 tiles at 0.1 m


@dataclass
class SubTerrainCfg:
    type: str
    proportion: float = 1.0
    params: dict[str, list[float]] = field(default_factory=dict)

    def value(self, name: str, difficulty: float) -> float:
        lo, hi = self.params[name]
        return lo + difficulty * (hi - lo)


@dataclass
class TerrainCfg:
    name: str = "terrain"
    tile_size: float = 8.0  # metres, square tiles
    num_levels: int = 5  # rows
    num_columns: int = 20  # columns, split among the types by proportion
    horizontal_scale: float = 0.1  # heightfield spacing (m); finer overflows mujoco-warp hfield contacts
    border: float = 4.0  # flat margin around the grid (m)
    platform: float = 1.5  # flat square at each tile's centre, where characters spawn (m)
    sub_terrains: dict[str, SubTerrainCfg] = field(default_factory=dict)
    curriculum: bool = True
    unlock_rewards: list[float] = field(default_factory=lambda: [50.0, 100.0])  # mean reward to unlock levels

    def validate(self, where: str = "") -> TerrainCfg:
        def err(path: str, msg: str) -> ConfigError:
            return ConfigError(f"{where}{path}: {msg}")

        if not self.sub_terrains:
            raise err("sub_terrains", "at least one sub-terrain is required")
        for key, v in (("tile_size", self.tile_size), ("horizontal_scale", self.horizontal_scale)):
            if v <= 0:
                raise err(key, f"must be positive, got {v}")
        if self.num_levels < 1 or self.num_columns < len(self.sub_terrains):
            raise err(
                "num_columns",
                f"need num_levels >= 1 and at least one column per sub-terrain "
                f"({len(self.sub_terrains)}), got {self.num_levels} x {self.num_columns}",
            )
        if self.platform > self.tile_size:
            raise err("platform", f"must fit in a tile ({self.tile_size:g} m), got {self.platform}")
        if self.border < 0:
            raise err("border", f"must be >= 0, got {self.border}")
        cells = (
            (self.num_levels * self.tile_size + 2 * self.border)
            * (self.num_columns * self.tile_size + 2 * self.border)
            / self.horizontal_scale**2
        )
        if cells > MAX_CELLS:
            raise err(
                "horizontal_scale",
                f"{self.horizontal_scale:g} m gives a {cells:.3g}-sample heightfield; at most {MAX_CELLS:.0e} "
                "(use a coarser scale or fewer tiles)",
            )
        total = sum(s.proportion for s in self.sub_terrains.values())
        if abs(total - 1.0) > 1e-6:
            raise err("sub_terrains", f"proportions must sum to 1, they sum to {total:g}")
        for name, s in self.sub_terrains.items():
            p = f"sub_terrains.{name}"
            if s.type not in TYPES:
                raise err(f"{p}.type", f"unknown type '{s.type}'; valid: {', '.join(TYPES)}")
            if s.proportion < 0:
                raise err(f"{p}.proportion", f"must be >= 0, got {s.proportion}")
            need, have = set(TYPES[s.type]), set(s.params)
            if have - need:
                raise err(
                    f"{p}.params",
                    f"unknown parameter(s) {sorted(have - need)} for {s.type}; "
                    f"valid: {', '.join(TYPES[s.type]) or 'none'}",
                )
            if need - have:
                raise err(f"{p}.params", f"missing {sorted(need - have)} for {s.type}")
            for k, rng in s.params.items():
                if len(rng) != 2:
                    raise err(f"{p}.params.{k}", f"needs [value at difficulty 0, value at difficulty 1], got {rng}")
                if k in NON_NEGATIVE and min(rng) < 0:
                    raise err(f"{p}.params.{k}", f"must not be negative, got {rng}")
                if k in POSITIVE and min(rng) <= 0:
                    raise err(f"{p}.params.{k}", f"must be positive, got {rng}")
                if k == "slope_deg" and max(abs(v) for v in rng) > MAX_SLOPE_DEG:
                    raise err(f"{p}.params.{k}", f"slopes must lie within +-{MAX_SLOPE_DEG:g} degrees, got {rng}")
                if k in WITHIN_TILE and max(rng) > self.tile_size:
                    raise err(f"{p}.params.{k}", f"must fit in a tile ({self.tile_size:g} m), got {rng}")
        if len(self.unlock_rewards) != 2 or self.unlock_rewards[0] > self.unlock_rewards[1]:
            raise err("unlock_rewards", f"needs [first level, all levels] ascending, got {self.unlock_rewards}")
        return self

    def column_types(self) -> list[str]:
        """Sub-terrain name of every column: counts proportional to the proportions (largest remainders)."""
        names = list(self.sub_terrains)
        exact = [self.sub_terrains[n].proportion * self.num_columns for n in names]
        counts = [int(e) for e in exact]
        for i in sorted(range(len(names)), key=lambda i: exact[i] - counts[i], reverse=True)[
            : self.num_columns - sum(counts)
        ]:
            counts[i] += 1
        return [n for n, c in zip(names, counts, strict=True) for _ in range(c)]

    def difficulty(self, level: int) -> float:
        return 0.0 if self.num_levels == 1 else level / (self.num_levels - 1)


def load_terrain_cfg(path: str | Path) -> TerrainCfg:
    """Load and validate a terrain YAML; every error names the file and the field."""
    path = Path(path)
    try:
        return from_dict(TerrainCfg, load_yaml(path)).validate()
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from e
