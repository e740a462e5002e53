"""Export a trained NaP controller's decision path to ONNX, for programs that have neither rsl-rl nor this
training stack nor a GPU (a game, a robot stack, a renderer).

The path has two rates, so it is two graphs (docs/deploy.md):

- ``chunk.onnx``, once per chunk: the policy (its observation normaliser inside) acts on the observation, its
  action is clamped and repeated k times as the prior's initial noise, the history of h raw frames is turned
  into the prior's tokens (canonicalised to the first real frame, z-scored; slots without a real frame hold the
  dataset's mean token, as the training-time layer does), the prior denoises the chunk (DDIM, its schedule
  unrolled) and the k latents come out de-normalised;
- ``decoder.onnx``, once per frame: the decoder turns the live proprioception and that frame's latent into PD
  targets (the action scale inside: pi per hinge, 5 rad on knee flexion).

``controller.json`` beside them names every input and output, their layouts and the constants (k, h, DDIM steps,
schedule), and the identities of the checkpoints they came from. Everything is pure torch here; rsl-rl is used
only to read the policy checkpoint (``load_policy``), never by what runs the exported files.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from nap_newton.humanoid.features import PROPRIO_DIM, canonical_frame, compact_state
from nap_newton.humanoid.pd import action_scale
from nap_newton.prior.diffusion import CausalDenoiser, sample_chunk
from nap_newton.prior.latent import LatentActionModel
from nap_newton.prior.tokens import FRAME_DIM, FRAME_FIELDS, LATENT_DIM, STATE_FIELDS, TOKEN_DIM, TokenStats


def split_frames(frames: torch.Tensor) -> dict[str, torch.Tensor]:
    """(..., 183) raw frames -> their fields (the layout of ``prior.tokens.FRAME_FIELDS``)."""
    out, i = {}, 0
    for name, n in FRAME_FIELDS.items():
        out[name] = frames[..., i : i + n]
        i += n
    return out


class ChunkDecision(nn.Module):
    """(observation (B, O), raw history (B, h, 183), real frames in it (B,)) -> the chunk's latents (B, k, 32)."""

    def __init__(self, policy: nn.Module, prior: CausalDenoiser, stats: TokenStats, chunk: int, history: int,
                 ddim_steps: int, schedule: str, latent_only: bool) -> None:  # fmt: skip
        super().__init__()
        self.policy, self.prior, self.stats = policy, prior, stats
        self.chunk, self.history, self.ddim_steps, self.schedule = chunk, history, ddim_steps, schedule
        self.latent_only = latent_only

    def tokens(self, frames: torch.Tensor, real: torch.Tensor) -> torch.Tensor:
        """Normalised history tokens (B, h, 254): real frames canonicalised to the first real one, mean tokens
        (zeros) in the slots before it."""
        h = self.history
        f = split_frames(frames)
        first = (h - real).clamp(0, h - 1)  # index of the first real frame (any index when there is none)
        pick = first[:, None, None]
        origin, to_canon = canonical_frame(
            f["root_pos"].gather(1, pick.expand(-1, 1, 3))[:, 0], f["root_rot"].gather(1, pick.expand(-1, 1, 4))[:, 0]
        )
        state = compact_state(*(f[k] for k in STATE_FIELDS), origin[:, None], to_canon[:, None])
        tok = self.stats.normalise(torch.cat((f["z"], state), dim=-1))
        slot = torch.arange(h, device=frames.device)[None, :]
        return torch.where((slot >= (h - real)[:, None])[..., None], tok, torch.zeros_like(tok))

    def forward(self, obs: torch.Tensor, frames: torch.Tensor, real: torch.Tensor) -> torch.Tensor:
        w = self.policy(obs).clamp(-1.0, 1.0)
        if self.latent_only:
            w = torch.cat((w, torch.zeros(w.shape[0], TOKEN_DIM - LATENT_DIM, device=w.device, dtype=w.dtype)), -1)
        noise = w[:, None, :].expand(-1, self.chunk, -1)
        x = sample_chunk(self.prior, self.tokens(frames, real), noise, self.ddim_steps, self.schedule)
        return self.stats.denormalise(x)[..., :LATENT_DIM]


class DecoderStep(nn.Module):
    """(proprioception (B, 358), latent (B, 32)) -> PD targets (B, 69), the action scale applied."""

    def __init__(self, decoder: LatentActionModel) -> None:
        super().__init__()
        self.decoder = decoder
        self.register_buffer("scale", action_scale("cpu").clone())

    def forward(self, proprio: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return self.decoder.decode(proprio, z) * self.scale


@contextmanager
def quiet_exporter() -> Iterator[None]:
    """torch 2.13's ONNX exporter warns about itself (its LeafSpec deprecation) and that one Dim shared by several
    inputs keeps a single name: both say nothing about the exported graph, so they are silenced by message."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\)", category=FutureWarning)
        warnings.filterwarnings("ignore", message=r"# The axis name: batch will not be used", category=UserWarning)
        yield


@dataclass
class Exported:
    chunk: Path
    decoder: Path
    layout: Path


def export_controller(chunk_module: ChunkDecision, decoder_module: DecoderStep, out: Path, meta: dict) -> Exported:
    """Write ``chunk.onnx``, ``decoder.onnx`` and ``controller.json`` to ``out`` (batch dimension dynamic)."""
    out.mkdir(parents=True, exist_ok=True)
    chunk_module, decoder_module = chunk_module.eval().cpu(), decoder_module.eval().cpu()
    obs_dim = int(meta["obs_dim"])
    h = chunk_module.history
    ex_chunk = (torch.zeros(2, obs_dim), torch.zeros(2, h, FRAME_DIM), torch.full((2,), h, dtype=torch.long))
    batch = torch.export.Dim("batch", min=1)
    paths = Exported(out / "chunk.onnx", out / "decoder.onnx", out / "controller.json")
    with torch.no_grad(), quiet_exporter():
        torch.onnx.export(chunk_module, ex_chunk, paths.chunk, input_names=["obs", "history", "real_frames"],
                          output_names=["latents"], dynamo=True, external_data=False, optimize=False,
                          dynamic_shapes=({0: batch}, {0: batch}, {0: batch}))  # fmt: skip
        ex_dec = (torch.zeros(2, PROPRIO_DIM), torch.zeros(2, LATENT_DIM))
        torch.onnx.export(decoder_module, ex_dec, paths.decoder, input_names=["proprio", "z"],
                          output_names=["pd_targets"], dynamo=True, external_data=False, optimize=False,
                          dynamic_shapes=({0: batch}, {0: batch}))  # fmt: skip
    for path in (paths.chunk, paths.decoder):
        _strip(path)
    layout = {
        "format": "nap-newton controller 1",
        "chunk.onnx": {
            "inputs": {
                "obs": f"(B, {obs_dim}) float32: the policy's observation, {meta['obs_layout']}",
                "history": f"(B, {h}, {FRAME_DIM}) float32: the last {h} frames, oldest first, each "
                + ", ".join(f"{name} ({n})" for name, n in FRAME_FIELDS.items())
                + "; z is the latent executed in that frame, the state the one after it, world frame, "
                "quaternions xyzw, hinge order docs/state_layouts.md",
                "real_frames": f"(B,) int64: how many of the {h} are real (0 after a reset; the rest are ignored)",
            },
            "outputs": {"latents": f"(B, {chunk_module.chunk}, {LATENT_DIM}) float32: one latent per frame"},
        },
        "decoder.onnx": {
            "inputs": {
                "proprio": f"(B, {PROPRIO_DIM}) float32: proprioception (docs/state_layouts.md)",
                "z": f"(B, {LATENT_DIM}) float32: this frame's latent",
            },
            "outputs": {"pd_targets": "(B, 69) float32: PD targets (rad), hinge order docs/state_layouts.md"},
        },
        "loop": "per chunk: chunk.onnx; then per frame i < k: decoder.onnx(proprio, latents[:, i]), step the "
        "physics, append (latents[:, i], the state after it) to the history",
        "chunk": chunk_module.chunk,
        "history": h,
        "ddim_steps": chunk_module.ddim_steps,
        "schedule": chunk_module.schedule,
        **{k: v for k, v in meta.items() if k not in ("obs_layout",)},
    }
    paths.layout.write_text(json.dumps(layout, indent=2) + "\n")
    return paths


def _strip(path: Path) -> None:
    """Drop what torch's exporter records for debugging (per-node stack traces and scopes, value infos): for the
    autoregressive sampler that is 60% of the file, and nothing a runtime reads."""
    import onnx

    model = onnx.load(str(path))
    for node in model.graph.node:
        del node.metadata_props[:]
    del model.graph.value_info[:]
    onnx.save(model, str(path))
