"""Terrain curriculum: a level per world, promotion and demotion from episode progress, levels unlocked by
the mean episode return (the paper: level 1 at 50, all levels at 100)."""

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
        promote_distance: float | None = None,
        demote_distance: float | None = None,
        seed: int = 0,
    ) -> None:
        cfg = terrain.cfg
        self.enabled = enabled and cfg.curriculum
        self.num_levels = cfg.num_levels
        self.num_columns = len(terrain.column_types)
        self.unlock_rewards = cfg.unlock_rewards
        # walked past the tile's half width: promote; barely left the platform: demote
        self.promote_distance = promote_distance if promote_distance is not None else cfg.tile_size / 2
        self.demote_distance = demote_distance if demote_distance is not None else cfg.platform
        self.device = device
        self.gen = torch.Generator(device="cpu").manual_seed(seed)
        self.origins_table = torch.as_tensor(terrain.origins, dtype=torch.float32, device=device)
        self.max_level = 0 if self.enabled else self.num_levels - 1
        self.levels = torch.zeros(num_envs, dtype=torch.long, device=device)
        if not self.enabled:  # spread over every level and column
            self.levels = torch.randint(self.num_levels, (num_envs,), generator=self.gen).to(device)
        self.columns = torch.randint(self.num_columns, (num_envs,), generator=self.gen).to(device)
        self.mean_return = 0.0
        self._episodes = 0

    def origins(self, env_ids: torch.Tensor) -> torch.Tensor:
        """Spawn points (n, 3) of the worlds' current tiles."""
        return self.origins_table[self.levels[env_ids], self.columns[env_ids]]

    def update(self, env_ids: torch.Tensor, progress: torch.Tensor) -> None:
        """After episodes end: move each world up or down a level by its progress (metres from its spawn
        point), within the unlocked levels, and give it a random column."""
        if env_ids.numel() == 0:
            return
        if self.enabled:
            step = (progress > self.promote_distance).long() - (progress < self.demote_distance).long()
            self.levels[env_ids] = (self.levels[env_ids] + step.to(self.device)).clamp(0, self.max_level)
        self.columns[env_ids] = torch.randint(self.num_columns, (len(env_ids),), generator=self.gen).to(self.device)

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
