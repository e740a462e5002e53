"""Benchmark bookkeeping: rows merged into a results JSON (newest per key), tables kept in docs/benchmarks.md."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

from nap_newton.paths import atomic_write


def json_safe(x):
    """NaN (e.g. the jerk of an episode nobody finished) becomes null: JSON has no NaN."""
    if isinstance(x, float) and x != x:
        return None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    return x


def write_json(path: str | Path, data) -> None:
    """``data`` as strict JSON (NaN as null), the parent folder made, written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n"
    atomic_write(path, lambda tmp: tmp.write_text(text))


def merge_rows(path: Path, rows: Sequence[dict], key: Callable[[dict], tuple]) -> list[dict]:
    """Add ``rows`` to the JSON list at ``path`` (a row replaces an older one with the same key), sorted by key."""
    old = json.loads(path.read_text()) if path.exists() else []
    merged = {key(r): r for r in old}
    merged.update({key(r): r for r in rows})
    out = sorted(merged.values(), key=key)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    return out


def write_table(md_path: Path, name: str, lines: Sequence[str], section: str) -> None:
    """Replace the table between ``<!-- name:begin/end -->`` in ``md_path``, or append ``section`` + table."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    block = "\n".join([begin, *lines, end])
    text = md_path.read_text() if md_path.exists() else "# Benchmarks\n"
    if begin in text:
        text = text[: text.index(begin)] + block + text[text.index(end) + len(end) :]
    else:
        text += f"\n{section}\n\n{block}\n"
    md_path.write_text(text)
