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


def world_counts(text: str) -> list[int]:
    """Comma-separated world counts, each >= 1 (e.g. ``1,4096``)."""
    try:
        sizes = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated world counts, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"world counts must be >= 1, got {text!r}")
    return sizes
