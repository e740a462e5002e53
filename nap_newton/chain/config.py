"""The chain's plan (rsl_configs/chain.yaml) as typed dataclasses: which stages exist, what each reads, how long
it trains in one device command, how it is judged. The numbers in the YAML are justified in docs/chain.md."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nap_newton.config import ConfigError, load, one_of, ranged
from nap_newton.motion.categories import CATEGORIES

KINDS = ("track", "distill", "prior", "policy")


@dataclass
class Target:
    """A stage meets its target when ``key`` of its evaluation JSON (dotted path; divided by ``over`` when
    given, e.g. the student's success over the teacher's) is at least ``min`` and at most ``max``."""

    key: str = ""
    over: str | None = None
    min: float | None = None
    max: float | None = None

    def __post_init__(self) -> None:
        if not self.key:
            raise ConfigError("target: 'key' is required (a dotted path into the evaluation JSON)")
        if self.min is None and self.max is None:
            raise ConfigError(f"target {self.key}: give 'min' or 'max'")

    def value(self, result: dict[str, Any]) -> float | None:
        """The measured value, or None when the evaluation does not hold it."""
        num = dig(result, self.key)
        if num is None:
            return None
        if self.over is not None:
            den = dig(result, self.over)
            return None if not den else num / den
        return num

    def met(self, result: dict[str, Any]) -> bool:
        """Within the bounds, up to float rounding (0.72 / 0.80 is 0.8999999999999999: it meets ">= 0.9")."""
        v = self.value(result)
        if v is None:
            return False
        slack = 1e-9 * max(1.0, abs(v))
        return (self.min is None or v >= self.min - slack) and (self.max is None or v <= self.max + slack)

    def spread(self, result: dict[str, Any]) -> dict[str, Any] | None:
        """The target's figure over the runs of an evaluation that played its clips several times (``repeats``,
        eval/track.py: ``library.subset.success_rate`` -> ``library.repeats.subset_success_rate``), else None; with
        ``over``, the ratio run by run (the student's first run over the teacher's first, ...). The target is judged
        on the plain run; this says how firm that judgement is."""
        num = _runs(result, self.key)
        if self.over is None or num is None:
            return num
        den = _runs(result, self.over)
        if den is None or len(den["runs"]) != len(num["runs"]) or not all(den["runs"]):
            return None
        ratios = [a / b for a, b in zip(num["runs"], den["runs"], strict=True)]
        return {"runs": ratios, "min": min(ratios), "median": float(statistics.median(ratios)), "max": max(ratios)}

    def describe(self) -> str:
        name = self.key + (f" / {self.over}" if self.over else "")
        bounds = [
            f">= {self.min:g}" if self.min is not None else "",
            f"<= {self.max:g}" if self.max is not None else "",
        ]
        return f"{name} {' and '.join(b for b in bounds if b)}"


def _runs(result: dict[str, Any], key: str) -> dict[str, Any] | None:
    """The per-run record of ``key`` (``a.subset.x`` -> ``a.repeats.subset_x``, ``a.x`` -> ``a.repeats.x``)."""
    *parent, leaf = key.split(".")
    if parent and parent[-1] == "subset":
        parent, leaf = parent[:-1], f"subset_{leaf}"
    data: Any = result
    for part in [*parent, "repeats", leaf]:
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data if isinstance(data, dict) and "runs" in data else None


def dig(data: Any, key: str) -> float | None:
    """``data["a"]["b"]`` for ``key`` "a.b" (list items by index), as a float; None where it is missing."""
    for part in key.split("."):
        if isinstance(data, dict) and part in data:
            data = data[part]
        elif isinstance(data, list) and part.isdigit() and int(part) < len(data):
            data = data[int(part)]
        else:
            return None
    return float(data) if isinstance(data, int | float) and not isinstance(data, bool) else None


@dataclass
class StageCfg:
    """One stage of the chain. ``minutes`` is training wall-clock per device command; ``reserve_minutes`` what
    the stage spends around it (scene build with warm kernels, export, evaluation), so that a command stops in
    time; ``overrides`` are merged over ``config`` (rsl_configs/) into the config the stage writes and trains."""

    kind: str = one_of("policy", KINDS)
    config: str = ""  # rsl_configs/ YAML the stage starts from
    task: str | None = None  # training task (policy stages; track and distill have theirs)
    needs: list[str] = field(default_factory=list)  # stages whose committed checkpoints this one reads
    num_envs: int = ranged(4096, ge=1)
    minutes: float = ranged(6.0, gt=0.0)
    iterations: int | None = ranged(None, ge=1)  # at most this many per command (PPO iterations, prior steps)
    reserve_minutes: float = ranged(1.5, ge=0.0)
    # prior stages: worlds per clip in the dataset's noisy and perturbed passes (collect_latent_dataset.py
    # --repeats; the dataset is collected on the machine that trains the prior)
    dataset_repeats: int = ranged(1, ge=1)
    overrides: dict[str, Any] = field(default_factory=dict)
    eval: dict[str, Any] = field(default_factory=dict)  # the evaluation's options (episodes, overlay, ...)
    eval_out: str = ""  # docs/results/ file the evaluation writes
    targets: list[Target] = field(default_factory=list)


@dataclass
class ChainCfg:
    library: str = "runs/motion/cmu.npz"  # built on the device from the motion files (docs/chain.md)
    checkpoints: str = "checkpoints"  # committed: one folder per stage
    work: str = "runs/chain"  # device-local run folders and the dataset (not committed)
    export_every_s: float = ranged(90.0, gt=0.0)  # newest checkpoint into the output folder this often
    # the motion categories (motion/categories.py) the tracker and the latent model train on and the prior's
    # dataset holds; their evaluations report this subset and the rest of the library apart. None: every clip
    subset: list[str] | None = one_of(None, CATEGORIES)
    stages: dict[str, StageCfg] = field(default_factory=dict)
    # the stages `next` works on, in the order of `stages` (None: every stage): what the coming windows improve,
    # chosen from the last window's evaluations (docs/chain.md); `chain.py next --only` overrides it for one command
    focus: list[str] | None = None

    def __post_init__(self) -> None:
        names = list(self.stages)
        for i, (name, st) in enumerate(self.stages.items()):
            for need in st.needs:
                if need not in self.stages:
                    raise ConfigError(f"stages.{name}.needs: unknown stage '{need}'; stages: {', '.join(names)}")
                if names.index(need) >= i:
                    raise ConfigError(f"stages.{name}.needs '{need}', which does not come before it")
            if st.kind == "policy" and not st.task:
                raise ConfigError(f"stages.{name}: a policy stage names its 'task'")
            if not st.config:
                raise ConfigError(f"stages.{name}: 'config' is required")
            if not st.eval_out:
                raise ConfigError(f"stages.{name}: 'eval_out' is required")
            if st.dataset_repeats != 1 and st.kind != "prior":
                raise ConfigError(f"stages.{name}.dataset_repeats: only a prior stage collects a dataset")
        unknown = [n for n in self.focus or [] if n not in self.stages]
        if unknown:
            raise ConfigError(f"focus: unknown stage(s) {', '.join(unknown)}; stages: {', '.join(names)}")
        if self.focus == []:
            raise ConfigError("focus: name at least one stage, or leave it out for every stage")


def load_chain(path: str | Path) -> ChainCfg:
    return load(ChainCfg, path)
