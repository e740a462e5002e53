"""Action-layer name -> (layer class, config dataclass): the one list of layers a config's ``action.name`` may
name, next to the task registry. A layer is built as ``layer_cls(cfg, num_envs, device)``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from nap_newton.actions.base import ActionCfg
from nap_newton.actions.guidance import GuidanceLayer, GuidanceLayerCfg
from nap_newton.actions.identity import IdentityCfg, IdentityLayer
from nap_newton.actions.latent import LatentLayer, LatentLayerCfg
from nap_newton.actions.nap import NapLayer, NapLayerCfg
from nap_newton.config import ConfigError, from_dict


@dataclass(frozen=True)
class LayerEntry:
    layer_cls: type
    cfg_cls: type[ActionCfg]


LAYERS: dict[str, LayerEntry] = {
    "identity": LayerEntry(IdentityLayer, IdentityCfg),
    "latent": LayerEntry(LatentLayer, LatentLayerCfg),
    "nap": LayerEntry(NapLayer, NapLayerCfg),
    "guidance": LayerEntry(GuidanceLayer, GuidanceLayerCfg),  # a baseline: no policy, cost gradients
}


def get_layer(name: str) -> LayerEntry:
    if name not in LAYERS:
        raise ConfigError(f"unknown action layer '{name}'; valid layers: {', '.join(sorted(LAYERS))}")
    return LAYERS[name]


def layer_config(data: dict[str, Any] | None) -> ActionCfg:
    """Validate a YAML ``action:`` mapping against its layer's dataclass (``name`` picks it, default identity);
    unknown keys and bad values are errors naming ``action.<key>``."""
    data = dict(data or {})
    name = data.get("name", "identity")
    if not isinstance(name, str):
        raise ConfigError(f"action.name: expected a layer name, got {name!r}")
    try:
        return from_dict(get_layer(name).cfg_cls, data, "action")
    except ValueError as e:  # __post_init__ range checks
        raise ConfigError(str(e)) from e
