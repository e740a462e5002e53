"""The latent action layer: the policy's action is a latent z (or a residual on the learned prior's mean, as
PULSE's task policies use it), decoded every frame from the simulator's current proprioception by the frozen
decoder of a distilled latent action model; PD targets = decoder output * the shared action scale."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from nap_newton.actions.base import ActionCfg
from nap_newton.config import ranged
from nap_newton.envs.base import FrameEnv
from nap_newton.humanoid.pd import scale_actions
from nap_newton.paths import file_id, project_path
from nap_newton.prior.latent import load_latent_model, reparameterize


@dataclass
class LatentLayerCfg(ActionCfg):
    name: str = "latent"
    checkpoint: str = ""  # a distillation run or checkpoint (rsl_configs/distill.yaml)
    # z = prior mean(s) + action * residual_scale (latent PPO); false: z = action
    residual_on_prior: bool = True
    residual_scale: float = ranged(1.0, gt=0.0)
    # every frame, z sampled from the learned prior p(z | s) plus the action (rollouts of the prior itself)
    sample_prior: bool = False
    seed: int = 0


class LatentLayer:
    def __init__(self, cfg: LatentLayerCfg, num_envs: int, device: torch.device | str) -> None:
        if not cfg.checkpoint:
            raise ValueError("action.checkpoint: the latent layer needs a distillation checkpoint")
        from nap_newton.paths import latest_checkpoint  # a run folder or a file, like every checkpoint

        self.cfg = cfg
        self.chunk = cfg.chunk
        self.file = latest_checkpoint(project_path(cfg.checkpoint))
        self.model = load_latent_model(self.file, device)
        self.action_dim = self.model.cfg.latent_dim
        self._actions = torch.zeros(num_envs, self.action_dim, device=device)
        self._gen = torch.Generator(device=device).manual_seed(cfg.seed)

    def latent(self, proprio: torch.Tensor) -> torch.Tensor:
        a = self._actions
        if not (self.cfg.residual_on_prior or self.cfg.sample_prior):
            return a
        mu, logvar = self.model.prior_dist(proprio)
        base = reparameterize(mu, logvar, self._gen) if self.cfg.sample_prior else mu
        return base + a * self.cfg.residual_scale

    def begin_chunk(self, actions: torch.Tensor, env: FrameEnv) -> None:
        self._actions = actions

    @torch.no_grad()
    def frame_targets(self, frame: int, env: FrameEnv) -> torch.Tensor:
        proprio = env.proprioception()
        return scale_actions(self.model.decode(proprio, self.latent(proprio)))

    def observe_frame(self, env: FrameEnv, alive: torch.Tensor) -> None:
        pass

    def reset(self, env_ids: torch.Tensor, env: FrameEnv) -> None:
        pass

    def identity(self) -> dict:
        """What a policy trained through this layer was made for: the chunk and the latent model (by content)."""
        return {"chunk": self.chunk, "latent_id": file_id(self.file)}
