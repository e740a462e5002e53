"""The identity layer: the policy's action is the PD target (times the spec's action scale), held for k frames,
added to the task's per-frame ``pd_offset`` where it has one (a tracking reference)."""

from __future__ import annotations

import torch

from nap_newton.envs.base import FrameEnv
from nap_newton.humanoid import spec


class IdentityLayer:
    """PD target = action * scale (pi per hinge, 5 rad on knee flexion) + the task's offset, no clipping."""

    action_dim = spec.NUM_DOFS

    def __init__(self, chunk: int = 1, device: torch.device | str = "cpu") -> None:
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        self.chunk = chunk
        self.scale = torch.as_tensor(spec.action_scale(), dtype=torch.float32, device=device)
        self._targets: torch.Tensor | None = None

    def begin_chunk(self, actions: torch.Tensor, env: FrameEnv) -> None:
        self._targets = actions * self.scale

    def frame_targets(self, frame: int, env: FrameEnv) -> torch.Tensor:
        assert self._targets is not None, "begin_chunk must come first"
        offset = env.task.pd_offset()
        return self._targets if offset is None else self._targets + offset

    def observe_frame(self, env: FrameEnv, alive: torch.Tensor) -> None:
        pass

    def reset(self, env_ids: torch.Tensor, env: FrameEnv) -> None:
        pass
