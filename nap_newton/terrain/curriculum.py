"""Terrain curriculum: a level per world, moved by what the task says of each episode (up on success, down on
failure, as the task defines them), levels unlocked by the mean episode return (the paper: level 1 at 50, all
levels at 100). A task may also grow its targets with the level (``level_fraction``): the paper "progressively
increases both terrain difficulty and target distance"."""

from __future__ import annotations

import torch

from nap_newton.terrain.generator import TerrainData


class TerrainCurriculum:
    def __init__(
        self,
        terrain: TerrainData,
        num_envs: int,
        device: torch.device,
        enabled: bool = True,
        seed: int = 0,
    ) -> None:
        cfg = terrain.cfg
        self.enabled = enabled and cfg.curriculum
        self.num_levels = cfg.num_levels
        self.column_types = list(terrain.column_types)
        self.num_columns = len(self.column_types)
        self.unlock_rewards = cfg.unlock_rewards
        self.device = device
        self.gen = torch.Generator(device="cpu").manual_seed(seed)
        self.origins_table = torch.as_tensor(terrain.origins, dtype=torch.float32, device=device)
        self.border, self.tile_size = float(cfg.border), float(cfg.tile_size)
        self.max_level = 0 if self.enabled else self.num_levels - 1
        self.levels = torch.zeros(num_envs, dtype=torch.long, device=device)
        if not self.enabled:  # spread over every level and column
            self.levels = self._draw(self.num_levels, num_envs)
        self.columns = self._draw(self.num_columns, num_envs)
        self.mean_return = 0.0
        self._episodes = 0
        self.held = False

    def _draw(self, high: int, n: int) -> torch.Tensor:
        """``n`` uniform draws from 0 .. high - 1 on the curriculum's own seeded generator (a reproducible deal)."""
        return torch.randint(high, (n,), generator=self.gen).to(self.device)

    def hold(self, level: int, column_type: str) -> None:
        """Put every world on one kind of tile for good (a play, or a look at a policy on one tile): ``level``, and
        the columns of ``column_type`` in turn (world i on the type's column i mod their count; one world: the
        first), so an evaluation sees every random variant of the recipe (block heights, slope noise); episodes'
        verdicts no longer move them. Bad names and levels are named errors."""
        types = self.column_types
        if column_type not in types:
            raise ValueError(f"terrain type {column_type!r} is not in this terrain; it has {sorted(set(types))}")
        if not 0 <= level < self.num_levels:
            raise ValueError(f"terrain level {level} is outside 0..{self.num_levels - 1}")
        self.levels[:] = level
        mine = torch.tensor([c for c, t in enumerate(types) if t == column_type], device=self.device)
        self.columns[:] = mine[torch.arange(len(self.columns), device=self.device) % len(mine)]
        self.held = True

    def origins(self, env_ids: torch.Tensor) -> torch.Tensor:
        """Spawn points (n, 3) of the worlds' current tiles."""
        return self.origins_table[self.levels[env_ids], self.columns[env_ids]]

    def on_own_tile(self, xy: torch.Tensor) -> torch.Tensor:
        """(num_envs,) bool: each world's point ``xy`` (num_envs, 2) lies on its current tile (level r, column c
        spans x in border + r * tile, y in border + c * tile; generator.py). A far goal may lie beyond the tile,
        so an evaluation says how much of each episode was played on the tile it is credited to."""
        cell = torch.floor((xy - self.border) / self.tile_size).long()
        return (cell[:, 0] == self.levels) & (cell[:, 1] == self.columns)

    def update(self, env_ids: torch.Tensor, success: torch.Tensor) -> None:
        """After episodes end: move each world up a level if its episode succeeded and down one if it failed (the
        task's own rule: a far goal reached, a hand target hit, no fall), within the unlocked levels, and give it
        a random column; without the curriculum, a random level and column. (Distance walked would keep hand
        reaching, whose targets lie within a metre, at level 0 for ever, and demote a far-goal episode that
        succeeded on a near goal.)"""
        if env_ids.numel() == 0 or self.held:
            return
        if self.enabled:
            ok = success.to(self.device).bool()
            step = ok.long() - (~ok).long()
            self.levels[env_ids] = (self.levels[env_ids] + step.to(self.device)).clamp(0, self.max_level)
        else:  # every level alike, a new draw per episode
            self.levels[env_ids] = self._draw(self.num_levels, len(env_ids))
        self.columns[env_ids] = self._draw(self.num_columns, len(env_ids))

    def level_fraction(self, env_ids: torch.Tensor) -> torch.Tensor:
        """(n,) how far up the levels each world is, (level + 1) / levels: 1 / L at the bottom, 1 at the top."""
        return (self.levels[env_ids].float() + 1.0) / self.num_levels

    def record_returns(self, returns: torch.Tensor, momentum: float = 0.95) -> None:
        """Feed finished episodes' returns; unlock level 1 at the first threshold and all at the second."""
        for r in returns.detach().float().cpu().tolist():
            self._episodes += 1
            a = 1.0 / self._episodes if self._episodes < 1.0 / (1 - momentum) else 1 - momentum
            self.mean_return += a * (r - self.mean_return)
        if not self.enabled:
            return
        first, every = self.unlock_rewards
        if self.mean_return >= every:
            self.max_level = self.num_levels - 1
        elif self.mean_return >= first:
            self.max_level = max(self.max_level, min(1, self.num_levels - 1))

    def log(self) -> dict[str, torch.Tensor]:
        out = {
            "/terrain/mean_level": self.levels.float().mean(),
            "/terrain/max_unlocked": torch.tensor(float(self.max_level)),
        }
        for lv in range(self.num_levels):
            out[f"/terrain/level_{lv}_fraction"] = (self.levels == lv).float().mean()
        return out
