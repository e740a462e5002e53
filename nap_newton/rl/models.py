"""rsl-rl model classes this project adds (named in YAML as ``nap_newton.rl.models:<Class>``).

The paper's actor and critic are MLPs [2048, 1024, 512] with SiLU and pre-LayerNorm on the middle layers; rsl-rl
5.5's ``MLP`` has no normalisation layers, so ``LayerNormMLPModel`` swaps its network for one that has them and
keeps everything else of ``MLPModel`` (observation groups and normalisation, output distribution, export).
"""

from __future__ import annotations

import copy
import itertools

import torch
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


def _encode_task(
    x: torch.Tensor, main_index: torch.Tensor, task_index: torch.Tensor, task_mlp: nn.Module
) -> torch.Tensor:
    """The main MLP's input: the main columns of the normalised ``x`` as they are, then the task MLP's output of
    the task columns; one function for training and export, so the exported path is the trained one."""
    return torch.cat((x.index_select(-1, main_index), task_mlp(x.index_select(-1, task_index))), dim=-1)


class TaskEncoderMLPModel(LayerNormMLPModel):
    """The paper's terrain policy: proprioception goes to the main MLP directly, the height map and the task
    inputs (``task_groups``) first through a task MLP (``task_hidden_dims``, [512, 256]) whose output joins it.

    Observation normalisation covers every group, as in ``MLPModel``; the normalised vector is then split by
    group. Used for actor and critic alike (``obs_groups`` names all groups, ``task_groups`` the encoded ones)."""

    def __init__(self, obs, obs_groups, obs_set, output_dim, hidden_dims=(256, 256, 256), activation="elu",
                 obs_normalization=False, distribution_cfg=None, task_groups=("task", "height_map"),
                 task_hidden_dims=(512, 256)) -> None:  # fmt: skip
        groups = list(obs_groups[obs_set])
        missing = [g for g in task_groups if g not in groups]
        if missing or len(task_groups) == len(groups):
            raise ValueError(
                f"{obs_set}: task_groups {list(task_groups)} must be some, not all, of the observation groups {groups}"
            )
        sizes = [int(obs[g].shape[-1]) for g in groups]
        starts = [sum(sizes[:i]) for i in range(len(groups))]
        self._main_cols = [c for g, s, n in zip(groups, starts, sizes, strict=True) if g not in task_groups
                           for c in range(s, s + n)]  # fmt: skip
        self._task_cols = [c for g, s, n in zip(groups, starts, sizes, strict=True) if g in task_groups
                           for c in range(s, s + n)]  # fmt: skip
        self._task_out = int(task_hidden_dims[-1])
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation, obs_normalization,
                         distribution_cfg)  # fmt: skip
        layers: list[nn.Module] = []
        width = len(self._task_cols)
        for h in task_hidden_dims:
            layers += [nn.Linear(width, h), resolve_nn_activation(activation)]
            width = h
        self.task_mlp = nn.Sequential(*layers)
        self.register_buffer("main_index", torch.tensor(self._main_cols), persistent=False)
        self.register_buffer("task_index", torch.tensor(self._task_cols), persistent=False)

    def _get_latent_dim(self) -> int:
        return len(self._main_cols) + self._task_out

    def get_latent(self, obs, masks=None, hidden_state=None) -> torch.Tensor:
        x = super().get_latent(obs, masks, hidden_state)  # concatenated and normalised
        return _encode_task(x, self.main_index, self.task_index, self.task_mlp)

    def as_jit(self) -> nn.Module:
        return _ExportTaskEncoderMLP(self)

    def as_onnx(self) -> nn.Module:
        return _ExportTaskEncoderMLP(self)


class _ExportTaskEncoderMLP(nn.Module):
    """``TaskEncoderMLPModel``'s deterministic action for export (ONNX or TorchScript): the input is its groups
    concatenated in ``obs_groups`` order, as rsl-rl's exported ``MLPModel`` takes them; normalised, split into
    the main and the task columns, the task MLP, the main MLP, the distribution's deterministic output."""

    is_recurrent: bool = False

    def __init__(self, model: TaskEncoderMLPModel) -> None:
        super().__init__()
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.task_mlp = copy.deepcopy(model.task_mlp)
        self.mlp = copy.deepcopy(model.mlp)
        self.register_buffer("main_index", model.main_index.clone())
        self.register_buffer("task_index", model.task_index.clone())
        self.deterministic_output = (
            model.distribution.as_deterministic_output_module() if model.distribution is not None else nn.Identity()
        )
        self.input_size = model.obs_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = _encode_task(self.obs_normalizer(x), self.main_index, self.task_index, self.task_mlp)
        return self.deterministic_output(self.mlp(x))

    def get_dummy_inputs(self) -> tuple[torch.Tensor]:
        return (torch.zeros(1, self.input_size),)

    @property
    def input_names(self) -> list[str]:
        return ["obs"]

    @property
    def output_names(self) -> list[str]:
        return ["actions"]
