"""The trained chain, stage by stage (rsl_configs/chain.yaml; docs/chain.md): tracker -> latent model -> prior ->
NaP policies and baselines, each stage from the committed checkpoints of the stages it needs.

  status                       where every stage stands (missing, stale, unevaluated, below target, met)
  next --minutes M             run what is next (the first missing or stale stage, else the first below its
                               target), then the stages after it while their planned minutes still fit in M
  run STAGE --minutes M        run one stage (train, export, evaluate)
  eval STAGE                   evaluate a stage's committed checkpoint again (e.g. on the CPU) and record it
  eval                         evaluate every unevaluated stage in turn (after a window that trained with --no-eval)
  land FOLDER                  put the <stage>.tgz files a device command brought back into the repository
  inputs STAGE [--out DIR]     the files STAGE was trained with (from git when a later window retrained them) and
                               DIR/action.yaml, an overlay for play.py that plays it with them (a stale stage)

On a device, --out names the folder that comes back: each stage leaves <stage>.tgz there (and refreshes it every
export_every_s seconds while it trains, so a command stopped at its limit still returns its newest checkpoint)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from nap_newton.cli.args import device_arg, positive_float
from nap_newton.cli.errors import command, error_exit


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", choices=["status", "next", "run", "eval", "land", "inputs"])
    p.add_argument("stage", nargs="?", default=None, help="run/eval/inputs: the stage; land: the folder")
    p.add_argument("--config", default=None, help="the chain YAML (default rsl_configs/chain.yaml)")
    p.add_argument("--minutes", type=positive_float, default=9.5, help="wall-clock this command may take")
    p.add_argument(
        "--started", type=float, default=None,
        help="Unix time at which the --minutes began (gpu_session.sh passes its own start, so that unpacking and "
             "building the motion library count against them); default: now",
    )  # fmt: skip
    p.add_argument("--device", type=device_arg, default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument(
        "--out", default=None,
        help="folder for what a device command brings back; inputs: where the files go (default "
             "runs/chain/inputs/STAGE)",
    )  # fmt: skip
    p.add_argument(
        "--only", nargs="+", default=None,
        help="next, status: consider only these stages (comma- or space-separated; instead of the chain YAML's "
             "focus)",
    )  # fmt: skip
    p.add_argument(
        "--scale", type=positive_float, default=1.0, help="a short window: every stage's training minutes times this"
    )
    p.add_argument(
        "--no-eval", action="store_true",
        help="train and export only; evaluate later elsewhere (`chain.py eval STAGE --device cpu`)",
    )  # fmt: skip
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.chain.config import load_chain
    from nap_newton.chain.stages import Chain, StageError, land
    from nap_newton.paths import CONFIG_DIR, REPO_ROOT

    now = time.time()
    start = now if args.started is None else args.started
    if start > now + 5:
        return error_exit(f"--started {args.started:.0f} is in the future (now {now:.0f})")
    deadline = start + args.minutes * 60
    if args.command in ("next", "run", "eval") and start < now - 1:
        used = (now - start) / 60
        if deadline <= now:
            return error_exit(f"the {args.minutes:g} minutes were spent before the chain began ({used:.1f} min ago)")
        print(
            f"[chain] {used:.1f} of {args.minutes:g} min used before the chain began (unpacking, the motion library)",
            flush=True,
        )
    cfg = load_chain(Path(args.config) if args.config else CONFIG_DIR / "chain.yaml")
    if args.command == "land":
        if not args.stage or not Path(args.stage).is_dir():
            return error_exit(f"land needs the folder a device command brought back, got {args.stage!r}")
        try:
            written = land(Path(args.stage), REPO_ROOT, cfg.checkpoints)
        except OSError as e:
            return error_exit(e)
        print("\n".join(f"landed {w}" for w in written) or f"nothing to land in {args.stage}")
        return 0
    chain = Chain(cfg, REPO_ROOT, args.device, Path(args.out) if args.out else None, args.scale, not args.no_eval)
    named = args.command in ("run", "inputs") or (args.command == "eval" and args.stage is not None)
    if named and args.stage not in cfg.stages:  # eval without a stage: every unevaluated one
        what = f"unknown stage {args.stage!r}" if args.stage else f"{args.command} needs a stage"
        return error_exit(f"{what}: one of {', '.join(cfg.stages)}")
    if args.command == "inputs":
        return _inputs(chain, args.stage, Path(args.out) if args.out else None)
    missing = chain.missing_files()
    if missing:
        return error_exit("; ".join(missing))
    only = [s for part in args.only or [] for s in part.split(",") if s]
    unknown = [s for s in only if s not in cfg.stages]
    if unknown:
        return error_exit(f"--only: unknown stage(s) {', '.join(unknown)}; stages: {', '.join(cfg.stages)}")
    if chain.out is not None and args.command != "status":
        for line in chain.reland():  # a device machine: what it sent back last time and the tree still lacks
            print(line, flush=True)
    try:
        if args.command == "status":
            width = max(map(len, cfg.stages)) + 1
            for name in cfg.stages:
                s = chain.status(name)
                print(f"{name:{width}s} {s.state:12s} {s.detail}")
            nxt, pool = chain.next_stage(only or None), chain.pool(only or None)
            among = f" (among {', '.join(pool)}: {'--only' if only else 'the focus in the chain YAML'})" if pool else ""
            print(f"next: {nxt or 'nothing (every stage meets its target)'}{among}")
            print(f"training subset (track, distill, the prior's data): {', '.join(cfg.subset or ['every clip'])}")
        elif args.command == "run":
            chain.run(args.stage, deadline)
        elif args.command == "eval":
            return _evaluate(chain, [args.stage] if args.stage else None, deadline)
        else:
            return _next(chain, cfg, deadline, only)
    except StageError as e:  # a stage that ran and failed: exit 1, not a refused command
        error_exit(e)
        return 1
    return 0


def _inputs(chain, name: str, out: Path | None) -> int:
    """Write the files ``name`` was trained with and the play.py overlay that uses them; print where each is from."""
    import yaml

    from nap_newton.chain.history import action_overlay, trained_inputs
    from nap_newton.chain.stages import StageError

    out = out or chain.root / chain.cfg.work / "inputs" / name
    try:
        found = trained_inputs(chain, name, out)
    except StageError as e:
        return error_exit(e)
    for inp, (path, rev) in found.items():
        print(f"[chain] {name}: {inp} {chain.rel(path)} " + (f"(from commit {rev})" if rev else "(the committed one)"))
    overlay = out / "action.yaml"
    overlay.parent.mkdir(parents=True, exist_ok=True)
    overlay.write_text(f"# the inputs stage '{name}' was trained with (scripts/chain.py inputs)\n"
                       + yaml.safe_dump(action_overlay(found), sort_keys=False))  # fmt: skip
    print(overlay)
    return 0


def _evaluate(chain, names: list[str] | None, deadline: float) -> int:
    """Evaluate ``names``, or every unevaluated stage in the chain's order; one that fails is named and the others
    still run (their evaluations do not depend on each other's)."""
    from nap_newton.chain.stages import StageError

    if names is None:
        names = [n for n in chain.cfg.stages if chain.status(n).state == "unevaluated"]
        if not names:
            print("[chain] no stage awaits an evaluation", flush=True)
            return 0
        print(f"[chain] evaluating {', '.join(names)}", flush=True)
    failed = []
    for name in names:
        try:
            chain.run(name, deadline, train=False)
        except StageError as e:
            error_exit(e)
            failed.append(name)
    if failed:
        print(f"[chain] the evaluation of {', '.join(failed)} failed (above)", flush=True)
    return 1 if failed else 0


def _next(chain, cfg, deadline: float, only: list[str]) -> int:
    """Stages in order of need while each one's planned minutes (training and reserve) fit before ``deadline``."""
    ran = 0
    while True:
        name = chain.next_stage(only or None)
        if name is None:
            print("[chain] every stage meets its target" if not ran else "[chain] nothing left to run", flush=True)
            return 0
        st = cfg.stages[name]
        left = (deadline - time.time()) / 60
        plan = chain.minutes(st) + chain.reserve(st)
        # the first stage of a command takes what there is (its training shrinks to fit); later ones need their plan
        if left < (chain.reserve(st) + 1.0 if ran == 0 else plan):
            print(f"[chain] next is {name} ({plan:g} min planned), {left:.1f} min left: stopping here", flush=True)
            return 0
        chain.run(name, deadline)
        ran += 1
