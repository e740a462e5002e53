"""The identity layer: the policy's action is the PD target (times the spec's action scale), held for k frames."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from nap_newton.actions.base import ActionCfg
from nap_newton.envs.base import FrameEnv
from nap_newton.humanoid import spec
from nap_newton.humanoid.pd import scale_actions


@dataclass
class IdentityCfg(ActionCfg):
    name: str = "identity"


class IdentityLayer:
    """PD target = action * scale (pi per hinge, 5 rad on knee flexion), no clipping; raw PPO's action space."""

    action_dim = spec.NUM_DOFS

    def __init__(self, cfg: IdentityCfg, num_envs: int, device: torch.device | str) -> None:
        self.cfg = cfg
        self.chunk = cfg.chunk
        self._targets = torch.zeros(num_envs, spec.NUM_DOFS, device=device)

    def begin_chunk(self, actions: torch.Tensor, env: FrameEnv) -> None:
        self._targets = scale_actions(actions)

    def frame_targets(self, frame: int, env: FrameEnv) -> torch.Tensor:
        return self._targets

    def observe_frame(self, env: FrameEnv, alive: torch.Tensor) -> None:
        pass

    def reset(self, env_ids: torch.Tensor, env: FrameEnv) -> None:
        pass

    def identity(self) -> dict:
        """What a policy trained through this layer was made for (stamped into its checkpoints)."""
        return {"chunk": self.chunk}
