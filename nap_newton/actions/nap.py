"""The NaP action layer: the policy's action is the initial noise of the frozen diffusion prior.

Per chunk (docs/method.md section 6): the action w (254 numbers, state and latent parts; or 32
with ``noise: latent_only``) is clamped to +-1 and repeated k times as the chunk's initial noise; the prior
denoises it (DDIM, ``ddim_steps``) given each world's history of h frames; the k latents are de-normalised and go
through the frozen decoder one per frame, from the simulator's real proprioception; the k frames run open loop
and enter the history. The prior acts from an episode's first chunk: the paper's history buffer is "initialized
using the mean and standard deviation of the training dataset" (supplementary symbol table), so the slots no
real frame has filled yet hold the dataset's mean token (zero once z-scored; docs/nap.md). Prior and decoder run
without gradients, batched over all worlds on the simulation device.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from nap_newton.actions.base import ActionCfg
from nap_newton.config import one_of, ranged
from nap_newton.envs.base import FrameEnv
from nap_newton.humanoid.features import COMPACT_STATE_DIM
from nap_newton.humanoid.pd import scale_actions
from nap_newton.paths import file_id, project_path
from nap_newton.prior.diffusion import sample_chunk
from nap_newton.prior.latent import load_latent_model
from nap_newton.prior.load import load_prior
from nap_newton.prior.tokens import FRAME_FIELDS, LATENT_DIM, STATE, TOKEN_DIM, Z, record_tokens, state_record


@dataclass
class NapLayerCfg(ActionCfg):
    name: str = "nap"
    chunk: int = ranged(8, ge=1)  # k: 8 on flat ground, 4 on terrain and for hand reaching (paper)
    prior: str = ""  # scripts/train_prior.py run or checkpoint
    latent: str = ""  # the distillation run whose decoder the prior's dataset came from
    ddim_steps: int = ranged(5, ge=1)
    schedule: str = one_of("autoregressive", ("full_sequence", "autoregressive"))  # the fork's default (docs/nap.md)
    history: int = ranged(4, ge=1)  # h real frames of context
    noise: str = one_of("state_latent", ("state_latent", "latent_only"))  # latent_only: the paper's ablation


class NapLayer:
    def __init__(self, cfg: NapLayerCfg, num_envs: int, device: torch.device | str) -> None:
        from nap_newton.paths import latest_checkpoint  # a run folder or a file, like every checkpoint

        for key in ("prior", "latent"):
            if not getattr(cfg, key):
                raise ValueError(f"action.{key}: the NaP layer needs a {key} checkpoint")
        self.cfg, self.chunk = cfg, cfg.chunk
        self.device = torch.device(device)
        found = {}
        for key, maker in (("prior", "scripts/train_prior.py"), ("latent", "scripts/train.py --task distill")):
            try:
                found[key] = latest_checkpoint(project_path(getattr(cfg, key)))
            except FileNotFoundError as e:
                raise FileNotFoundError(f"action.{key}: {e} (one is made by {maker})") from e
        self.prior, self.stats = load_prior(found["prior"], device)
        self.decoder = load_latent_model(found["latent"], device)
        self.prior_file, self.latent_file = found["prior"], found["latent"]
        if cfg.history + cfg.chunk > self.prior.cfg.max_frames:
            raise ValueError(
                f"action: history {cfg.history} + chunk {cfg.chunk} exceed the {self.prior.cfg.max_frames} frames "
                f"the prior {found['prior']} was built for"
            )
        z_prior, z_model = self.prior.cfg.token_dim - COMPACT_STATE_DIM, self.decoder.cfg.latent_dim
        if not z_prior == z_model == LATENT_DIM:
            raise ValueError(
                f"action: the prior {found['prior']} was built for latents of {z_prior} numbers and the latent model "
                f"{found['latent']} makes {z_model} (this build uses {LATENT_DIM}): they are not one pair"
            )
        self.action_dim = LATENT_DIM if cfg.noise == "latent_only" else TOKEN_DIM
        n, h = num_envs, cfg.history
        self.hist = {k: torch.zeros(n, h, width, device=device) for k, width in FRAME_FIELDS.items()}
        self.hist["root_rot"][..., 3] = 1.0
        self.count = torch.zeros(n, dtype=torch.long, device=device)  # real frames in the history (<= h)
        self.latents = torch.zeros(n, cfg.chunk, LATENT_DIM, device=device)
        self._frame = 0
        self.predicted: torch.Tensor | None = None  # the last chunk's de-normalised tokens (predicted states)

    def noise_of(self, actions: torch.Tensor) -> torch.Tensor:
        """(n, A) policy actions -> (n, k, 254) initial noise: clamped to +-1, repeated over the chunk."""
        w = actions.clamp(-1.0, 1.0)
        if self.cfg.noise == "latent_only":
            w = torch.cat((w, torch.zeros(len(w), TOKEN_DIM - LATENT_DIM, device=w.device)), dim=-1)
        return w[:, None, :].expand(-1, self.chunk, -1)

    @torch.no_grad()
    def begin_chunk(self, actions: torch.Tensor, env: FrameEnv) -> None:
        noise = self.noise_of(actions.to(self.device))
        n, k = noise.shape[:2]
        lat = torch.empty(n, k, LATENT_DIM, device=self.device)
        pred = torch.empty(n, k, TOKEN_DIM, device=self.device)
        h = self.cfg.history
        have = self.count.clamp(max=h)
        for length in range(h + 1):  # one batched call per number of real frames present
            ids = (have == length).nonzero(as_tuple=False).squeeze(-1)
            if ids.numel() == 0:
                continue
            past = {key: v[ids, h - length :] for key, v in self.hist.items()}
            mean = torch.zeros(len(ids), h - length, TOKEN_DIM, device=self.device)  # the dataset's mean token
            real = mean[:, :0]
            if length:  # canonical to the first real frame (the window's first token in training)
                real = self.stats.normalise(record_tokens(past))
            x = self.sample(ids, torch.cat((mean, real), 1), noise[ids], past, env)
            out = self.stats.denormalise(x)
            lat[ids], pred[ids] = out[..., Z], out
        self.latents, self.predicted, self._frame = lat, pred, 0

    def sample(
        self,
        ids: torch.Tensor,
        history: torch.Tensor,
        noise: torch.Tensor,
        past: dict[str, torch.Tensor],
        env: FrameEnv,
    ) -> torch.Tensor:
        """The clean normalised chunk (m, k, 254) of worlds ``ids`` from their normalised ``history`` tokens and
        initial ``noise`` (``past``: their raw history frames, for layers that need the world frame)."""
        return sample_chunk(self.prior, history, noise, self.cfg.ddim_steps, self.cfg.schedule)

    @torch.no_grad()
    def frame_targets(self, frame: int, env: FrameEnv) -> torch.Tensor:
        self._frame = frame
        return scale_actions(self.decoder.decode(env.proprioception(), self.latents[:, frame]))

    @torch.no_grad()
    def observe_frame(self, env: FrameEnv, alive: torch.Tensor) -> None:
        """The frame just simulated becomes the newest history token (z executed, state after it)."""
        new = {"z": self.latents[:, self._frame], **state_record(env.scene)}
        live = alive[:, None, None]
        for key, v in self.hist.items():
            shifted = torch.cat((v[:, 1:], new[key][:, None].to(v)), dim=1)
            self.hist[key] = torch.where(live, shifted, v)
        self.count += alive.long()

    def reset(self, env_ids: torch.Tensor, env: FrameEnv) -> None:
        self.count[env_ids] = 0

    def identity(self) -> dict:
        """What a policy trained through this layer was made for: the chunk, the prior and the latent model (by
        content, so a retrained prior at the same path is told apart); a checkpoint that says otherwise is refused."""
        return {"chunk": self.chunk, "prior_id": file_id(self.prior_file), "latent_id": file_id(self.latent_file)}

    def predicted_states(self) -> torch.Tensor | None:
        """(n, k, 222) the states the prior predicted for the last chunk (its canonical frame), for evaluation."""
        return None if self.predicted is None else self.predicted[..., STATE]
