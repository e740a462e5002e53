"""What every action layer shares: its config's common keys (the ``action * scale`` step is the humanoid's:
``humanoid/pd.py``).

A layer maps the policy's action (and the frame's state) to PD targets *relative to the task's offset*; the frame
env adds the offset (a tracking reference), so no layer reaches into a task.
"""

from __future__ import annotations

from dataclasses import dataclass

from nap_newton.config import ranged


@dataclass
class ActionCfg:
    """The YAML ``action:`` section's common keys; each layer's config adds its own (a checkpoint, DDIM steps)."""

    name: str = "identity"
    chunk: int = ranged(1, ge=1)  # frames per MDP step: the policy acts once per chunk, the frames run open loop
