"""YAML -> typed dataclasses. An unknown or mistyped key is an error that names it and lists the valid keys."""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config file or dict does not match its dataclass."""


def ranged(
    default: Any = dataclasses.MISSING,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field whose number (or every number of a list, or None) must lie in a range; ``from_dict``
    checks it when the value is read and names the key, the value and the range (``chunk: 0`` ends there,
    not in a traceback from inside the simulator)."""
    meta = {"range": (ge, gt, le, lt)}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def section(parse: Callable[[dict[str, Any], str], Any], default_factory: Callable[[], Any]) -> Any:
    """A dataclass field holding a YAML mapping whose own ``name`` picks its dataclass (an algorithm: rl/registry.py):
    ``parse(mapping, where)`` validates it; unknown keys are errors naming the picked dataclass's keys."""
    return dataclasses.field(default_factory=default_factory, metadata={"section": parse})


def one_of(default: Any, choices: tuple) -> Any:
    """A dataclass field that must be one of ``choices``, or a list of them (checked by ``from_dict``, which names
    the valid ones)."""
    return dataclasses.field(default=default, metadata={"choices": tuple(choices)})


def _range_text(ge, gt, le, lt) -> str:
    lo = f">= {ge:g}" if ge is not None else f"> {gt:g}" if gt is not None else ""
    hi = f"<= {le:g}" if le is not None else f"< {lt:g}" if lt is not None else ""
    return " and ".join(x for x in (lo, hi) if x)


def check_range(value: Any, bounds: tuple, where: str) -> None:
    """Raise a ConfigError naming ``where`` unless ``value`` (a number, a list of numbers, or None) is in range."""
    if value is None:
        return
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            check_range(v, bounds, f"{where}[{i}]")
        return
    ge, gt, le, lt = bounds
    ok = (
        value == value  # NaN is never in range
        and (ge is None or value >= ge)
        and (gt is None or value > gt)
        and (le is None or value <= le)
        and (lt is None or value < lt)
    )
    if not ok:
        raise ConfigError(f"{where}: {value!r} is out of range (must be {_range_text(*bounds)})")


def _check_choices(value: Any, choices: tuple, where: str) -> None:
    """``value`` (or every item of a list; None where the type allows it) must be one of ``choices``."""
    if isinstance(value, list):
        for i, v in enumerate(value):
            _check_choices(v, choices, f"{where}[{i}]")
    elif value is not None and value not in choices:
        valid = ", ".join("null" if c is None else str(c) for c in choices)
        raise ConfigError(f"{where}: {value!r} is not one of: {valid}")


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{where}: {value!r} matches none of {args}")
    if _is_dataclass_type(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for {tp.__name__}, got {type(value).__name__}")
        return from_dict(tp, value, where)
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__} {value!r}")
        args = typing.get_args(tp)
        item_tp = args[0] if args else Any
        items = [_convert(v, item_tp, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        _, vt = typing.get_args(tp) or (Any, Any)
        return {k: _convert(v, vt, f"{where}.{k}") for k, v in value.items()}
    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; keys not in ``cls`` are errors naming the key and the valid ones."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if key not in fields:
            raise ConfigError(f"unknown config key '{path}'; valid keys here: {', '.join(sorted(fields))}")
        parse = fields[key].metadata.get("section")
        if parse is not None and not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        kwargs[key] = parse(value, path) if parse is not None else _convert(value, hints[key], path)
        bounds = fields[key].metadata.get("range")
        if bounds is not None:
            check_range(kwargs[key], bounds, path)
        choices = fields[key].metadata.get("choices")
        if choices is not None:
            _check_choices(kwargs[key], choices, path)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:  # a missing argument, or a __post_init__ check across fields
        msg = str(e)
        raise ConfigError(msg if where and msg.startswith(where) else f"{where or cls.__name__}: {msg}") from e


def to_dict(obj: Any) -> Any:
    """Dataclass (nested) -> plain dict/list, for logging and for rsl-rl's dict config."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


REPLACE_KEY = "_replace"


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: mappings merge key by key, anything else (lists too) replaces. A mapping
    with ``_replace: true`` replaces the base's mapping whole (e.g. another action layer, whose keys differ)."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and v.get(REPLACE_KEY) is True:
            out[k] = {kk: vv for kk, vv in v.items() if kk != REPLACE_KEY}
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def load_yaml(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A YAML mapping. A top-level ``base: other.yaml`` (relative to this file) loads that file first and
    merges this one over it, so a variant config states only what it changes (``_replace: true`` in a mapping
    drops the base's version of it)."""
    path = Path(path)
    if not path.is_file():
        where = f" (the base of {_chain[-1]})" if _chain else ""
        raise ConfigError(f"config file not found: {path}{where}")
    if path.resolve() in _chain:
        raise ConfigError(f"{path}: 'base' chain loops: {' -> '.join(str(c) for c in (*_chain, path.resolve()))}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping")
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: 'base' must be a file name, got {base!r}")
    return merge(load_yaml(path.parent / base, (*_chain, path.resolve())), data)


def load(cls: type[T], path: str | Path) -> T:
    """Load a YAML file into dataclass ``cls``; errors name the file."""
    try:
        return from_dict(cls, load_yaml(path))
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from e
