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

# each world's canonical frame in the world: root position (n, 3) and rotation (n, 4) (NapLayer.history_tokens)
Anchor = tuple[torch.Tensor, torch.Tensor]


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
        history, anchor = self.history_tokens(env)
        out = self.stats.denormalise(self.sample(history, noise, anchor, env))
        self.latents, self.predicted, self._frame = out[..., Z], out, 0

    def history_tokens(self, env: FrameEnv) -> tuple[torch.Tensor, Anchor]:
        """Every world's normalised history (n, h, 254), for one sampler call over all worlds: the slots no real
        frame has filled yet hold the dataset's mean token (zero once z-scored), the real frames are canonical to
        the world's first real frame (the window's first token in training), so the tokens are made per number
        of real frames present. And each world's anchor, the root (position, rotation) that canonical frame was
        taken from: the first real frame's, or at an episode's first chunk, with none yet, the live root."""
        n, h = len(self.count), self.cfg.history
        history = torch.zeros(n, h, TOKEN_DIM, device=self.device)  # the dataset's mean token
        pos, rot = env.scene.root_pos.clone(), env.scene.root_rot.clone()
        have = self.count.clamp(max=h)
        for length in range(1, h + 1):
            ids = (have == length).nonzero(as_tuple=False).squeeze(-1)
            if ids.numel() == 0:
                continue
            past = {key: v[ids, h - length :] for key, v in self.hist.items()}
            history[ids, h - length :] = self.stats.normalise(record_tokens(past))
            pos[ids], rot[ids] = past["root_pos"][:, 0], past["root_rot"][:, 0]
        return history, (pos, rot)

    def sample(self, history: torch.Tensor, noise: torch.Tensor, anchor: Anchor, env: FrameEnv) -> torch.Tensor:
        """Every world's clean normalised chunk (n, k, 254) from its normalised ``history`` and initial ``noise``
        (``anchor``: where each world's canonical frame lies, for layers that need the world frame)."""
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
