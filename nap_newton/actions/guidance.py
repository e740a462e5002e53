"""The guidance baseline (UniPhys-style; docs/method.md section 8): the NaP layer's prior and
decoder with random initial noise, steered at test time by the gradient of the task's differentiable cost on
the predicted clean chunk (``prior/guidance.py``) instead of by a trained policy. No training: the "policy" is
empty (0 actions; run it with ``play.py --policy zero``).

The task supplies the cost (``Task.guidance_cost``) on world-frame quantities; this layer turns the prior's
canonical prediction into them (the canonical frame is the first real history frame's, as in the prior's tokens;
at an episode's first chunk, with no real frame yet, the character's pose after the reset).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from nap_newton.actions.nap import Anchor, NapLayer, NapLayerCfg
from nap_newton.config import one_of, ranged
from nap_newton.envs.base import FrameEnv, PredictedMotion
from nap_newton.geometry.kinematics import forward_kinematics_matrices
from nap_newton.geometry.rotations import matrix_from_6d, quat_conj, quat_rotate, quat_to_matrix
from nap_newton.humanoid import spec
from nap_newton.humanoid.features import canonical_frame
from nap_newton.prior.guidance import best_of, guided_chunk
from nap_newton.prior.tokens import GROUPS, TOKEN_DIM

# the token groups guidance reads (prior/tokens.py GROUPS, docs/state_layouts.md)
ROOT_POS, ROOT_ROT6D, ROOT_LIN_VEL, JOINT_ROT6D = (GROUPS[k] for k in ("root_pos", "root_rot6d", "root_lin_vel",
                                                                     "joint_rot6d"))  # fmt: skip


@dataclass
class GuidanceLayerCfg(NapLayerCfg):
    name: str = "guidance"
    schedule: str = one_of("full_sequence", ("full_sequence", "autoregressive"))  # both are swept (docs/nap.md)
    scale: float = ranged(1.0, ge=0.0)  # x0' = x0 - scale * d cost / d x_k at every DDIM step
    candidates: int = ranged(1, ge=1)  # noises sampled per world; the cheapest chunk is kept (UniPhys's goal: 20)
    # (world, candidate) rows guided at once: the backward pass through the denoiser holds every row's activations
    # (the paper-size prior about 7 MB a row), so 1000 worlds x 20 candidates go in blocks of whole worlds
    max_rows: int = ranged(4096, ge=1)
    seed: int = 0


class GuidanceLayer(NapLayer):
    def __init__(self, cfg: GuidanceLayerCfg, num_envs: int, device: torch.device | str) -> None:
        super().__init__(cfg, num_envs, device)
        self.cfg: GuidanceLayerCfg = cfg
        self.action_dim = 0
        self._gen = torch.Generator(device=self.device).manual_seed(cfg.seed)

    def noise_of(self, actions: torch.Tensor) -> torch.Tensor:
        """Random initial noise (clamped N(0, I), as in training), ignoring the empty action."""
        n = len(actions)
        return self._noise(n)

    def _noise(self, n: int) -> torch.Tensor:
        x = torch.randn(n, self.chunk, TOKEN_DIM, generator=self._gen, device=self.device)
        return x.clamp(-1.0, 1.0)

    def world_motion(self, x: torch.Tensor, anchor: Anchor) -> PredictedMotion:
        """Normalised tokens (m, k, 254) -> the predicted motion in the world frame, from each world's ``anchor``
        (its canonical frame's root position and rotation, ``NapLayer.history_tokens``)."""
        origin, to_canon = canonical_frame(*anchor)
        raw = self.stats.denormalise(x)
        back = quat_conj(to_canon)[:, None].expand(-1, x.shape[1], 4)
        pos = origin[:, None] + quat_rotate(back, raw[..., ROOT_POS])
        vel = quat_rotate(back, raw[..., ROOT_LIN_VEL])
        root_mat = quat_to_matrix(back) @ matrix_from_6d(raw[..., ROOT_ROT6D])
        local = matrix_from_6d(raw[..., JOINT_ROT6D].unflatten(-1, (spec.NUM_JOINTS, 6)))
        offsets = torch.as_tensor(spec.OFFSETS, dtype=pos.dtype, device=pos.device)
        bodies = forward_kinematics_matrices(spec.PARENTS, offsets, pos, root_mat, local)
        return PredictedMotion(pos, vel, bodies)

    def sample(self, history: torch.Tensor, noise: torch.Tensor, anchor: Anchor, env: FrameEnv) -> torch.Tensor:
        """The guided chunk: the task's cost on the forecast steers every DDIM step (best of the candidates)."""
        c, task = self.cfg, env.task
        reps, n = c.candidates, len(history)
        rows = torch.arange(n, device=self.device).repeat_interleave(reps)  # one row per (world, candidate)
        pos, rot = (a.repeat_interleave(reps, 0) for a in anchor)

        def cost_of(block: slice):
            def cost(x: torch.Tensor) -> torch.Tensor:
                return task.guidance_cost(rows[block], self.world_motion(x, (pos[block], rot[block])))

            return cost

        hist = history.repeat_interleave(reps, 0)
        extra = self._noise(n * (reps - 1)).view(n, reps - 1, *noise.shape[1:])
        starts = torch.cat((noise[:, None], extra), 1).flatten(0, 1)
        step = max(1, c.max_rows // reps) * reps  # whole worlds per block
        blocks = [slice(i, i + step) for i in range(0, len(rows), step)]
        x = torch.cat([guided_chunk(self.prior, hist[b], starts[b], cost_of(b), c.scale, c.ddim_steps, c.schedule)
                       for b in blocks])  # fmt: skip
        if reps == 1:
            return x
        final = cost_of(slice(None))(x).view(n, reps)
        return best_of(x.view(n, reps, *x.shape[1:]), final)
