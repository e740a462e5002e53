"""Argument types that check ranges when the command line is read, so that ``--num-envs 0`` ends with
"argument --num-envs: must be >= 1, got 0" before any scene is built or any file written."""

from __future__ import annotations

import argparse


def _number(cast, name: str, lo: float, strict: bool):
    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}") from None
        if value != value or (value <= lo if strict else value < lo):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {lo:g}, got {text}")
        return value

    parse.__name__ = name
    return parse


positive_int = _number(int, "an integer", 1, strict=False)  # >= 1
nonneg_int = _number(int, "an integer", 0, strict=False)  # >= 0
positive_float = _number(float, "a number", 0.0, strict=True)  # > 0
nonneg_float = _number(float, "a number", 0.0, strict=False)  # >= 0


def counts(text: str, what: str = "counts") -> list[int]:
    """Comma-separated integers, each >= 1 (e.g. ``1,4,20``)."""
    try:
        sizes = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"{what} must be >= 1, got {text!r}")
    return sizes


def world_counts(text: str) -> list[int]:
    """Comma-separated world counts, each >= 1 (e.g. ``1,4096``)."""
    return counts(text, "world counts")


def device_arg(text: str) -> str:
    """``cpu``, ``cuda`` or ``cuda:N``, and present on this machine: ``--device cuda:0`` without a GPU ends in one
    line here instead of a Warp traceback after the config is loaded."""
    import re

    if text == "cpu":
        return text
    m = re.fullmatch(r"cuda(?::(\d+))?", text)
    if m is None:
        raise argparse.ArgumentTypeError(f"expected cpu, cuda or cuda:N, got {text!r}")
    import torch

    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if count == 0:
        raise argparse.ArgumentTypeError(f"{text}: this machine has no CUDA device (use --device cpu)")
    if m.group(1) is not None and int(m.group(1)) >= count:
        raise argparse.ArgumentTypeError(f"{text}: this machine has {count} CUDA device(s), cuda:0 to cuda:{count - 1}")
    return text


def writable_file(text: str) -> str:
    """A file path this process can create or overwrite (its nearest existing folder is writable): an evaluation
    whose --out cannot be written is refused before it runs, not after."""
    import os
    from pathlib import Path

    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text} exists and cannot be written")
    folder = p.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {folder} is not a folder")
    import tempfile

    try:  # the test that holds for root and for read-only or special file systems alike: make a file there
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as e:
        raise argparse.ArgumentTypeError(f"{text}: cannot write under {folder} ({e.strerror})") from None
    return text


def add_tracking_eval_args(p: argparse.ArgumentParser) -> None:
    """``--subset``: the motion categories a tracker trained on, reported apart from the rest of the library;
    ``--fail-error``: the mean body error that fails a clip (PHC's evaluation by default); ``--repeats``: how
    firm a success rate is (per-clip outcomes near the limit flip with float-level differences)."""
    from nap_newton.eval import EVAL_FAIL_ERROR_M
    from nap_newton.motion.categories import CATEGORIES

    p.add_argument("--subset", nargs="+", choices=CATEGORIES, default=None, metavar="CATEGORY",
                   help="report the clips of these motion categories (the training subset) and the rest apart "
                        f"(default: the config's task.categories); one of: {', '.join(CATEGORIES)}")  # fmt: skip
    p.add_argument("--fail-error", type=positive_float, default=EVAL_FAIL_ERROR_M, metavar="M",
                   help=f"a clip fails once the mean body error passes M metres (default {EVAL_FAIL_ERROR_M}, "
                        "PHC's evaluation); the success at the config's training termination is reported beside "
                        "it")  # fmt: skip
    p.add_argument("--repeats", type=positive_int, default=1, metavar="N",
                   help="play the clips N times, every run after the first with its actions perturbed by "
                        "--action-noise: the spread of the success rate and the clips whose outcome changes "
                        "(default 1: one deterministic run)")  # fmt: skip
    p.add_argument("--worlds", type=positive_int, default=None, metavar="N",
                   help="worlds that play the clips, each taking the next clip once its own has ended (default: one "
                        "per clip on a GPU, 16 on the CPU, where worlds are simulated one after another)")  # fmt: skip
    p.add_argument("--action-noise", type=positive_float, default=1e-3, metavar="STD",
                   help="std of the Gaussian noise added to every action in the repeated runs (default 0.001, "
                        "far below a tracker's training noise)")  # fmt: skip


def tracking_eval_options(args: argparse.Namespace) -> dict:
    """The keyword arguments of ``compose.evaluate_tracking`` that ``add_tracking_eval_args`` parsed."""
    return {"subset": args.subset, "fail_error_m": args.fail_error, "repeats": args.repeats,
            "action_noise": args.action_noise, "worlds": args.worlds}  # fmt: skip


def success_text(summary: dict, result: dict | None = None) -> str:
    """A tracking summary's success at the evaluation's error and, where tighter, at the training termination's,
    e.g. "0.724 at 0.5 m (0.651 at 0.25 m)"; ``result``: the evaluation holding the thresholds (default
    ``summary``)."""
    r = summary if result is None else result
    text = f"{summary['success_rate']:.3f} at {r['fail_error_m']:g} m"
    if "success_rate_training_error" in summary:
        text += f" ({summary['success_rate_training_error']:.3f} at {r['training_error_m']:g} m)"
    return text


def repeats_text(rep: dict) -> str:
    """A tracking evaluation's spread over repeated runs in one line, e.g. "over 3 runs (action noise 0.001):
    success 0.818 / 0.822 / 0.826 (min / median / max), subset ..., 2 clips change outcome: 14_24, 006_14"."""

    def mmm(s: dict) -> str:
        return f"{s['min']:.3f} / {s['median']:.3f} / {s['max']:.3f}"

    text = f"over {rep['runs']} runs (action noise {rep['action_noise']:g}): success {mmm(rep['success_rate'])}"
    if "subset_success_rate" in rep:
        text += f", subset {mmm(rep['subset_success_rate'])}"
    text += f" (min / median / max); {len(rep['changing'])} clips change outcome"
    return text + (": " + ", ".join(rep["changing"]) if rep["changing"] else "")
