"""The diffusion prior: schedule, causal mask, determinism of DDIM, overfitting a tiny dataset, token
canonicalisation and layout."""

from __future__ import annotations

import math

import pytest
import torch

from nap_newton.prior.diffusion import (
    DENOISER_PRESETS,
    CausalDenoiser,
    CosineSchedule,
    diffusion_forcing_loss,
    sample_chunk,
)
from nap_newton.prior.tokens import TOKEN_DIM, RawFrames, canonical_states, tokens


def test_cosine_schedule_is_monotone_with_known_ends():
    """alpha_bar strictly decreases from level -1 (clean: 1) through 0..49; the cosine schedule's first level is
    cos^2(pi/2 * (1/50 + s)/(1 + s)) / cos^2(pi/2 * s/(1 + s)) = 0.99833 with s = 0.008; the 5 DDIM steps are
    the paper's levels."""
    s = CosineSchedule(50)
    ab = s.alpha_bar(torch.arange(-1, 50))
    assert ab[0] == 1.0 and bool((ab[1:] < ab[:-1]).all())
    f = lambda t: math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    assert ab[1].item() == pytest.approx(f(1 / 50) / f(0), rel=1e-6)
    assert s.ddim_levels(5) == [49, 39, 29, 19, 9, -1]


def _tiny() -> CausalDenoiser:
    torch.manual_seed(0)
    return CausalDenoiser(DENOISER_PRESETS["tiny"]).eval()


def test_a_later_frame_never_changes_an_earlier_output():
    m = _tiny()
    x, k = torch.randn(2, 10, TOKEN_DIM), torch.randint(0, 50, (2, 10))
    out = m(x, k)
    x2, k2 = x.clone(), k.clone()
    x2[:, 6:] = torch.randn(2, 4, TOKEN_DIM)
    k2[:, 6:] = 3
    out2 = m(x2, k2)
    torch.testing.assert_close(out[:, :6], out2[:, :6], rtol=0, atol=1e-6)
    assert not torch.allclose(out[:, 6:], out2[:, 6:])


@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_ddim_is_deterministic_in_the_noise(schedule):
    m = _tiny()
    hist, noise = torch.randn(3, 4, TOKEN_DIM), torch.randn(3, 8, TOKEN_DIM).clamp(-1, 1)
    a = sample_chunk(m, hist, noise, 5, schedule)
    b = sample_chunk(m, hist, noise, 5, schedule)
    assert a.shape == (3, 8, TOKEN_DIM) and torch.equal(a, b)
    c = sample_chunk(m, hist, noise + 0.1, 5, schedule)
    assert not torch.allclose(a, c)
    sample_chunk(m, hist[:, :0], noise, 5, schedule)  # no history at all (the first frames of an episode)


def test_tiny_denoiser_overfits_a_tiny_dataset():
    """Four fixed 12-frame windows: the SNR-weighted x0 error falls at least tenfold in 800 AdamW steps."""
    torch.manual_seed(0)
    m = CausalDenoiser(DENOISER_PRESETS["tiny"])
    data = torch.randn(4, 12, TOKEN_DIM) * 0.5
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(1)

    def held_error() -> float:
        m.eval()
        with torch.no_grad():
            return float(sum(diffusion_forcing_loss(m, data, torch.Generator().manual_seed(9))[0] for _ in range(4)))

    before = held_error()
    m.train()
    for _ in range(800):
        loss, _, _ = diffusion_forcing_loss(m, data, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = held_error()
    assert after < before / 10, (before, after)


def _frames(t: int = 6, seed: int = 0) -> RawFrames:
    g = torch.Generator().manual_seed(seed)
    rot = torch.randn(t, 4, generator=g)
    return RawFrames(
        root_pos=torch.randn(t, 3, generator=g),
        root_rot=rot / rot.norm(dim=-1, keepdim=True),
        root_lin_vel=torch.randn(t, 3, generator=g),
        root_ang_vel=torch.randn(t, 3, generator=g),
        dof_pos=torch.randn(t, 69, generator=g),
        dof_vel=torch.randn(t, 69, generator=g),
    )


def test_canonical_states_ignore_a_world_translation_and_yaw():
    """Moving the whole window by (3, -2, 0) m and turning it 0.7 rad about the vertical changes no number."""
    from nap_newton.geometry.rotations import quat_mul, quat_rotate, yaw_quat

    f = _frames()
    q = yaw_quat(torch.tensor(0.7)).expand(6, 4)
    moved = RawFrames(
        root_pos=quat_rotate(q, f.root_pos) + torch.tensor([3.0, -2.0, 0.0]),
        root_rot=quat_mul(q, f.root_rot),
        root_lin_vel=quat_rotate(q, f.root_lin_vel),
        root_ang_vel=quat_rotate(q, f.root_ang_vel),
        dof_pos=f.dof_pos,
        dof_vel=f.dof_vel,
    )
    torch.testing.assert_close(canonical_states(moved), canonical_states(f), atol=1e-5, rtol=0)
    s = canonical_states(f)
    assert s[0, 0:2].abs().max() < 1e-6 and s[0, 2] == pytest.approx(f.root_pos[0, 2].item())  # origin below root


def test_token_layout_round_trips_to_the_state():
    """The token's state part is the compact state: root height, 6-D root rotation, velocities, 6-D joint
    rotations and hinge rates read back to the frame's own numbers (first frame: canonical yaw)."""
    from nap_newton.geometry.rotations import quat_to_matrix

    f = _frames(t=3, seed=2)
    z = torch.randn(3, 32)
    x = tokens(z, f)
    assert x.shape == (3, TOKEN_DIM)
    torch.testing.assert_close(x[:, :32], z)
    torch.testing.assert_close(x[:, 185:], f.dof_vel)
    m = quat_to_matrix(f.root_rot[1:2])[0]  # frames after the first: relative yaw, same tilt
    r6 = x[1, 35:41]
    assert r6[2].item() == pytest.approx(m[2, 0].item(), abs=1e-5) and r6[5].item() == pytest.approx(
        m[2, 1].item(), abs=1e-5
    )  # z components of the first two columns do not change under a yaw


def test_collect_holds_the_latent_models_training_subset(prior_setup, tmp_path, capsys):
    """The dataset comes from the clips the latent model trained on: the distillation config's ``task.categories``.
    The synthetic library's two clips have no description (category "other"): a walk subset leaves none, and
    the command says so; the recorded summary names the subset it collected."""
    import json

    from nap_newton.cli.collect_latent_dataset import main as collect_main

    walk = tmp_path / "walk.yaml"
    walk.write_text(f"base: {prior_setup['data'].parent / 'collect.yaml'}\ntask:\n  categories: [walk]\n")
    latent = ["--latent", str(prior_setup["latent"]), "--out", str(tmp_path / "d")]
    assert collect_main([*latent, "--config", str(walk)]) == 2
    assert "no clip in the categories ['walk']" in capsys.readouterr().err
    other = tmp_path / "other.yaml"
    other.write_text(f"base: {prior_setup['data'].parent / 'collect.yaml'}\ntask:\n  categories: [other]\n")
    assert collect_main([*latent, "--config", str(other), "--passes", "clean"]) == 0
    summary = json.loads((tmp_path / "d/summary.json").read_text())
    assert summary["categories"] == ["other"] and summary["passes"]["clean"]["kept"] == 2


def test_collect_repeats_play_each_clip_on_several_worlds_with_their_own_noise(prior_setup, tmp_path):
    """``--repeats 3``: 2 clips on 6 worlds. The clean pass's three copies of a clip are one run (kept once: 2
    sequences of 88 frames, as without repeats); the perturbed pass keeps all 6 (termination relaxed), each copy
    of a clip from its own perturbed start, under its clip's name (they share its validation split)."""
    import json

    import numpy as np

    from nap_newton.cli.collect_latent_dataset import main as collect_main

    out = tmp_path / "d"
    relaxed = str(prior_setup["data"].parent / "collect.yaml")
    args = ["--latent", str(prior_setup["latent"]), "--out", str(out), "--config", relaxed,
            "--passes", "clean,perturbed", "--repeats", "3"]  # fmt: skip
    assert collect_main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["repeats"] == 3
    clean, pert = summary["passes"]["clean"], summary["passes"]["perturbed"]
    assert (clean["played"], clean["kept"], clean["frames"]) == (2, 2, 2 * 88)
    assert (pert["played"], pert["kept"], pert["frames"]) == (6, 6, 6 * 88)
    shard = np.load(out / "perturbed.npz")
    names, val = [str(n) for n in shard["seq_clip"]], shard["seq_val"]
    assert len(set(names)) == 2 and sorted(names) == sorted(list(set(names)) * 3)
    assert all(val[i] == val[names.index(n)] for i, n in enumerate(names))
    firsts = shard["dof_pos"][shard["seq_start"]]
    assert len({np.round(f, 4).tobytes() for f in firsts}) == 6  # six different starts


def test_collect_judges_failure_as_the_evaluation_does(prior_setup, latent_setup, tmp_path, monkeypatch):
    """The distillation config ends episodes past 0.25 m (track.yaml) to label recoveries early; the dataset keeps
    what the tracking evaluation calls a success, so the collection's env fails a run past PHC's 0.5 m unless
    told otherwise (a config more forgiving than 0.5 m, as the tests' relaxed one, keeps its own)."""
    import nap_newton.data.collect as collect_mod
    from nap_newton.cli.collect_latent_dataset import main as collect_main

    seen = []

    def judged(env, model, clips, out, cfg, summary, progress=True):
        seen.append((env.frame_env.task.cfg.max_error, summary["fail_error_m"]))
        return {"passes": {}, "wall_s": 0.0}

    monkeypatch.setattr(collect_mod, "collect", judged)
    base = ["--latent", str(prior_setup["latent"]), "--out", str(tmp_path / "d"), "--passes", "clean"]
    relaxed = str(prior_setup["data"].parent / "collect.yaml")
    assert collect_main([*base, "--config", str(latent_setup["distill"])]) == 0
    assert collect_main([*base, "--config", str(latent_setup["distill"]), "--fail-error", "0.3"]) == 0
    assert collect_main([*base, "--config", relaxed]) == 0
    assert seen == [(0.5, 0.5), (0.3, 0.3), (10.0, 10.0)]


def test_collect_then_train_and_resume(prior_setup, tmp_path):
    """The whole CPU path (conftest's prior_setup): a distilled latent model tracked both clips of the synthetic
    library (termination relaxed so that its clumsy tracking keeps whole sequences), the dataset was written
    with its summary, a tiny prior trained 4 steps; here it resumes for 2 more, its checkpoint carrying config
    and token statistics."""
    import json
    import shutil

    from nap_newton.cli.train_prior import main as prior_main
    from nap_newton.prior.dataset import LatentDataset

    data = prior_setup["data"]
    summary = json.loads((data / "summary.json").read_text())
    assert [p["kept"] for p in summary["passes"].values()] == [2, 2]
    # 90 frames a clip: 89 steps, the last of which ends the clip (a time-out) and is left out
    assert summary["passes"]["clean"]["frames"] == 2 * 88
    ds = LatentDataset(data, window=16, stride=8)
    assert ds.num_frames == 4 * 88 and ds.sequences == 4
    out = tmp_path / "prior"
    shutil.copytree(prior_setup["prior"], out)
    assert prior_main(["--data", str(data), "--config", str(prior_setup["prior_cfg"]), "--steps", "2",
                       "--resume", str(out)]) == 0  # fmt: skip
    saved = torch.load(out / "model_6.pt", weights_only=False)
    assert saved["step"] == 6 and saved["model_cfg"]["width"] == 32 and saved["stats"]["mean"].shape == (TOKEN_DIM,)
    assert saved["data"]["train_windows"] + saved["data"]["val_windows"] > 0


def test_prior_training_stops_at_its_deadline_between_saves(prior_setup, tmp_path, capsys):
    """A device command's deadline holds even when no save falls inside it: with saves every 1000 steps and a
    limit shorter than one step, training stops after its first step with that step saved (before, it ran on
    to the first save, past the command's limit, and a stopped command brought back no checkpoint)."""
    from nap_newton.cli.train_prior import main as prior_main

    cfg = tmp_path / "prior.yaml"
    cfg.write_text(f"base: {prior_setup['prior_cfg']}\nsave_every: 1000\n")
    out = tmp_path / "run"
    rc = prior_main(["--data", str(prior_setup["data"]), "--config", str(cfg), "--steps", "50",
                     "--max-minutes", "0.000001", "--run-dir", str(out)])  # fmt: skip
    assert rc == 0
    assert sorted(p.name for p in out.glob("model_*.pt")) == ["model_1.pt"]
    assert "stopping at step 1 " in capsys.readouterr().out


def _nap_env(prior_setup, **action):
    from nap_newton.compose import load_train_cfg, make_env

    cfg, tcfg = load_train_cfg("stand")
    cfg.num_envs = 3
    cfg.action = {"name": "nap", "prior": str(prior_setup["prior"]), "latent": str(prior_setup["latent"]),
                  "chunk": 4, **action}  # fmt: skip
    tcfg.push_velocity = 0.0
    return make_env("stand", cfg, tcfg, "cpu")


def test_nap_layer_decodes_the_priors_latents_and_keeps_a_history(prior_setup):
    """First chunk: no real frame yet, so the prior denoises the policy's noise after a history of h mean tokens
    (zero once z-scored: the paper's buffer initialised from the dataset's statistics), and the first action
    matters. Four frames later the history holds 4 real frames, and the same noise from the same state gives the
    same chunk."""
    from nap_newton.prior.diffusion import sample_chunk

    env = _nap_env(prior_setup)
    layer, fe = env.layer, env.frame_env
    assert env.num_actions == TOKEN_DIM and env.chunk == 4
    w = torch.rand(3, TOKEN_DIM) * 2 - 1
    layer.begin_chunk(w, fe)
    zero_history = torch.zeros(3, 4, TOKEN_DIM)  # h = 4 mean tokens, normalised
    x = sample_chunk(layer.prior, zero_history, w[:, None].expand(-1, 4, -1), 5, layer.cfg.schedule)
    torch.testing.assert_close(layer.latents, x[..., :32] * layer.stats.std[:32] + layer.stats.mean[:32])
    opening = layer.latents.clone()
    layer.begin_chunk(-w, fe)
    assert not torch.allclose(layer.latents, opening)  # the first action has an effect
    layer.begin_chunk(w, fe)
    assert torch.isfinite(layer.frame_targets(0, fe)).all()  # the targets by hand: test_prior_math.py
    env.step(w)
    assert layer.count.tolist() == [4, 4, 4]
    layer.begin_chunk(w, fe)
    first = layer.latents.clone()
    layer.begin_chunk(w, fe)
    torch.testing.assert_close(layer.latents, first, rtol=0, atol=0)
    assert not torch.allclose(first, opening)  # real history now, not the mean tokens
    layer.begin_chunk(w * 0.5, fe)
    assert not torch.allclose(layer.latents, first)
    env.frame_env.reset(torch.tensor([1]))
    layer.reset(torch.tensor([1]), fe)
    assert layer.count.tolist() == [4, 0, 4]


@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_worlds_with_different_histories_share_one_sampler_call(prior_setup, monkeypatch, schedule):
    """A chunk samples every world in one call, whatever its number of real history frames (4, 0 just reset, 2):
    each world's latents are those of the prior run on that world alone, with its own history (h - L mean
    tokens, zero, then its L real frames canonical to the first of them). After a reset, splitting the worlds by
    history length would cost one more call of the whole DDIM chain, most of a NaP rollout's time on a GPU."""
    from nap_newton.actions import nap as nap_module
    from nap_newton.prior.diffusion import sample_chunk
    from nap_newton.prior.tokens import record_tokens

    env = _nap_env(prior_setup, schedule=schedule)
    layer, fe = env.layer, env.frame_env
    env.step(torch.rand(3, TOKEN_DIM) * 2 - 1)  # 4 real frames each
    fe.reset(torch.tensor([1]))
    layer.reset(torch.tensor([1]), fe)
    layer.count[2] = 2
    calls = []
    monkeypatch.setattr(nap_module, "sample_chunk", lambda *a: calls.append(len(a[1])) or sample_chunk(*a))
    w = torch.rand(3, TOKEN_DIM) * 2 - 1
    layer.begin_chunk(w, fe)
    assert calls == [3]
    for i, real in enumerate([4, 0, 2]):
        history = torch.zeros(1, 4, TOKEN_DIM)
        if real:
            past = {key: v[i : i + 1, 4 - real :] for key, v in layer.hist.items()}
            history[:, 4 - real :] = layer.stats.normalise(record_tokens(past))
        x = sample_chunk(layer.prior, history, w[i : i + 1, None].expand(-1, 4, -1), 5, schedule)
        z = layer.stats.denormalise(x)[..., :32]
        torch.testing.assert_close(layer.latents[i : i + 1], z, rtol=1e-4, atol=1e-5)
    # the anchors (guidance maps the forecast back to the world with them): the first real frame's root (slot 0 of
    # 4 real, slot 2 of 2), and the live root for the reset world, which has none
    pos, rot = layer.history_tokens(fe)[1]
    want = torch.stack((layer.hist["root_pos"][0, 0], fe.scene.root_pos[1], layer.hist["root_pos"][2, 2]))
    torch.testing.assert_close(pos, want, rtol=0, atol=0)
    torch.testing.assert_close(rot[1], fe.scene.root_rot[1], rtol=0, atol=0)


def test_nap_latent_only_noise_has_32_numbers(prior_setup):
    env = _nap_env(prior_setup, noise="latent_only", schedule="autoregressive")
    assert env.num_actions == 32
    out = env.step(torch.zeros(3, 32))
    out = env.step(torch.ones(3, 32) * 3.0)  # clamped to +-1 like every action
    assert torch.isfinite(out.reward).all()
    noise = env.layer.noise_of(torch.tensor([[3.0] * 16 + [-0.5] * 16] * 3))
    assert noise.shape == (3, 4, TOKEN_DIM)  # the latent part is the action, clamped; the state part zero
    torch.testing.assert_close(noise[..., :32], torch.tensor([1.0] * 16 + [-0.5] * 16).expand(3, 4, 32))
    assert noise[..., 32:].abs().max() == 0


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated")
@pytest.mark.parametrize("schedule", ["full_sequence", "autoregressive"])
def test_exported_sampler_matches_the_eager_one(tmp_path, schedule):
    """TorchScript export of the chunk sampler, loaded back: the same history and noise give the eager model's
    chunk, at the traced batch size and another."""
    import warnings

    from nap_newton.prior.export import export_sampler

    m = _tiny()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's note on the frame-count check (fixed shapes are intended)
        path = export_sampler(m, tmp_path / "sampler.pt", history=4, chunk=4, schedule=schedule)
    loaded = torch.jit.load(str(path))
    for b in (1, 5):
        hist, noise = torch.randn(b, 4, TOKEN_DIM), torch.randn(b, 4, TOKEN_DIM).clamp(-1, 1)
        torch.testing.assert_close(loaded(hist, noise), sample_chunk(m, hist, noise, 5, schedule), rtol=0, atol=1e-5)


def test_prediction_meter_compares_in_the_priors_own_frame():
    """By hand: the context's first frame has the pelvis at (2, 3, 0.9) facing +x, so the chunk's canonical frame
    has its origin at (2, 3, 0) and turns +x into +y. The simulator then puts the pelvis 1 m further along +x and
    0.1 m up, i.e. at (0, 1, 1.0) canonical; a forecast of (0, 1.1, 1.0) is 0.1 m off in one of three numbers:
    root-position error 0.1 / 3. A world whose history is not yet full, and one that died in the chunk, are left
    out. (The meter is driven through its observer, as env.step drives it.)"""
    import types

    from nap_newton.eval.prior import PredictionMeter

    n, h, k = 3, 4, 2
    ident = torch.tensor([0.0, 0.0, 0.0, 1.0])
    hist = {"root_pos": torch.tensor([2.0, 3.0, 0.9]).expand(n, h, 3).clone(), "root_rot": ident.expand(n, h, 4)}
    predicted = torch.zeros(n, k, 222)
    layer = types.SimpleNamespace(cfg=types.SimpleNamespace(history=h), hist=hist, count=torch.tensor([4, 4, 2]),
                                  predicted_states=lambda: predicted)  # fmt: skip
    env = types.SimpleNamespace(layer=layer, frame_observers=[])
    meter = PredictionMeter(env)
    meter.begin()
    scene = types.SimpleNamespace(root_pos=torch.tensor([3.0, 3.0, 1.0]).expand(n, 3), root_rot=ident.expand(n, 4),
                                  root_lin_vel=torch.zeros(n, 3), root_ang_vel=torch.zeros(n, 3),
                                  dof_pos=torch.zeros(n, 69), dof_vel=torch.zeros(n, 69))  # fmt: skip
    frame_env = types.SimpleNamespace(scene=scene)
    alive = [torch.tensor([True, True, True]), torch.tensor([True, False, True])]  # world 1 dies in frame 2
    for a in alive:
        for observe in env.frame_observers:
            observe(frame_env, a)
    predicted[:, :, 0:3] = torch.tensor([0.0, 1.1, 1.0])  # the pelvis: 0.1 m off in canonical y
    predicted[:, :, 3:9] = torch.tensor([0.0, 1.0, 0.0, -1.0, 0.0, 0.0])  # Rz(90): facing canonical +y, right
    predicted[:, :, 15:153] = torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]).repeat(23)  # joints at rest, right
    meter.end()
    assert meter.count == 1  # world 0 alone: world 1 died inside the chunk, world 2 had 2 real frames of 4
    errors = meter.summary()
    assert errors["root_pos"] == pytest.approx(0.1 / 3, abs=1e-6)
    assert errors["root_rot6d"] == pytest.approx(0.0, abs=1e-6) and errors["joint_rot6d"] == pytest.approx(0.0)


def test_eval_prior_writes_all_three_parts(prior_setup, tmp_path):
    import json

    from nap_newton.cli.eval_prior import main as eval_main

    out = tmp_path / "prior_eval.json"
    rc = eval_main([str(prior_setup["prior"]), "--latent", str(prior_setup["latent"]), "--episodes", "3",
                    "--num-envs", "3", "--seconds", "1", "--chunk", "4", "--batches", "1,2", "--windows", "4",
                    "--out", str(out), "--record", str(tmp_path / "roll.npz")])  # fmt: skip
    assert rc == 0
    r = json.loads(out.read_text())
    assert len(r["x0_error"]["all"]) == 50 and set(r["x0_error"]) >= {"latent", "root_pos", "joint_vel"}
    assert r["closed_loop"]["episodes"] == 3 and 0.0 <= r["closed_loop"]["stay_up_fraction"] <= 1.0
    assert [row["batch"] for row in r["speed"]["rows"]] == [1, 2]
    assert (tmp_path / "roll.npz").is_file()


def test_guidance_moves_the_chunk_toward_a_lower_cost(prior_setup):
    """Cost-guided DDIM with scale 0 is the plain full-sequence sampler; with a positive scale the clean chunk
    ends closer to a target (here: the normalised root-position features at +1)."""
    from nap_newton.paths import latest_checkpoint
    from nap_newton.prior.guidance import guided_chunk
    from nap_newton.prior.load import load_prior

    model, _ = load_prior(latest_checkpoint(prior_setup["prior"]))
    g = torch.Generator().manual_seed(0)
    hist = torch.randn(6, 4, TOKEN_DIM, generator=g)
    noise = torch.randn(6, 4, TOKEN_DIM, generator=g).clamp(-1, 1)

    def cost(x):
        return (x[..., 32:35] - 1.0).square().sum((-1, -2))

    plain = guided_chunk(model, hist, noise, cost, 0.0)
    torch.testing.assert_close(plain, sample_chunk(model, hist, noise, 5, "full_sequence"), rtol=0, atol=1e-6)
    guided = guided_chunk(model, hist, noise, cost, 0.05)
    assert bool((cost(guided) < cost(plain)).all()), (cost(guided), cost(plain))


def test_guidance_baseline_evaluates_with_the_zero_policy(prior_setup, tmp_path):
    """The guidance baseline needs no training: play.py runs it with ``--policy zero`` (an empty action)."""
    import json

    from nap_newton.cli.play import main as play_main
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    cfg = tmp_path / "g.yaml"
    cfg.write_text(f"base: {root / 'guidance_velocity.yaml'}\naction:\n  prior: {prior_setup['prior']}\n"
                   f"  latent: {prior_setup['latent']}\n  chunk: 4\n  candidates: 2\n")  # fmt: skip
    out = tmp_path / "e.json"
    assert play_main(["--task", "velocity", "--config", str(cfg), "--policy", "zero", "--episodes", "2",
                      "--num-envs", "2", "--out", str(out)]) == 0  # fmt: skip
    r = json.loads(out.read_text())
    assert r["episodes"] == 2 and "velocity_error" in r["metrics"]


def test_pose_from_the_compact_state_matches_the_humanoid_fk():
    """Body positions rebuilt from a compact state's 6-D rotations (what guidance differentiates through) equal
    humanoid_fk's for the same random pose, to float precision."""
    from nap_newton.geometry.kinematics import forward_kinematics_matrices
    from nap_newton.geometry.rotations import matrix_from_6d, quat_to_6d, quat_to_matrix
    from nap_newton.humanoid import spec
    from nap_newton.humanoid.features import humanoid_fk, local_rotations

    g = torch.Generator().manual_seed(3)
    dof = (torch.rand(5, 69, generator=g, dtype=torch.float64) * 2 - 1) * 1.5
    root = torch.randn(5, 3, generator=g, dtype=torch.float64)
    q = torch.randn(5, 4, generator=g, dtype=torch.float64)
    q = q / q.norm(dim=-1, keepdim=True)
    pos, _ = humanoid_fk(root, q, dof)
    local = matrix_from_6d(quat_to_6d(local_rotations(dof)))
    offsets = torch.as_tensor(spec.OFFSETS, dtype=torch.float64)
    again = forward_kinematics_matrices(spec.PARENTS, offsets, root, matrix_from_6d(quat_to_6d(q)), local)
    torch.testing.assert_close(again, pos, rtol=0, atol=1e-9)
    torch.testing.assert_close(quat_to_matrix(q), matrix_from_6d(quat_to_6d(q)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("task", ["goal", "reach"])
def test_guidance_layer_lowers_the_task_cost_of_its_forecast(prior_setup, task):
    """The guidance baseline on far goal (pelvis) and hand reaching (the hand, through FK from the forecast's
    6-D rotations): from the same history and noise, a positive scale forecasts a motion the task scores lower
    than the unguided prior's; the layer takes no policy action."""
    from nap_newton.compose import load_train_cfg, make_env
    from nap_newton.envs.base import PredictedMotion

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    costs = []
    for scale in (0.0, 0.2):
        cfg, tcfg = load_train_cfg(task, root / f"guidance_{task}.yaml")
        cfg.num_envs = 3
        cfg.action.update(prior=str(prior_setup["prior"]), latent=str(prior_setup["latent"]), chunk=4, scale=scale)
        torch.manual_seed(0)
        env = make_env(task, cfg, tcfg, "cpu")
        assert env.num_actions == 0
        env.step(torch.zeros(3, 0))  # fills the history
        layer = env.layer
        layer.begin_chunk(torch.zeros(3, 0), env.frame_env)
        motion = layer.world_motion(layer.stats.normalise(layer.predicted), layer.history_tokens(env.frame_env)[1])
        assert isinstance(motion, PredictedMotion) and motion.body_pos.shape == (3, 4, 24, 3)
        costs.append(env.task.guidance_cost(torch.arange(3), motion))
    assert bool((costs[1] < costs[0]).all()), costs


def test_guidance_in_blocks_of_worlds_forecasts_what_one_batch_does(prior_setup):
    """1000 worlds x 20 candidates do not fit one backward pass: ``max_rows`` guides whole worlds a block at a
    time, and the forecasts (the cheapest candidate per world) are those of one batch."""
    from nap_newton.compose import load_train_cfg, make_env

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    forecasts = []
    for max_rows in (4096, 3):  # 3 rows: one world (2 candidates) a block, the last block a single world
        cfg, tcfg = load_train_cfg("goal", root / "guidance_goal.yaml")
        cfg.num_envs = 3
        cfg.action.update(prior=str(prior_setup["prior"]), latent=str(prior_setup["latent"]), chunk=4, scale=0.2,
                          candidates=2, max_rows=max_rows)  # fmt: skip
        torch.manual_seed(0)
        env = make_env("goal", cfg, tcfg, "cpu")
        env.step(torch.zeros(3, 0))
        env.layer.begin_chunk(torch.zeros(3, 0), env.frame_env)
        forecasts.append(env.layer.predicted.clone())
    torch.testing.assert_close(forecasts[1], forecasts[0], rtol=1e-4, atol=1e-5)
