"""rsl-rl model classes this project adds (named in YAML as ``nap_newton.rl.models:<Class>``).

The paper's actor and critic are MLPs [2048, 1024, 512] with SiLU and pre-LayerNorm on the middle layers; rsl-rl
5.5's ``MLP`` has no normalisation layers, so ``LayerNormMLPModel`` swaps its network for one that has them and
keeps everything else of ``MLPModel`` (observation groups and normalisation, output distribution, export).
"""

from __future__ import annotations

import itertools

import torch.nn as nn
from rsl_rl.models import MLPModel
from rsl_rl.utils import resolve_nn_activation


class LayerNormMLP(nn.Sequential):
    """Linear -> act, then (LayerNorm -> Linear -> act) per further hidden layer, then the output Linear.

    "Pre-LayerNorm on the middle layers": each hidden-to-hidden Linear sees a normalised input; the first layer
    (fed normalised observations already) and the output layer have none. For [2048, 1024, 512]: LN(2048) before
    2048 -> 1024 and LN(1024) before 1024 -> 512."""

    def __init__(self, input_dim: int, output_dim: int, hidden_dims: list[int], activation: str) -> None:
        if not hidden_dims:
            raise ValueError("LayerNormMLP needs at least one hidden layer")
        layers: list[nn.Module] = [nn.Linear(input_dim, hidden_dims[0]), resolve_nn_activation(activation)]
        for a, b in itertools.pairwise(hidden_dims):
            layers += [nn.LayerNorm(a), nn.Linear(a, b), resolve_nn_activation(activation)]
        layers.append(nn.Linear(hidden_dims[-1], output_dim))
        super().__init__(*layers)


class LayerNormMLPModel(MLPModel):
    """``MLPModel`` whose MLP has pre-LayerNorm on the middle layers (same arguments as ``MLPModel``)."""

    def __init__(
        self,
        obs,
        obs_groups,
        obs_set,
        output_dim,
        hidden_dims=(256, 256, 256),
        activation="elu",
        obs_normalization=False,
        distribution_cfg=None,
    ) -> None:
        super().__init__(
            obs, obs_groups, obs_set, output_dim, hidden_dims, activation, obs_normalization, distribution_cfg
        )
        out = self.mlp[-1].out_features
        self.mlp = LayerNormMLP(self._get_latent_dim(), out, list(hidden_dims), activation)
        if self.distribution is not None:
            self.distribution.init_mlp_weights(self.mlp)
