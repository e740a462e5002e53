"""The humanoid's action convention on torch: PD target = normalised action x scale (``spec.action_scale``).

It lives with the humanoid, not with the action layers, because the scale is a property of the body (knees
flex further than other hinges): every layer scales with it, and a tracking task's reference offset and the
scripted policies unscale with it.
"""

from __future__ import annotations

import torch

from nap_newton.humanoid import spec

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
