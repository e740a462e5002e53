"""Time one PPO update of this project's networks on synthetic data, in fp32, TF32 and bf16 autocast: where the
half of a training iteration that is not simulation goes (2026-12-17, H200: the tracker trained at 92 k frames/s
against the simulator's 180 k). Needs torch alone. Each update is what rsl-rl's PPO does per iteration: for every
epoch and mini-batch, actor and critic forward, the clipped surrogate, value and (NaP) bound losses, backward,
gradient clipping and an Adam step. Results merge into docs/results/update_cost.json and docs/benchmarks.md.

  python scripts/bench_update.py --device cuda:0
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_int
from nap_newton.cli.bench_inference import device_label, plain_mlp
from nap_newton.cli.errors import command
from nap_newton.paths import REPO_ROOT
from nap_newton.timing import sync

# (name, observation size, action size, hidden layers, LayerNorm, worlds, steps per env, mini-batches, epochs)
SETUPS = [
    ("tracker (track.yaml)", 934, 69, [1024, 512, 256], False, 4096, 32, 4, 5),
    ("NaP far goal (nap_base.yaml)", 363, 254, [2048, 1024, 512], True, 4096, 32, 32, 8),
    ("NaP far goal, the paper's sizes (nap_paper.yaml)", 363, 254, [2048, 1024, 512], True, 256, 32, 2, 8),
]


def update(actor, critic, opt, obs, act, adv, ret, old_logp, batches: int, epochs: int, precision: str) -> None:
    import torch

    n = len(obs)
    std = torch.full((act.shape[1],), 0.37, device=obs.device)
    for _ in range(epochs):
        perm = torch.randperm(n, device=obs.device)
        for idx in perm.chunk(batches):
            with torch.autocast(obs.device.type, dtype=torch.bfloat16, enabled=precision == "bf16 autocast"):
                mu = actor(obs[idx])
                value = critic(obs[idx]).squeeze(-1)
            dist = torch.distributions.Normal(mu.float(), std)
            ratio = torch.exp(dist.log_prob(act[idx]).sum(-1) - old_logp[idx])
            surrogate = -torch.min(ratio * adv[idx], ratio.clamp(0.8, 1.2) * adv[idx]).mean()
            bound = (mu.float() - 1).clamp_min(0).square().sum(-1).mean() + (mu.float() + 1).clamp_max(0).square().sum(
                -1
            ).mean()
            loss = surrogate + (value.float() - ret[idx]).square().mean() + 10.0 * bound
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_([*actor.parameters(), *critic.parameters()], 1.0)
            opt.step()


@command
def main(argv: list[str] | None = None) -> int:
    import torch

    from nap_newton.eval.results import write_json

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--repeats", type=positive_int, default=3)
    p.add_argument("--json", default=str(REPO_ROOT / "docs/results/update_cost.json"))
    p.add_argument("--markdown", default=str(REPO_ROOT / "docs/benchmarks.md"))
    args = p.parse_args(argv)
    dev = torch.device(args.device)
    label = device_label(args.device)
    precisions = ["fp32", "tf32", "bf16 autocast"] if dev.type == "cuda" else ["fp32"]
    rows = []
    for name, n_obs, n_act, hidden, ln, worlds, steps, batches, epochs in SETUPS:
        if dev.type == "cpu" and worlds > 256:
            continue  # 131 072 samples x 256 gradient steps is minutes per update on two cores
        n = worlds * steps
        g = torch.Generator(device="cpu").manual_seed(0)
        data = [torch.randn(n, d, generator=g).to(dev) for d in (n_obs, n_act)] + [
            torch.randn(n, generator=g).to(dev) for _ in range(3)
        ]
        for precision in precisions:
            torch.backends.cuda.matmul.allow_tf32 = precision == "tf32"
            torch.backends.cudnn.allow_tf32 = precision == "tf32"
            actor, critic = plain_mlp([n_obs, *hidden, n_act], ln).to(dev), plain_mlp([n_obs, *hidden, 1], ln).to(dev)
            opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=2e-5)
            times = []
            for r in range(args.repeats + 1):
                sync(dev)
                t0 = time.perf_counter()
                update(actor, critic, opt, *data, batches, epochs, precision)
                sync(dev)
                if r:  # the first is a warm-up
                    times.append(time.perf_counter() - t0)
            t = statistics.median(times)
            row = {"device": label, "setup": name, "samples": n, "gradient_steps": batches * epochs,
                   "precision": precision, "update_s": round(t, 3), "samples_per_s": round(n / t),
                   "date": time.strftime("%Y-%m-%d")}  # fmt: skip
            rows.append(row)
            print(f"[update] {name:48s} {precision:14s} {n:7d} samples x {batches * epochs:3d} steps: {t:7.3f} s "
                  f"({n / t:,.0f} samples/s, {label})", flush=True)  # fmt: skip
    torch.backends.cuda.matmul.allow_tf32 = False
    path = Path(args.json)
    import json

    old = json.loads(path.read_text()) if path.is_file() else []
    keep = [r for r in old if r["device"] != label]
    write_json(path, keep + rows)
    from nap_newton.eval.results import write_table

    lines = ["| device | setup | samples | gradient steps | precision | update s (median) | samples/s | date |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    lines += [f"| {r['device']} | {r['setup']} | {r['samples']:,} | {r['gradient_steps']} | {r['precision']} | "
              f"{r['update_s']} | {r['samples_per_s']:,} | {r['date']} |" for r in keep + rows]  # fmt: skip
    write_table(Path(args.markdown), "update_cost", lines, "## The PPO update (scripts/bench_update.py)")
    print(f"wrote {path} and the table in {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
