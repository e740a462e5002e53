"""Time the decision path of each method, without physics: per-decision latency (median ms) and the
frames per second the decision path alone can produce, at batch 1 and a large batch, for NaP (k = 8 and 4, both
sampling schedules; on a GPU also with the sampler replayed as one CUDA graph), test-time guidance (its
candidates and DDIM steps, cost gradients through the denoiser), latent PPO and raw PPO, with the paper-size
prior (12 x 768, 67 M parameters) and the small one. Weights are random, of the right shapes (timing does not
depend on them); --controller times a trained controller exported from the committed chain as well.
With --loop, each method also plays Newton humanoids (one by default; --loop-batches) deciding from the live
observations, physics every frame (frames/s summed over the worlds); with --onnx, NaP exported to ONNX runs under
onnxruntime (decision path and standalone player). --methods re-measures a few rows, keeping the others.
Results merge into docs/results/inference.json and the table in docs/benchmarks.md; every row names its device
and thread count.

  python scripts/bench_inference.py --batches 1 --loop --onnx   # CPU: batch 1, whole loops, onnxruntime
  python scripts/bench_inference.py --device cuda:0 --loop --loop-batches 1,4096   # GPU: batches 1 and 4096
  python scripts/bench_inference.py --controller exported/goal   # a trained controller (export_controller.py)
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from nap_newton.cli.args import counts, device_arg, positive_int, world_counts
from nap_newton.cli.errors import command
from nap_newton.paths import REPO_ROOT
from nap_newton.timing import median_ms, sync

POLICY_HIDDEN = [2048, 1024, 512]  # the paper's NaP / PPO actor (rsl_configs/nap_base.yaml)
PROPRIO, TASK_OBS = 358, 3  # proprioception and the far-goal observation: the goal in the heading frame


def plain_mlp(dims: list[int], layer_norm: bool):
    import torch

    layers: list[torch.nn.Module] = []
    for a, b in itertools.pairwise(dims[:-1]):
        layers += [torch.nn.Linear(a, b), *([torch.nn.LayerNorm(b)] if layer_norm else []), torch.nn.SiLU()]
    layers.append(torch.nn.Linear(dims[-2], dims[-1]))
    return torch.nn.Sequential(*layers)


def device_label(device: str) -> str:
    """The GPU's name, or the CPU's architecture (this benchmark needs torch alone: no Warp, no simulator)."""
    import platform

    import torch

    if str(device).startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return f"CPU ({platform.machine()})"


def random_modules(prior_preset: str, device):
    """The prior of ``prior_preset``, the PULSE-size decoder and the NaP policy, with random weights (seed 0)."""
    import torch

    from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser
    from nap_newton.prior.latent import PRESETS, LatentActionModel
    from nap_newton.prior.tokens import TOKEN_DIM

    torch.manual_seed(0)
    cfg = dataclasses.replace(DENOISER_PRESETS[prior_preset], dropout=0.0)
    prior = CausalDenoiser(cfg).to(device).eval().requires_grad_(False)
    decoder = LatentActionModel(PRESETS["reference"], task_dim=576).to(device).eval().requires_grad_(False)
    policy = plain_mlp([PROPRIO + TASK_OBS, *POLICY_HIDDEN, TOKEN_DIM], True).to(device).eval()
    return prior, decoder, policy


def onnx_row(prior_preset: str, k: int, repeats: int, loop_s: float, threads: int) -> dict:
    """NaP (full sequence) exported as the two ONNX graphs (deploy/export.py) and run by onnxruntime on the CPU:
    the decision path at batch 1 (chunk graph + k decoder calls), and the whole loop with physics: the standalone
    player (deploy/player.py) walking one Newton humanoid for ``loop_s`` seconds."""
    import tempfile

    from nap_newton.deploy.export import ChunkDecision, DecoderStep, export_controller
    from nap_newton.prior.tokens import TokenStats

    prior, decoder, policy = random_modules(prior_preset, "cpu")
    chunk = ChunkDecision(policy, prior, TokenStats(), k, 4, 5, "full_sequence", False)
    with tempfile.TemporaryDirectory() as tmp:
        export_controller(chunk, DecoderStep(decoder), Path(tmp), {"task": "goal", "obs_dim": PROPRIO + TASK_OBS,
                                                                     "obs_layout": "far goal"})  # fmt: skip
        ms, loop = exported_timing(Path(tmp), repeats, loop_s, threads)
    return {
        "prior": f"{prior_preset} ({prior.num_parameters() / 1e6:.1f} M)",
        "method": f"NaP k={k} full_sequence, onnxruntime",
        "ms_per_decision": round(ms, 3),
        "decision_frames_per_s": round(k / ms * 1000, 1),
        "loop_frames_per_s": round(loop, 1),
    }


def exported_timing(folder: Path, repeats: int, loop_s: float, threads: int) -> tuple[float, float]:
    """An exported far-goal controller (``folder``: chunk.onnx, decoder.onnx, controller.json) under onnxruntime
    on the CPU: the median milliseconds of one decision at batch 1 (the chunk graph and its k decoder calls, on
    fixed random inputs), and the frames per second of the standalone player walking one humanoid with it."""
    import numpy as np

    from nap_newton.deploy.player import ExportedController, play

    layout = json.loads((folder / "controller.json").read_text())
    k = int(layout["chunk"])
    ctrl = ExportedController(folder, 1, threads)
    obs = np.random.default_rng(0).standard_normal((1, int(layout["obs_dim"])), dtype=np.float32)
    proprio = obs[:, :PROPRIO]

    def decide() -> None:
        ctrl.begin_chunk(obs)
        for i in range(k):
            ctrl.targets(i, proprio)

    ms = median_ms(decide, "cpu", repeats)
    ctrl.reset(np.array([0]))
    loop = play(ctrl, loop_s, [(3.0, 0.0)])
    return ms, loop.frames / loop.wall_s


def controller_row(folder: Path, repeats: int, loop_s: float, threads: int) -> dict:
    """The row of a trained controller exported by scripts/export_controller.py (the chain's far goal): what a
    user of the shipped checkpoints runs, timed as the random-weight rows are. Its prior is named by the preset of
    the same size when the prior file it names is here."""
    layout_file = folder / "controller.json"
    if not layout_file.is_file():
        raise ValueError(f"--controller {folder}: no controller.json (export one with scripts/export_controller.py)")
    layout = json.loads(layout_file.read_text())
    if layout.get("task") != "goal":
        raise ValueError(f"--controller {folder}: a {layout.get('task')!r} controller; the loop walks far goals only")
    ms, loop = exported_timing(folder, repeats, loop_s, threads)
    k, ids = int(layout["chunk"]), {part: (layout.get(part) or {}).get("id", "?") for part in ("policy", "prior")}
    return {
        "prior": _prior_label(REPO_ROOT / layout["prior"]["file"]) if "prior" in layout else "trained",
        "method": f"NaP k={k} {layout['schedule']}, onnxruntime (exported {layout['policy']['file']})",
        "ms_per_decision": round(ms, 3),
        "decision_frames_per_s": round(k / ms * 1000, 1),
        "loop_frames_per_s": round(loop, 1),
        "weights": f"trained (policy {ids['policy']}, prior {ids['prior']})",
    }


def _prior_label(file: Path) -> str:
    """``small (3.4 M)`` for a prior checkpoint of a preset's size, ``trained (N M)`` otherwise."""
    if not file.is_file():
        return "trained"
    from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser
    from nap_newton.prior.load import load_prior

    params = load_prior(file, "cpu")[0].num_parameters()
    same = [n for n, c in DENOISER_PRESETS.items() if CausalDenoiser(c).num_parameters() == params]
    return f"{same[0] if same else 'trained'} ({params / 1e6:.1f} M)"


@dataclass
class Method:
    """One method's decision path, split where the loop splits it: ``begin(obs)`` once per decision (policy,
    sampler), ``frame(i, proprio)`` -> PD targets for each of its ``k`` frames (decoder)."""

    name: str
    k: int
    begin: Callable
    frame: Callable

    def decide(self, obs, proprio) -> None:
        """One whole decision on fixed inputs (the decision-path benchmark)."""
        self.begin(obs)
        for i in range(self.k):
            self.frame(i, proprio)


UNIPHYS_CANDIDATES = 20  # the reference's goal task: best of 20 guided samples (UniPhys df_humanoid_goal, n_samples)


def methods(prior_preset: str, device, batch: int, candidates: tuple[int, ...] = (1, 4, UNIPHYS_CANDIDATES)
            ) -> tuple[int, list[Method]]:  # fmt: skip
    """Every method's decision path for one prior size and batch, with random weights; guidance once per number
    of candidates (beyond batch 64 only 1: the gradients of 4 x 4096 chunks exceed the memory)."""
    import torch

    from nap_newton.humanoid.pd import scale_actions
    from nap_newton.prior.diffusion import sample_chunk
    from nap_newton.prior.graphed import GraphedSampler
    from nap_newton.prior.guidance import guided_chunk
    from nap_newton.prior.tokens import LATENT_DIM, TOKEN_DIM

    prior, decoder, nap_policy = random_modules(prior_preset, device)
    hist = torch.randn(batch, 4, TOKEN_DIM, device=device)
    latent_policy = plain_mlp([PROPRIO + TASK_OBS, *POLICY_HIDDEN, LATENT_DIM], True).to(device).eval()
    raw_policy = plain_mlp([PROPRIO + TASK_OBS, *POLICY_HIDDEN, 69], True).to(device).eval()

    def decoded(held: dict):
        def frame(i: int, proprio):  # one decoder call per frame, from that frame's proprioception
            with torch.no_grad():
                return scale_actions(decoder.decode(proprio, held["z"][:, i]))

        return frame

    def nap(k: int, schedule: str, graphed: bool = False) -> Method:
        held: dict = {}

        def begin(obs):
            with torch.no_grad():
                w = nap_policy(obs).clamp(-1, 1)[:, None].expand(-1, k, -1)
                if not graphed:
                    held["z"] = sample_chunk(prior, hist, w, 5, schedule)[..., :LATENT_DIM]
                    return
                if "sampler" not in held:  # recorded on first use, so rows left out by --methods cost nothing
                    held["sampler"] = GraphedSampler(prior, len(obs), hist.shape[1], k, 5, schedule)
                held["z"] = held["sampler"](hist, w)[..., :LATENT_DIM]

        return Method(f"NaP k={k} {schedule}" + (", CUDA graph" if graphed else ""), k, begin, decoded(held))

    def guidance(k: int, candidates: int) -> Method:
        hist_n = hist.repeat_interleave(candidates, 0)
        held: dict = {}

        def cost(x):  # a differentiable cost of the forecast, like the tasks' (a distance of the root)
            return x[..., 32:35].square().sum(dim=(-1, -2))

        def begin(obs):
            x0 = torch.randn(batch * candidates, k, TOKEN_DIM, device=device).clamp(-1, 1)
            x = guided_chunk(prior, hist_n, x0, cost, 1.0, 5)
            held["z"] = x.detach().view(batch, candidates, k, TOKEN_DIM)[:, 0, :, :LATENT_DIM]

        name = f"guidance k={k}, {candidates} candidate(s)"
        return Method(name + (" (UniPhys's goal n_samples)" if candidates == UNIPHYS_CANDIDATES else ""), k, begin,
                      decoded(held))  # fmt: skip

    def per_frame(name: str, targets) -> Method:  # a policy that acts every frame from the chunk's observation
        held: dict = {}

        def frame(i: int, proprio):
            with torch.no_grad():
                return scale_actions(targets(held["obs"], proprio))

        return Method(name, 1, lambda obs: held.update(obs=obs), frame)

    out = [nap(k, schedule) for k in (8, 4) for schedule in ("full_sequence", "autoregressive")]
    if torch.device(device).type == "cuda":  # the sampler replayed as one CUDA graph (prior/graphed.py)
        out += [nap(k, schedule, True) for k in (8, 4) for schedule in ("full_sequence", "autoregressive")]
    out += [guidance(8, c) for c in (candidates if batch <= 64 else (1,))]
    out += [
        per_frame("latent PPO", lambda obs, p: decoder.decode(p, decoder.prior_dist(p)[0] + latent_policy(obs))),
        per_frame("raw PPO", lambda obs, p: raw_policy(obs)),
    ]
    return prior.num_parameters(), out


def play_frames_per_s(method: Method, fe, seconds: float) -> float:
    """The whole loop for ``fe``'s worlds: ``method`` deciding from the live observations and proprioception, the
    physics stepping each frame; a fall restarts that world's episode (one character: the chunk ends there too).
    Frames simulated per wall-clock second, summed over the worlds."""
    import torch

    n = fe.num_envs
    frames, done = round(seconds / fe.frame_dt), 0
    fe.reset(torch.arange(n, device=fe.device))
    sync(fe.device)
    t0 = time.perf_counter()
    while done < frames:
        method.begin(fe.observations()["policy"])
        for i in range(method.k):
            out = fe.step_frame(method.frame(i, fe.proprioception()))
            done += 1
            ended = (out.terminated | out.truncated).nonzero().flatten()
            if len(ended):
                fe.end_episodes(ended, out.terminated[ended], torch.zeros(len(ended), device=fe.device))
                if n == 1:
                    break
    sync(fe.device)
    return done * n / (time.perf_counter() - t0)


@command
def main(argv: list[str] | None = None) -> int:
    import torch

    from nap_newton.eval.results import write_json

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--batches", type=world_counts, default=None, help="default: 1,64 on cpu, 1,4096 on cuda")
    p.add_argument("--priors", default=None,
                   help="prior presets, comma-separated (default: small,paper; none with --controller)")  # fmt: skip
    p.add_argument("--repeats", type=positive_int, default=5)
    p.add_argument("--onnx", action="store_true",
                   help="also NaP exported to ONNX under onnxruntime (CPU, batch 1): the decision path and the whole "
                        "loop with physics (the standalone player)")  # fmt: skip
    p.add_argument(
        "--loop",
        action="store_true",
        help="also the whole loop: each method deciding for Newton humanoids, with physics",
    )
    p.add_argument(
        "--loop-batches",
        type=world_counts,
        default=[1],
        help="the batches (of those timed) whose whole loop --loop measures, e.g. 1,4096 on a GPU",
    )
    p.add_argument("--loop-seconds", type=positive_int, default=10, help="simulated seconds of each loop")
    p.add_argument(
        "--candidates",
        type=counts,
        default=[1, 4, UNIPHYS_CANDIDATES],
        help="guidance's numbers of candidates (20: the reference implementation's goal task)",
    )
    p.add_argument(
        "--methods",
        default="",
        help="comma-separated parts of method names to keep (e.g. 'k=8 full,guidance'); default: all",
    )
    p.add_argument("--controller", action="append", default=[], type=Path,
                   help="also a trained far-goal controller exported by scripts/export_controller.py (a folder; "
                        "repeatable): onnxruntime, batch 1, decision path and whole loop, on the CPU")  # fmt: skip
    p.add_argument("--json", default=str(REPO_ROOT / "docs/results/inference.json"))
    p.add_argument("--markdown", default=str(REPO_ROOT / "docs/benchmarks.md"))
    args = p.parse_args(argv)
    if args.priors is None:
        args.priors = "" if args.controller else "small,paper"
    batches = args.batches or ([1, 4096] if args.device.startswith("cuda") else [1, 64])
    label = f"{device_label(args.device)}, {torch.get_num_threads()} torch threads"
    if args.loop and not set(args.loop_batches) <= set(batches):
        raise ValueError(f"--loop-batches {args.loop_batches} must be among the timed --batches {batches}")
    worlds = {b: _worlds(args.device, b) for b in (args.loop_batches if args.loop else [])}
    presets = [preset for preset in args.priors.split(",") if preset]
    from nap_newton.prior.diffusion import DENOISER_PRESETS

    if unknown := [preset for preset in presets if preset not in DENOISER_PRESETS]:
        raise ValueError(f"--priors: unknown preset(s) {', '.join(unknown)}; presets: {', '.join(DENOISER_PRESETS)}")
    rows = [row for preset in presets for batch in batches
            for row in _torch_rows(preset, batch, args, label, worlds.get(batch))]  # fmt: skip
    if args.onnx:
        rows += _onnx(args, label, presets)
    threads = torch.get_num_threads()
    rows += [_exported(controller_row(folder, args.repeats, args.loop_seconds, threads), label, threads)
             for folder in args.controller]  # fmt: skip
    if not rows:  # --methods kept none (the eager methods and, with --onnx, the exported ones), or none fitted
        raise ValueError(f"--methods {args.methods!r} matches no method measured by this run" if args.methods
                         else "no method was measured (each ran out of memory)")  # fmt: skip
    path = Path(args.json)
    old = json.loads(path.read_text()) if path.is_file() else []
    merged = merge_rows(old, rows)
    write_json(path, merged)
    _table(Path(args.markdown), merged)
    print(f"wrote {path} and the table in {args.markdown}")
    return 0


def merge_rows(old: list[dict], new: list[dict]) -> list[dict]:
    """``old`` with the rows measured again replaced in place and every other row kept; a new row goes after the
    last row of its device, prior, batch and method family ("guidance", "NaP", ...), so that a run of a few
    methods leaves the rest of the table as it was."""

    def key(r: dict) -> tuple:
        return r["device"], r["prior"], r["batch"], r["method"]

    def near(a: dict, b: dict, family: bool) -> bool:
        return key(a)[:3] == key(b)[:3] and (not family or a["method"].split()[0] == b["method"].split()[0])

    fresh = {key(r): r for r in new}
    out = [fresh.pop(key(r), r) for r in old]
    for r in new:
        if key(r) in fresh:
            at = [i for i, o in enumerate(out) if near(o, r, True)]
            at = at or [i for i, o in enumerate(out) if near(o, r, False)]
            out.insert(at[-1] + 1 if at else len(out), fresh.pop(key(r)))
    return out


def _worlds(device: str, n: int):
    """``n`` far-goal worlds on ``device`` (Newton), for the whole-loop rows."""
    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.tasks.goal import GoalCfg, GoalTask
    from nap_newton.sim.scene import SceneCfg

    return FrameEnv(EnvCfg(scene=SceneCfg(num_envs=n, device=device)), GoalTask, GoalCfg())


def _torch_rows(preset: str, batch: int, args: argparse.Namespace, label: str, frame_env) -> list[dict]:
    """Each method's decision latency at ``batch`` (eager torch), and with ``frame_env`` its whole loop."""
    import torch

    dev = torch.device(args.device)
    params, every = methods(preset, dev, batch, tuple(args.candidates))
    ms = [m for m in every if _kept(m.name, args)]
    obs = torch.randn(batch, PROPRIO + TASK_OBS, device=dev)
    rows = []
    for m in ms:
        try:
            t = median_ms(lambda m=m: m.decide(obs, obs[:, :PROPRIO]), dev, args.repeats)
            loop = play_frames_per_s(m, frame_env, args.loop_seconds) if frame_env is not None else None
        except torch.OutOfMemoryError:
            print(f"[bench] {preset} batch {batch} {m.name}: out of memory, skipped", flush=True)
            torch.cuda.empty_cache()
            continue
        except RuntimeError as e:  # a CUDA graph that cannot be recorded costs its rows, not the others'
            if not m.name.endswith("CUDA graph"):
                raise
            print(f"[bench] {preset} batch {batch} {m.name}: the recording failed, skipped: {e}", flush=True)
            continue
        row = {"device": label, "prior": f"{preset} ({params / 1e6:.1f} M)", "method": m.name, "batch": batch,
               "ms_per_decision": round(t, 3), "decision_frames_per_s": round(m.k * batch / t * 1000, 1),
               **({"loop_frames_per_s": round(loop, 1)} if loop is not None else {}),
               "weights": "random", "date": time.strftime("%Y-%m-%d")}  # fmt: skip
        rows.append(row)
        print(f"[bench] {row['prior']:16s} batch {batch:5d} {m.name:38s} {t:9.2f} ms per decision, "
              f"{row['decision_frames_per_s']:>12,.0f} frames/s" + (f"; loop {loop:,.1f} frames/s" if loop else "")
              + f" ({label})", flush=True)  # fmt: skip
    return rows


def _kept(name: str, args: argparse.Namespace) -> bool:
    """Whether ``--methods`` (comma-separated parts of names; empty: every method) keeps the method ``name``."""
    parts = [part.strip() for part in args.methods.split(",") if part.strip()]
    return not parts or any(part in name for part in parts)


def _onnx(args: argparse.Namespace, label: str, presets: list[str]) -> list[dict]:
    """NaP exported with random weights for each prior of ``presets``, k = 8 and 4 (those ``--methods`` keeps)."""
    import torch

    threads = torch.get_num_threads()
    return [_exported(onnx_row(preset, k, args.repeats, args.loop_seconds, threads), label, threads)
            for preset in presets for k in (8, 4)
            if _kept(f"NaP k={k} full_sequence, onnxruntime", args)]  # fmt: skip


def _exported(r: dict, label: str, threads: int) -> dict:
    """The table row of an exported controller's timing ``r`` (onnxruntime, batch 1; random weights unless ``r``
    names its own), printed as it is measured."""
    row = {"device": f"{label}, {threads} onnxruntime threads", "batch": 1, "weights": "random",
           "date": time.strftime("%Y-%m-%d"), **r}  # fmt: skip
    print(f"[bench] {r['prior']:16s} batch 1 {r['method']:38s} {r['ms_per_decision']:9.2f} ms per decision, "
          f"{r['decision_frames_per_s']:,.1f} frames/s; whole loop with physics {r['loop_frames_per_s']:,.1f} "
          "frames/s", flush=True)  # fmt: skip
    return row


def _loop(row: dict) -> str:
    """The loop column: blank where the row has no loop (timed without --loop), grouped like the other figures."""
    return f"{row['loop_frames_per_s']:,.1f}" if "loop_frames_per_s" in row else ""


def _table(md: Path, rows: list[dict]) -> None:
    from nap_newton.eval.results import write_table

    lines = ["| device | prior | method | batch | ms per decision (median) | decision frames/s | loop frames/s with "
             "physics | weights | date |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    lines += [
        f"| {r['device']} | {r['prior']} | {r['method']} | {r['batch']} | {r['ms_per_decision']:,} | "
        f"{r['decision_frames_per_s']:,.1f} | {_loop(r)} | {r['weights']} | {r['date']} |"
        for r in rows
    ]
    write_table(md, "inference", lines, "## Inference: the decision path (scripts/bench_inference.py)")


if __name__ == "__main__":
    sys.exit(main())
