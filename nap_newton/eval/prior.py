"""Evaluation of the diffusion prior (scripts/eval_prior.py): what it predicts, what it does in closed loop, and
how fast it is. The closed-loop parts run the prior through the NaP layer (``actions/nap.py``) on flat ground,
with Gaussian noise (clamped to +-1, as in training) in place of a policy.
"""

from __future__ import annotations

import functools

import torch

from nap_newton.envs.base import FrameEnv
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.humanoid.features import canonical_frame, compact_state
from nap_newton.prior.dataset import LatentDataset
from nap_newton.prior.diffusion import CausalDenoiser, sample_chunk
from nap_newton.prior.tokens import GROUPS, STATE, TOKEN_DIM, TokenStats, state_record
from nap_newton.timing import median_ms


@torch.no_grad()
def x0_errors(
    model: CausalDenoiser, stats: TokenStats, data: LatentDataset, windows: int = 256, seed: int = 0
) -> dict[str, list[float]]:
    """Validation x0 error at every noise level, per feature group: each of up to ``windows`` validation
    windows is noised to level k on every frame (clamped noise, as in training) and denoised in one call; the
    error is the mean squared error of the normalised prediction. Returns group -> [error at level 0..K-1]."""
    starts = data.val.starts if len(data.val.starts) else data.train.starts
    g = torch.Generator(device="cpu").manual_seed(seed)
    pick = starts[torch.randperm(len(starts), generator=g)[:windows].to(starts.device)]
    x0 = stats.normalise(data.raw(pick))
    out: dict[str, list[float]] = {name: [] for name in ("all", *GROUPS)}
    for level in range(model.cfg.steps):
        k = torch.full(x0.shape[:2], level, dtype=torch.long, device=x0.device)
        eps = torch.randn(x0.shape, generator=g).to(x0.device).clamp(-1.0, 1.0)
        ab = model.schedule.alpha_bar(k)[..., None]
        err = (model(ab.sqrt() * x0 + (1 - ab).sqrt() * eps, k) - x0) ** 2
        out["all"].append(float(err.mean()))
        for name, sl in GROUPS.items():
            out[name].append(float(err[..., sl].mean()))
    return out


class PredictionMeter:
    """The prior's predicted states for each chunk against the states the simulator then produced, both in the
    canonical frame of the chunk's first context frame. Only worlds whose chunk came from the prior (enough
    history) and that lived through the whole chunk count. Errors are in physical units (de-normalised)."""

    def __init__(self, env: ChunkedEnv) -> None:
        self.env, self.layer = env, env.layer
        self.frames: list[torch.Tensor] = []
        self.sums: dict[str, float] = {}
        self.count = 0
        env.frame_observers.append(self._observe)

    def close(self) -> None:
        self.env.frame_observers.remove(self._observe)

    def begin(self) -> None:
        """Call before ``env.step``: remembers each world's canonical frame and whether the prior will act."""
        layer = self.layer
        h = layer.cfg.history
        have = layer.count.clamp(max=h)
        first = (h - have).clamp(max=h - 1)
        idx = torch.arange(len(have), device=have.device)
        self.origin, self.to_canon = canonical_frame(
            layer.hist["root_pos"][idx, first], layer.hist["root_rot"][idx, first]
        )
        self.from_prior = have >= h  # a full real history: the forecast's frame is a real one
        self.frames = []

    def _observe(self, fe: FrameEnv, alive: torch.Tensor) -> None:
        state = compact_state(*state_record(fe.scene).values(), self.origin, self.to_canon)
        self.frames.append(torch.where(alive[:, None], state, float("nan")))

    def end(self) -> None:
        """Call after ``env.step`` (or before the next ``begin``): compare the chunk's predicted and simulated
        states. A world that ended inside the chunk has NaN frames after its end and is left out; one that ended
        on the chunk's last frame was observed before its reset and counts."""
        pred = self.layer.predicted_states()
        if pred is None or len(self.frames) < pred.shape[1]:
            return
        sim = torch.stack(self.frames[: pred.shape[1]], dim=1)
        self.frames = []
        use = self.from_prior & torch.isfinite(sim).flatten(1).all(1)
        if not bool(use.any()):
            return
        diff = (pred[use] - sim[use]).abs()
        n = int(use.sum())
        for name, sl in GROUPS.items():
            if name == "latent":
                continue
            part = slice(sl.start - STATE.start, sl.stop - STATE.start)
            self.sums[name] = self.sums.get(name, 0.0) + float(diff[..., part].mean()) * n
        self.count += n

    def summary(self) -> dict[str, float]:
        """Mean absolute error per state group (m, m/s, rad/s; 6-D rotation components are unitless)."""
        return {k: v / self.count for k, v in self.sums.items()} if self.count else {}


def gaussian_noise_policy(env: ChunkedEnv, seed: int = 0):
    """N(0, I) clamped to +-1 per chunk: the prior's own sampling, what NaP's policy replaces."""
    gen = torch.Generator(device=env.device).manual_seed(seed)

    def policy(obs):
        return torch.randn(env.num_envs, env.num_actions, generator=gen, device=env.device).clamp(-1.0, 1.0)

    return policy


@torch.no_grad()
def chunk_latency_ms(
    model: CausalDenoiser,
    batch: int,
    chunk: int,
    history: int,
    ddim_steps: int,
    schedule: str,
    repeats: int = 20,
    cuda_graph: bool = False,
) -> float:
    """Median wall time (ms) of one chunk (DDIM from noise, given ``history`` frames) at ``batch`` worlds, after
    a warm-up; CUDA is synchronised around each call. ``cuda_graph``: the chunk replayed as one recorded CUDA
    graph (prior/graphed.py), inputs copied in and the output out as a caller would."""
    from nap_newton.prior.graphed import GraphedSampler

    dev = next(model.parameters()).device
    hist = torch.randn(batch, history, TOKEN_DIM, device=dev)
    noise = torch.randn(batch, chunk, TOKEN_DIM, device=dev).clamp(-1, 1)
    if cuda_graph:
        run = functools.partial(GraphedSampler(model, batch, history, chunk, ddim_steps, schedule), hist, noise)
    else:
        run = functools.partial(sample_chunk, model, hist, noise, ddim_steps, schedule)
    return median_ms(run, dev, repeats, warmup=3)


def x0_part(model: CausalDenoiser, stats: TokenStats, data: LatentDataset, windows: int, seed: int) -> dict:
    """(a) the x0 error at every noise level on validation windows, printed by bands of 10 levels."""
    err = x0_errors(model, stats, data, windows, seed)
    bands = {lo: sum(err["all"][lo : lo + 10]) / len(err["all"][lo : lo + 10]) for lo in range(0, len(err["all"]), 10)}
    print("(a) x0 error (normalised MSE) by noise level: "
          + ", ".join(f"{lo}-{lo + 9}: {v:.4f}" for lo, v in bands.items()), flush=True)  # fmt: skip
    return {"levels": list(range(model.cfg.steps)), "split": "validation", **err}


def closed_loop_part(env: ChunkedEnv, episodes: int, seconds: float, schedule: str, seed: int,
                     record: str | None = None, label: str = "prior") -> dict:  # fmt: skip
    """(b) episodes of ``seconds`` from standing starts with Gaussian noise as the "policy": how often the
    character stays up, its jerk, and how far the simulated states drift from the prior's predicted ones."""
    import json

    from nap_newton.eval.episodes import run_episodes

    recorder = None
    if record:
        from nap_newton.render.record import TrajectoryRecorder

        recorder = TrajectoryRecorder(env.frame_env, world=0, max_frames=round(seconds * 30))
    meter = PredictionMeter(env)
    noise = gaussian_noise_policy(env, seed)

    def policy(obs):  # run_episodes calls it before each step: compare the last chunk, then start one
        meter.end()
        meter.begin()
        return noise(obs)

    try:
        stats = run_episodes(env, policy, episodes)
    finally:
        meter.close()
    print(f"(b) stay up {seconds:g} s: {stats['success_rate']:.3f} of {stats['episodes']} episodes, jerk "
          f"{stats['jerk']:.1f}, prediction error {json.dumps(meter.summary())}", flush=True)  # fmt: skip
    if recorder is not None:
        recorder.trajectory(label=f"{label}, random noise").save(record)
    return {
        "episodes": stats["episodes"],
        "seconds": seconds,
        "schedule": schedule,
        "stay_up_fraction": stats["success_rate"],
        "mean_length_s": stats["mean_length_s"],
        "jerk": stats["jerk"],
        "prediction_error": meter.summary(),
        "num_envs": env.num_envs,
        "wall_s": stats["wall_s"],
    }


def speed_part(model: CausalDenoiser, make_env, batches: list[int], chunk: int, ddim_steps: int, schedule: str,
               seed: int) -> list[dict]:  # fmt: skip
    """(c) per batch size: the chunk latency of both sampling schedules, and the whole loop's frames per second
    (``make_env(batch)``: the NaP layer over this prior, Gaussian noise as the policy)."""
    from nap_newton.eval.episodes import loop_frames_per_s

    rows = []
    on_cuda = next(model.parameters()).is_cuda
    for batch in batches:
        row: dict = {"batch": batch}
        for sched in ("full_sequence", "autoregressive"):
            row[f"chunk_ms_{sched}"] = chunk_latency_ms(model, batch, chunk, 4, ddim_steps, sched)
            if on_cuda:  # at batch 1 a chunk is launch-bound: one graph launch instead
                try:
                    row[f"chunk_ms_{sched}_cuda_graph"] = chunk_latency_ms(model, batch, chunk, 4, ddim_steps, sched,
                                                                           cuda_graph=True)  # fmt: skip
                except RuntimeError as e:  # a recording that fails costs its row, not the evaluation: said in the JSON
                    row[f"chunk_ms_{sched}_cuda_graph_error"] = str(e).splitlines()[0]
                    print(f"(c) batch {batch}: the {sched} chunk as a CUDA graph failed: {e}", flush=True)
        env = make_env(batch)
        row["loop_frames_per_s"] = loop_frames_per_s(env, gaussian_noise_policy(env, seed))
        rows.append(row)
        graphs = "".join(f", {row[f'chunk_ms_{s}_cuda_graph']:.2f} ms {s} as a CUDA graph"
                         for s in ("full_sequence", "autoregressive") if f"chunk_ms_{s}_cuda_graph" in row)  # fmt: skip
        print(f"(c) batch {batch}: chunk {row['chunk_ms_full_sequence']:.2f} ms full sequence, "
              f"{row['chunk_ms_autoregressive']:.2f} ms autoregressive{graphs}; loop "
              f"{row['loop_frames_per_s']:,.0f} frames/s ({schedule})", flush=True)  # fmt: skip
    return rows
