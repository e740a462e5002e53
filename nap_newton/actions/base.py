"""What every action layer shares: its config's common keys and the one ``action * scale`` step.

A layer maps the policy's action (and the frame's state) to PD targets *relative to the task's offset*; the frame
env adds the offset (a tracking reference), so no layer reaches into a task.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from nap_newton.config import ranged
from nap_newton.humanoid import spec


@dataclass
class ActionCfg:
    """The YAML ``action:`` section's common keys; each layer's config adds its own (a checkpoint, DDIM steps)."""

    name: str = "identity"
    chunk: int = ranged(1, ge=1)  # frames per MDP step: the policy acts once per chunk, the frames run open loop


_SCALE: dict[torch.device, torch.Tensor] = {}


def action_scale(device: torch.device | str) -> torch.Tensor:
    """(69,) PD-target scale per hinge: pi everywhere, 5 rad on knee flexion (spec), cached per device."""
    device = torch.device(device)
    if device not in _SCALE:
        _SCALE[device] = torch.as_tensor(spec.action_scale(), dtype=torch.float32, device=device)
    return _SCALE[device]


def scale_actions(actions: torch.Tensor) -> torch.Tensor:
    """Normalised hinge actions (..., 69) -> PD targets in radians; shared by identity, latent decoder and NaP."""
    return actions * action_scale(actions.device)


def unscale_targets(targets: torch.Tensor) -> torch.Tensor:
    """PD targets in radians -> the normalised actions that produce them (scripted policies)."""
    return targets / action_scale(targets.device)
