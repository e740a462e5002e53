"""The diffusion prior's internals against values worked out by hand (issue 27): DDIM with an oracle denoiser,
diffusion forcing's per-frame noise levels, the history's stabilisation level, the min(SNR, 5) weight, the
dataset's z-score statistics, the token layout group by group, and the NaP layer's hand-over of de-normalised
latents to the decoder. Pure torch, no simulator (the NaP layer test builds the layer without a scene)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser, diffusion_forcing_loss, sample_chunk
from nap_newton.prior.tokens import TOKEN_DIM, RawFrames, tokens

K = 50  # diffusion levels of every preset


def cosine_alpha_bar(k: int, steps: int = K, s: float = 0.008) -> float:
    """Nichol & Dhariwal's alpha_bar at level k (0-based; level k is t = (k + 1) / K), written out again here."""
    f = lambda t: math.cos((t / steps + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    return f(k + 1) / f(0)


class Oracle(torch.nn.Module):
    """A 'denoiser' that knows the answer: whatever it is given, frame t's clean prediction is ``truth[:, t]``.
    It records every call's inputs."""

    def __init__(self, truth: torch.Tensor) -> None:
        super().__init__()
        self.truth, self.calls = truth, []
        self.cfg = DENOISER_PRESETS["tiny"]
        self.schedule = CausalDenoiser(self.cfg).schedule

    def after(self, x: torch.Tensor, level: torch.Tensor, ctx) -> torch.Tensor:
        """The sampler's call for frames after the context: records the whole sequence the network would see (the
        context's frames, kept as raw tokens in place of keys and values, then ``x``)."""
        if ctx.waiting is not None:
            wx, wk = ctx.waiting
            ctx.absorb([(wx[:, None], wk[:, None, :, None].float())], wx.shape[1])
        seen_x = torch.cat((ctx.kv[0][0][:, 0], x), 1) if ctx.frames else x
        seen_k = torch.cat((ctx.kv[0][1][:, 0, :, 0].long(), level), 1) if ctx.frames else level
        self.calls.append((seen_x.clone(), seen_k.clone()))
        return self.truth[:, ctx.frames : ctx.frames + x.shape[1]]


@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_ddim_with_an_oracle_denoiser_returns_its_x0_exactly(schedule):
    torch.manual_seed(0)
    h, k = 4, 8
    truth = torch.randn(3, h + k, TOKEN_DIM)
    oracle = Oracle(truth)
    history = torch.randn(3, h, TOKEN_DIM)
    noise = torch.randn(3, k, TOKEN_DIM).clamp(-1, 1)
    out = sample_chunk(oracle, history, noise, ddim_steps=5, schedule=schedule)
    # the last DDIM step goes to level -1 (alpha_bar 1): x = x0 exactly, whatever the noise
    torch.testing.assert_close(out, truth[:, h:], rtol=0, atol=1e-6)
    assert len(oracle.calls) == (5 if schedule == "full_sequence" else 5 * k)


def test_the_history_enters_at_its_stabilisation_level():
    """History tokens carry level 3 and are scaled by sqrt(alpha_bar_3) = sqrt(f(4/50) / f(0)), never updated."""
    h, k = 4, 8
    oracle = Oracle(torch.zeros(2, h + k, TOKEN_DIM))
    history = torch.full((2, h, TOKEN_DIM), 2.0)
    sample_chunk(oracle, history, torch.zeros(2, k, TOKEN_DIM), ddim_steps=5)
    scale = math.sqrt(cosine_alpha_bar(3))
    assert scale == pytest.approx(0.99069, abs=1e-5)  # cos(0.13713)^2 / cos(0.012466)^2 = 0.98146, its root
    for x, level in oracle.calls:
        assert level[:, :h].eq(3).all()
        torch.testing.assert_close(x[:, :h], torch.full((2, h, TOKEN_DIM), 2.0 * scale))
    assert [int(lv[0, h]) for _, lv in oracle.calls] == [49, 39, 29, 19, 9]  # the chunk walks the DDIM levels


def test_diffusion_forcing_draws_one_level_per_frame_independently():
    """No window shares a single level (a per-window level would make every row constant); levels cover 0..49."""
    model = CausalDenoiser(DENOISER_PRESETS["tiny"])
    _, levels, _ = diffusion_forcing_loss(model, torch.zeros(256, 16, TOKEN_DIM), torch.Generator().manual_seed(1))
    assert levels.shape == (256, 16)
    distinct = torch.tensor([len(set(row.tolist())) for row in levels])
    assert int(distinct.min()) >= 8  # 16 draws from 50 levels: E[distinct] = 13.9; one shared level gives 1
    assert int(levels.min()) == 0 and int(levels.max()) == 49
    # neighbouring frames are uncorrelated (a per-window level would give correlation 1)
    a, b = levels[:, :-1].flatten().double(), levels[:, 1:].flatten().double()
    assert abs(float(torch.corrcoef(torch.stack((a, b)))[0, 1])) < 0.05


def test_the_loss_weight_is_min_snr_5_by_value():
    """A denoiser that always predicts 0 on x0 = 1 has error 1 in every frame, so the loss is the mean of
    min(SNR_k, 5) over the drawn levels, SNR_k = alpha_bar_k / (1 - alpha_bar_k) from the cosine formula."""

    class Zero(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.cfg = DENOISER_PRESETS["tiny"]
            self.schedule = CausalDenoiser(self.cfg).schedule

        def forward(self, x, level):
            return torch.zeros_like(x)

    loss, levels, err = diffusion_forcing_loss(Zero(), torch.ones(8, 16, TOKEN_DIM), torch.Generator().manual_seed(2))
    torch.testing.assert_close(err, torch.ones(8, 16))
    by_hand = [min(cosine_alpha_bar(k) / (1 - cosine_alpha_bar(k)), 5.0) for k in levels.flatten().tolist()]
    assert float(loss) == pytest.approx(sum(by_hand) / len(by_hand), rel=1e-5)
    assert min(cosine_alpha_bar(k) / (1 - cosine_alpha_bar(k)) for k in range(8)) > 5  # low levels are clipped
    assert cosine_alpha_bar(49) / (1 - cosine_alpha_bar(49)) < 1e-3


def _frames(n: int, root_pos, yaw: float = 0.0, lin=(0.0, 0.0, 0.0), ang=(0.0, 0.0, 0.0), dof=None, dof_vel=0.0):
    quat = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]  # xyzw, a yaw about +z
    dof_pos = np.zeros((n, 69)) if dof is None else np.tile(dof, (n, 1))
    return {
        "root_pos": np.tile(root_pos, (n, 1)).astype(np.float32),
        "root_rot": np.tile(quat, (n, 1)).astype(np.float32),
        "root_lin_vel": np.tile(lin, (n, 1)).astype(np.float32),
        "root_ang_vel": np.tile(ang, (n, 1)).astype(np.float32),
        "dof_pos": dof_pos.astype(np.float32),
        "dof_vel": np.full((n, 69), dof_vel, np.float32),
    }


def test_token_layout_group_by_group_by_hand():
    """Two frames in the world: the character at (2, 3, 0.9) facing +x (identity rotation), then 1 m further along
    +x; moving at 1 m/s forward and turning at 2 rad/s; hinge 0 (the first joint's X) at 0.5 rad; every joint
    rate 0.25; z_t = t + 1. Canonical frame of the first token: origin (2, 3, 0), heading along +y (a +90 deg yaw)."""
    f = _frames(2, [2.0, 3.0, 0.9], lin=(1.0, 0.0, 0.0), ang=(0.0, 0.0, 2.0), dof=[0.5] + [0.0] * 68, dof_vel=0.25)
    f["root_pos"][1, 0] = 3.0
    t = {k: torch.from_numpy(v)[None] for k, v in f.items()}
    z = torch.tensor([[1.0] * 32, [2.0] * 32])[None]
    x = tokens(z, RawFrames(t["root_pos"], t["root_rot"], t["root_lin_vel"], t["root_ang_vel"], t["dof_pos"],
                            t["dof_vel"]))[0]  # fmt: skip
    assert x.shape == (2, 254)
    torch.testing.assert_close(x[:, :32], z[0])  # z first
    torch.testing.assert_close(x[0, 32:35], torch.tensor([0.0, 0.0, 0.9]), atol=1e-6, rtol=0)  # root position
    torch.testing.assert_close(x[1, 32:35], torch.tensor([0.0, 1.0, 0.9]), atol=1e-6, rtol=0)  # +x became +y
    # root rotation: Rz(90) = [[0, -1, 0], [1, 0, 0], [0, 0, 1]], first two columns: (0, 1, 0), (-1, 0, 0)
    torch.testing.assert_close(x[0, 35:41], torch.tensor([0.0, 1.0, 0.0, -1.0, 0.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(x[0, 41:44], torch.tensor([0.0, 1.0, 0.0]), atol=1e-6, rtol=0)  # velocity, rotated
    torch.testing.assert_close(x[0, 44:47], torch.tensor([0.0, 0.0, 2.0]), atol=1e-6, rtol=0)  # yaw rate stays
    # joint 0: Rx(0.5), columns (1, 0, 0) and (0, cos 0.5, sin 0.5); joint 1: identity
    c, s = math.cos(0.5), math.sin(0.5)
    torch.testing.assert_close(x[0, 47:53], torch.tensor([1.0, 0.0, 0.0, 0.0, c, s]), atol=1e-6, rtol=0)
    torch.testing.assert_close(x[0, 53:59], torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(x[:, 185:254], torch.full((2, 69), 0.25))  # joint rates last, as they are


def test_dataset_statistics_by_value(tmp_path):
    """Two sequences of 4 standing frames at the origin, z = 1 in one and 3 in the other: z has mean 2 and
    (population) std 1; the pelvis height is 0.9 in every token (std 0, kept at the 1e-4 floor)."""
    from nap_newton.prior.dataset import LatentDataset, save_shard

    seqs = []
    for value in (1.0, 3.0):
        f = _frames(4, [0.0, 0.0, 0.9])
        f["z"] = np.full((4, 32), value, np.float32)
        seqs.append(f)
    save_shard(tmp_path / "clean.npz", seqs, ["a", "b"], [False, False])
    stats = LatentDataset(tmp_path, window=4, stride=4).statistics()
    torch.testing.assert_close(stats.mean[:32], torch.full((32,), 2.0))
    torch.testing.assert_close(stats.std[:32], torch.full((32,), 1.0))
    assert float(stats.mean[34]) == pytest.approx(0.9) and float(stats.std[34]) == pytest.approx(1e-4)


def test_the_decoder_receives_de_normalised_latents_and_targets_are_scaled(tmp_path, monkeypatch):
    """Prior statistics mean 2, std 3 for every number; an oracle prior whose clean chunk is 0.5 everywhere:
    the executed latent is 0.5 x 3 + 2 = 3.5. A decoder that returns its latent's first number on every hinge
    makes PD targets of 3.5 pi, and 3.5 x 5 = 17.5 on the knee flexions (DoFs 4 and 16)."""
    import types

    from nap_newton.actions import nap as nap_mod
    from nap_newton.prior.tokens import TokenStats

    oracle = Oracle(torch.full((2, 12, TOKEN_DIM), 0.5))
    stats = TokenStats(torch.full((TOKEN_DIM,), 2.0), torch.full((TOKEN_DIM,), 3.0))
    seen = []

    class FirstNumber:
        cfg = types.SimpleNamespace(latent_dim=32)

        def decode(self, proprio, z):
            seen.append(z.clone())
            return z[:, :1].expand(-1, 69)

    monkeypatch.setattr(nap_mod, "load_prior", lambda path, device: (oracle, stats))
    monkeypatch.setattr(nap_mod, "load_latent_model", lambda path, device: FirstNumber())
    for name in ("prior", "latent"):
        (tmp_path / f"{name}.pt").write_bytes(b"stand-in")
    cfg = nap_mod.NapLayerCfg(prior=str(tmp_path / "prior.pt"), latent=str(tmp_path / "latent.pt"), chunk=8)
    layer = nap_mod.NapLayer(cfg, 2, "cpu")
    scene = types.SimpleNamespace(root_pos=torch.zeros(2, 3), root_rot=torch.tensor([[0.0, 0.0, 0.0, 1.0]] * 2))
    env = types.SimpleNamespace(proprioception=lambda: torch.zeros(2, 358), scene=scene)
    layer.begin_chunk(torch.zeros(2, TOKEN_DIM), env)
    targets = layer.frame_targets(3, env)
    torch.testing.assert_close(seen[-1], torch.full((2, 32), 3.5))
    want = torch.full((2, 69), 3.5 * math.pi)
    want[:, [4, 16]] = 17.5
    torch.testing.assert_close(targets, want)


def test_latent_ppo_decodes_the_prior_mean_plus_the_action_by_hand(tmp_path, monkeypatch):
    """The learned prior's mean is 0.25 in every number; the action 0.5: z = 0.75 (residual_on_prior). A decoder
    returning z's first number on every hinge gives 0.75 pi, and 3.75 on the knee flexions (DoFs 4 and 16)."""
    import types

    from nap_newton.actions import latent as latent_mod

    class Model:
        cfg = types.SimpleNamespace(latent_dim=32)

        def prior_dist(self, proprio):
            return torch.full((len(proprio), 32), 0.25), torch.zeros(len(proprio), 32)

        def decode(self, proprio, z):
            return z[:, :1].expand(-1, 69)

    monkeypatch.setattr(latent_mod, "load_latent_model", lambda path, device: Model())
    (tmp_path / "model_0.pt").write_bytes(b"stand-in")
    layer = latent_mod.LatentLayer(latent_mod.LatentLayerCfg(checkpoint=str(tmp_path / "model_0.pt")), 2, "cpu")
    scene = types.SimpleNamespace(root_pos=torch.zeros(2, 3), root_rot=torch.tensor([[0.0, 0.0, 0.0, 1.0]] * 2))
    env = types.SimpleNamespace(proprioception=lambda: torch.zeros(2, 358), scene=scene)
    layer.begin_chunk(torch.full((2, 32), 0.5), env)
    want = torch.full((2, 69), 0.75 * math.pi)
    want[:, [4, 16]] = 3.75
    torch.testing.assert_close(layer.frame_targets(0, env), want)


@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_guidance_with_an_identity_denoiser_lands_on_the_cost_minimum(schedule):
    """A denoiser that returns its input (x0 = x_k) and the cost |x - target|^2: the guided prediction is
    x0 - s 2 (x0 - target), which is the target exactly at s = 0.5, so the chunk comes out as the target on
    both schedules (autoregressively the finished frames already sit at the target and add no gradient);
    at s = 0 guidance is the plain sampler."""
    from nap_newton.prior.guidance import guided_chunk

    class Identity(Oracle):
        def after(self, x, level, ctx):
            super().after(x, level, ctx)
            return x

    torch.manual_seed(0)
    target = torch.randn(2, 3, TOKEN_DIM)
    model = Identity(torch.zeros(2, 7, TOKEN_DIM))
    history, noise = torch.randn(2, 4, TOKEN_DIM), torch.randn(2, 3, TOKEN_DIM).clamp(-1, 1)

    def cost(x):
        return (x - target[:, : x.shape[1]]).square().sum(dim=(-1, -2))

    out = guided_chunk(model, history, noise, cost, 0.5, 5, schedule)
    torch.testing.assert_close(out, target, rtol=0, atol=1e-5)
    plain = guided_chunk(model, history, noise, cost, 0.0, 5, schedule)
    torch.testing.assert_close(plain, sample_chunk(model, history, noise, 5, schedule), rtol=0, atol=0)


@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_the_cached_context_samples_what_the_whole_sequence_does(schedule):
    """The sampler computes the context's keys and values once and then only the frames being denoised; it must
    give the chunk of the plain DDIM that runs the whole sequence (context + frames) through ``forward`` at every
    step, written out here: history at level 3 scaled by sqrt(alpha_bar_3), levels 49, 39, 29, 19, 9, -1, and
    autoregressively each finished frame joining the context the same way."""
    import itertools

    torch.manual_seed(0)
    model = CausalDenoiser(DENOISER_PRESETS["small"]).eval()  # dropout on: eval() must switch it off in both
    history, noise = torch.randn(3, 4, TOKEN_DIM), torch.randn(3, 8, TOKEN_DIM).clamp(-1, 1)
    ab = [cosine_alpha_bar(k) if k >= 0 else 1.0 for k in range(-1, 50)]  # ab[k + 1]: level k

    def denoise(ctx, x):
        for cur, nxt in itertools.pairwise([49, 39, 29, 19, 9, -1]):
            levels = torch.cat((torch.full(ctx.shape[:2], 3), torch.full(x.shape[:2], cur)), 1)
            x0 = model(torch.cat((ctx, x), 1), levels)[:, ctx.shape[1] :]
            eps = (x - math.sqrt(ab[cur + 1]) * x0) / math.sqrt(1 - ab[cur + 1])
            x = math.sqrt(ab[nxt + 1]) * x0 + math.sqrt(1 - ab[nxt + 1]) * eps
        return x

    with torch.no_grad():
        ctx = history * math.sqrt(ab[4])
        if schedule == "full_sequence":
            want = denoise(ctx, noise)
        else:
            frames = []
            for j in range(8):
                frames.append(denoise(ctx, noise[:, j : j + 1]))
                ctx = torch.cat((ctx, frames[-1] * math.sqrt(ab[4])), 1)
            want = torch.cat(frames, 1)
        got = sample_chunk(model, history, noise, 5, schedule)
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_sampling_never_waits_on_the_host_so_a_cuda_graph_can_hold_it(schedule):
    """A CUDA graph (prior/graphed.py) records kernels only: an op that reads a device value back to Python
    (``.item()``, ``bool()``, a 0-d tensor used as an index: ``_local_scalar_dense``; ``nonzero``) or makes a
    tensor from host data (``torch.tensor``: ``lift_fresh``, a host-to-device copy on CUDA) cannot be captured.
    Every op the sampler dispatches is checked here on the CPU, for a history of 4 and of 0 frames."""
    from torch.utils._python_dispatch import TorchDispatchMode

    from nap_newton.prior.graphed import GraphedSampler

    host = {"_local_scalar_dense", "lift_fresh", "nonzero", "is_nonzero", "equal"}
    seen: list[str] = []

    class Watch(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            seen.append(func.overloadpacket.__name__)
            return func(*args, **(kwargs or {}))

    model = CausalDenoiser(DENOISER_PRESETS["tiny"]).eval()
    for h in (4, 0):
        history, noise = torch.randn(2, h, TOKEN_DIM), torch.randn(2, 4, TOKEN_DIM)
        with Watch():
            sample_chunk(model, history, noise, 5, schedule)
    assert "addmm" in seen and not host & set(seen), sorted(host & set(seen))
    with pytest.raises(ValueError, match="needs the prior on a CUDA device, it is on cpu"):
        GraphedSampler(model, 1, 4, 8)
