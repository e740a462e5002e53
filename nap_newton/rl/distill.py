"""Online distillation of the tracker into the latent action model, through rsl-rl 5.5's ``Distillation``.

DAgger as PULSE does it (docs/method.md section 3): the student acts with its decoder's output
(z sampled from the encoder), the frozen teacher labels every visited state with its mean action; the loss is
||D(s, z) - a_teacher|| + beta * KL(q || p) + w * ||mu_t - rho mu_{t-1}|| (consecutive frames of one episode).

rsl-rl's ``Distillation`` supplies the rollout storage, the checkpoint layout (student, teacher, optimizer) and
the runner integration; its ``update`` (per-step MSE) is replaced. The teacher is the tracker's actor, whose
actions are residuals on the reference (``track.residual_actions``); the student must act without a reference,
so it learns absolute actions: the teacher's label is its residual plus the reference offset, which the tracking
task hands over as the observation group ``pd_offset`` (``track.offset_observation``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from rsl_rl.algorithms import Distillation
from rsl_rl.models import MLPModel
from tensordict import TensorDict
from torch import nn

from nap_newton.config import from_dict, one_of, ranged, to_dict
from nap_newton.prior.latent import (
    PRESETS,
    PROPRIO_DIM,
    LatentActionModel,
    LatentLossCfg,
    LatentModelCfg,
    ar1_loss,
    kl_per_dim,
    reparameterize,
)
from nap_newton.rl.algorithm import AlgorithmCfg, TrainConfig


@dataclass
class DistillCfg(AlgorithmCfg):
    """The YAML ``algorithm:`` section of a distillation run (``name: distill``): the tracker's actor (the config's
    ``actor`` section) distilled from ``teacher`` into the latent action model."""

    name: str = "distill"
    teacher: str | None = None  # tracker checkpoint (or run folder); --teacher overrides
    preset: str = one_of("small", tuple(PRESETS))  # LatentModelCfg preset: reference (PULSE's sizes) | small (CPU)
    model: dict[str, Any] = field(default_factory=dict)  # overrides of the preset's LatentModelCfg fields
    loss: LatentLossCfg = field(default_factory=LatentLossCfg)
    learning_rate: float = ranged(5e-4, gt=0.0)
    num_learning_epochs: int = ranged(6, ge=1)
    num_mini_batches: int = ranged(4, ge=1)  # split by worlds: each minibatch keeps whole time-ordered rollouts
    max_grad_norm: float = ranged(50.0, gt=0.0)

    def teacher_checkpoint(self) -> str | None:
        return self.teacher

    def model_cfg(self) -> LatentModelCfg:
        if self.preset not in PRESETS:
            raise ValueError(f"distill.preset: unknown preset '{self.preset}'; valid: {', '.join(PRESETS)}")
        base = {k: getattr(PRESETS[self.preset], k) for k in LatentModelCfg.__dataclass_fields__}
        return from_dict(LatentModelCfg, {**base, **self.model}, "algorithm.model")


def distill_sections(cfg: TrainConfig) -> dict[str, Any]:
    """rsl-rl's ``algorithm`` (``LatentDistillation``), ``student`` (the latent model) and ``teacher`` (the
    tracker's actor, as the config's ``actor`` section describes it) sections."""
    dc = cfg.algorithm
    return {
        "algorithm": {
            "class_name": "nap_newton.rl.distill:LatentDistillation",
            "num_learning_epochs": dc.num_learning_epochs,
            "num_mini_batches": dc.num_mini_batches,
            "learning_rate": dc.learning_rate,
            "max_grad_norm": dc.max_grad_norm,
            "loss": to_dict(dc.loss),
        },
        "student": {"class_name": "nap_newton.rl.distill:LatentStudent", "model": to_dict(dc.model_cfg())},
        "teacher": {**cfg.actor.rsl_dict(), "class_name": "nap_newton.rl.distill:OffsetTeacher"},
    }


class LatentStudent(nn.Module):
    """rsl-rl model interface over ``LatentActionModel``: reads the ``policy`` group (proprioception first, then
    the tracking observation), acts with the decoder; deterministic output uses z = encoder mean."""

    is_recurrent = False

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        model: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.obs_groups = obs_groups[obs_set]
        dim = sum(obs[g].shape[-1] for g in self.obs_groups)
        if dim <= PROPRIO_DIM:
            raise ValueError(f"the student needs proprioception ({PROPRIO_DIM}) plus a tracking observation, got {dim}")
        self.cfg = from_dict(LatentModelCfg, model or {}, "distill.model")
        self.model = LatentActionModel(self.cfg, task_dim=dim - PROPRIO_DIM)
        if output_dim != 69:
            raise ValueError(f"the latent model decodes 69 PD targets, the env has {output_dim} actions")
        # a buffer, so that it moves with the model to its device before the first forward pass sets it
        self.register_buffer("_std", torch.zeros(self.cfg.latent_dim), persistent=False)

    def split(self, obs: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([obs[g] for g in self.obs_groups], dim=-1)
        return x[..., :PROPRIO_DIM], x[..., PROPRIO_DIM:]

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False):
        proprio, task = self.split(obs)
        mu, logvar = self.model.encode(proprio, task)
        self._std = torch.exp(0.5 * logvar).mean(0).detach()
        z = reparameterize(mu, logvar) if stochastic_output else mu
        return self.model.decode(proprio, z)

    # the rest of rsl-rl's model interface: no recurrence, statistics frozen from the teacher
    def reset(self, dones=None, hidden_state=None) -> None:
        pass

    def get_hidden_state(self):
        return None

    def detach_hidden_state(self, dones=None) -> None:
        pass

    def update_normalization(self, obs) -> None:
        pass

    @property
    def output_std(self) -> torch.Tensor:
        """The encoder's mean standard deviation per latent dimension (logged as the policy's noise)."""
        return self._std

    def copy_teacher_statistics(self, teacher: MLPModel) -> None:
        """The teacher's observation normaliser, frozen, split into proprioception and tracking parts (rsl-rl
        divides by std + eps)."""
        norm = teacher.obs_normalizer
        if not hasattr(norm, "_mean"):
            raise ValueError("the teacher has no observation normaliser (obs_normalization: false) to copy")
        mean, std = norm._mean.squeeze(0), norm._std.squeeze(0) + norm.eps
        if mean.numel() != self.model.proprio_dim + self.model.task_dim:
            raise ValueError(
                f"the teacher normalises {mean.numel()} observations, the student reads "
                f"{self.model.proprio_dim + self.model.task_dim}"
            )
        self.model.norm_proprio.set(mean[:PROPRIO_DIM], std[:PROPRIO_DIM])
        self.model.norm_task.set(mean[PROPRIO_DIM:], std[PROPRIO_DIM:])


class OffsetTeacher(MLPModel):
    """The tracker's actor, its (residual) mean action plus the reference offset the env hands over in the
    ``pd_offset`` group: the absolute normalised PD target the student learns."""

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False):
        action = super().forward(obs, masks, hidden_state, stochastic_output=False)
        return action + obs["pd_offset"] if "pd_offset" in obs else action


class LatentDistillation(Distillation):
    """rsl-rl's Distillation with PULSE's loss and schedule, on minibatches of whole worlds (so the AR1 term sees
    consecutive frames)."""

    def __init__(
        self,
        student: LatentStudent,
        teacher: MLPModel,
        storage,
        num_learning_epochs: int = 6,
        num_mini_batches: int = 4,
        learning_rate: float = 5e-4,
        max_grad_norm: float | None = 50.0,
        loss: dict[str, Any] | None = None,
        device: str = "cpu",
        multi_gpu_cfg: dict | None = None,
        **kwargs: Any,
    ) -> None:
        steps = storage.num_transitions_per_env
        super().__init__(
            student,
            teacher,
            storage,
            num_learning_epochs=num_learning_epochs,
            gradient_length=steps,  # unused by this update; silences the divisibility warning
            learning_rate=learning_rate,
            max_grad_norm=max_grad_norm,
            device=device,
            multi_gpu_cfg=multi_gpu_cfg,
        )
        self.loss_cfg = from_dict(LatentLossCfg, loss or {}, "distill.loss")
        self.num_mini_batches = min(num_mini_batches, storage.num_envs)  # minibatches are sets of whole worlds

    def losses(
        self, obs: TensorDict, target: torch.Tensor, new_episode: torch.Tensor, beta: float
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Time-major (T, n) observations and teacher actions -> the total loss and its parts."""
        t, n = target.shape[:2]
        proprio, task = self.student.split(obs)
        m = self.student.model
        mu_q, lv_q = m.encode(proprio, task)
        mu_p, lv_p = m.prior_dist(proprio)
        action = m.decode(proprio, reparameterize(mu_q, lv_q))
        err = (action - target.flatten(0, 1)).norm(dim=-1).mean()
        kl_dims = kl_per_dim(mu_q, lv_q, mu_p, lv_p)
        kl = kl_dims.sum(-1).mean()
        ar1 = ar1_loss(mu_q.reshape(t, n, -1), new_episode, self.loss_cfg.ar1_rho)
        total = err + beta * kl + self.loss_cfg.ar1_weight * ar1
        parts = {"action_error": err.item(), "kl": kl.item(), "ar1": ar1.item(), "beta": beta}
        parts["kl_dim_min"] = kl_dims.detach().flatten(0, -2).mean(0).min().item()
        return total, parts

    def resume_at(self, iteration: int) -> None:
        """Go on with beta's schedule at ``iteration`` of the whole training (what a resumed run continues), not at
        the first: PULSE's schedule holds beta for 2500 iterations, more than any one window trains."""
        self.num_updates = iteration

    def update(self) -> dict[str, float]:
        self.num_updates += 1  # iteration i (from 0) of the whole training runs with beta(i + 1)
        st = self.storage
        beta = self.loss_cfg.beta(self.num_updates)
        dones = st.dones.squeeze(-1).bool()
        new_episode = torch.zeros_like(dones)
        new_episode[1:] = dones[:-1]  # the observation after a done is a reset state
        sums: dict[str, float] = {}
        count = 0
        for _ in range(self.num_learning_epochs):
            for idx in torch.randperm(st.num_envs, device=self.device).chunk(self.num_mini_batches):
                obs = st.observations[:, idx].flatten(0, 1)
                target = st.privileged_actions[:, idx]
                loss, parts = self.losses(obs, target, new_episode[:, idx], beta)
                self.optimizer.zero_grad()
                loss.backward()
                if self.is_multi_gpu:
                    self.reduce_parameters()
                if self.max_grad_norm:
                    nn.utils.clip_grad_norm_(self.student.parameters(), self.max_grad_norm)
                self.optimizer.step()
                for k, v in parts.items():
                    sums[k] = sums.get(k, 0.0) + v
                count += 1
        st.clear()
        return {k: v / count for k, v in sums.items()}

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """A tracker checkpoint loads the teacher and copies its statistics into the student; a distillation
        checkpoint restores everything."""
        from_tracker = "actor_state_dict" in loaded_dict
        out = super().load(loaded_dict, load_cfg, strict)
        if from_tracker:
            self._raw_student.copy_teacher_statistics(self._raw_teacher)
        return out


def kl_per_dimension(student: LatentStudent, obs: TensorDict) -> torch.Tensor:
    """Mean KL(q || p) of each latent dimension over a batch (a dimension near 0 carries nothing: collapsed)."""
    proprio, task = student.split(obs)
    mu_q, lv_q = student.model.encode(proprio, task)
    mu_p, lv_p = student.model.prior_dist(proprio)
    return kl_per_dim(mu_q, lv_q, mu_p, lv_p).mean(0)


def load_teacher(runner, path: str | Path) -> None:
    """Load a tracker checkpoint as the frozen teacher; a checkpoint whose observation layout or network does
    not fit the distillation run is named with what it was made for."""
    from nap_newton.rl import checkpoints as C

    path = Path(path)
    data = C.read(path, map_location=runner.device)
    if "actor_state_dict" not in data:
        raise C.CheckpointError(f"{path} is not a tracker (PPO) checkpoint: no actor_state_dict")
    made = (data.get("infos") or {}).get("nap")
    expected = runner.meta()
    if made is not None:
        want = {"task": "track", "obs": expected["obs"], "actor": expected["teacher"]}
        if (
            made.get("task") not in ("track", None)
            or made.get("actor") != want["actor"]
            or any(made.get("obs", {}).get(g) != expected["obs"].get(g) for g in ("policy",))
        ):
            raise C.CheckpointError(
                f"teacher {path} was made for {C.describe(made)}; this distillation run's teacher expects "
                f"task track, obs policy {expected['obs'].get('policy')}, actor {expected['teacher']}"
            )
    try:
        runner.alg.load(data, {"teacher": True, "iteration": False}, True)
    except RuntimeError as e:
        first = [ln.strip() for ln in str(e).splitlines() if ln.strip()][1:3]
        raise C.CheckpointError(f"teacher {path} does not fit this run's teacher network: {'; '.join(first)}") from e


__all__ = ["DistillCfg", "LatentDistillation", "LatentStudent", "OffsetTeacher", "load_teacher"]
