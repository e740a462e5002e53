"""The composition root: where a task name and a YAML become a validated config, an environment, and a policy
loaded from a checkpoint. Every command builds what it runs here, and only here do tasks, action layers and
rsl-rl meet (docs/layout.md).

The objects have one name each: ``frame_env`` (a ``FrameEnv``: scene + task, one frame per step), ``env`` (a
``ChunkedEnv``: the action layer on top, one MDP step per chunk) and ``vec`` (``rl.vecenv.RslRlVecEnv``: the
env as rsl-rl's runner takes it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from nap_newton.actions.registry import get_layer, layer_config
from nap_newton.config import ConfigError, from_dict, load_yaml, merge, to_dict
from nap_newton.envs.base import FrameEnv
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.envs.registry import get_task, task_config
from nap_newton.paths import CONFIG_DIR
from nap_newton.rl.config import TrainCfg
from nap_newton.rl.runner import Runner, inference_policy, load_checkpoint, make_runner
from nap_newton.rl.vecenv import RslRlVecEnv

Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]

# Set once, elsewhere: the world count at the top level (and --num-envs), the device by --device.
_SCENE_KEYS_SET_ELSEWHERE = {"num_envs": "the top-level 'num_envs' (or --num-envs)", "device": "--device"}


def default_config_path(task: str) -> Path:
    return CONFIG_DIR / get_task(task).config


def load_train_cfg(
    task: str, path: str | Path | None = None, overlays: list[str | Path] | tuple = ()
) -> tuple[TrainCfg, Any]:
    """The task's training config and its validated task config; the action section is validated too. Each of
    ``overlays`` (YAML, e.g. rsl_configs/eval_goal.yaml: the paper's evaluation distribution) is merged on top,
    so one evaluation setting serves every method. Errors name the file and key."""
    path = Path(path) if path else default_config_path(task)
    data = load_yaml(path)
    for extra in overlays:
        data = merge(data, load_yaml(extra))
    scene = (data.get("env") or {}).get("scene") or {}
    for key, where in _SCENE_KEYS_SET_ELSEWHERE.items():
        if key in scene:
            raise ConfigError(f"{path}: env.scene.{key} is not set here; it comes from {where}")
    try:
        cfg = from_dict(TrainCfg, data)
    except ConfigError as e:
        names = ", ".join(str(p) for p in (path, *overlays))
        raise ConfigError(f"{names}: {e}") from e
    try:
        tcfg = task_config(task, cfg.task)
        layer_config(cfg.action)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
    return cfg, tcfg


def make_env(task: str, cfg: TrainCfg, task_cfg: Any, device: str) -> ChunkedEnv:
    """``cfg.num_envs`` worlds of ``task`` on ``device`` with the config's action layer (``action.name``); frames
    inside a chunk are discounted with PPO's ``algorithm.gamma`` (envs/chunked.py states how)."""
    action_cfg = layer_config(cfg.action)
    # the layer first: its checkpoints (prior, latent model) are read and checked before the scene is built, so
    # a wrong file is named in seconds rather than after a scene build of a minute
    layer = get_layer(action_cfg.name).layer_cls(action_cfg, cfg.num_envs, torch.device(device))
    scene_cfg = dataclasses.replace(cfg.env.scene, num_envs=cfg.num_envs, device=device)
    frame_env = FrameEnv(dataclasses.replace(cfg.env, scene=scene_cfg), get_task(task).task_cls, task_cfg)
    return ChunkedEnv(frame_env, layer, gamma=cfg.algorithm.gamma)


def build_env(task: str, cfg: TrainCfg, task_cfg: Any, device: str) -> RslRlVecEnv:
    """The composition root's environment (``compose.make_env``) wrapped for rsl-rl's runner."""
    return RslRlVecEnv(
        make_env(task, cfg, task_cfg, device),
        cfg={"task": task, "train": to_dict(cfg), "task_cfg": to_dict(task_cfg)},
        normalize_rewards=cfg.reward_normalization,
    )


@dataclass
class LoadedPolicy:
    """An environment and the deterministic policy acting in it, with the runner that holds the networks (None
    for a scripted policy)."""

    vec: RslRlVecEnv
    policy: Policy
    runner: Runner | None

    @property
    def env(self) -> ChunkedEnv:
        return self.vec.unwrapped


def load_policy(
    task: str,
    cfg: TrainCfg,
    task_cfg: Any,
    device: str,
    checkpoint: str | Path | None,
    scripted: Callable[[ChunkedEnv], Policy] | None = None,
    teacher: bool = False,
) -> LoadedPolicy:
    """What every evaluating command runs: the env, then the runner, the checkpoint into it, and its inference
    policy (``teacher``: a distillation run's teacher). Without a checkpoint, ``scripted(env)`` acts instead
    (zero, random, reference-PD)."""
    vec = build_env(task, cfg, task_cfg, device)
    if checkpoint is None:
        if scripted is None:
            raise ValueError("no checkpoint to load and no scripted policy to act instead")
        return LoadedPolicy(vec, scripted(vec.unwrapped), None)
    runner = make_runner(vec, for_inference(cfg), None, device)
    load_checkpoint(runner, checkpoint)
    return LoadedPolicy(vec, inference_policy(runner, device, teacher=teacher), runner)


def for_inference(cfg: TrainCfg) -> TrainCfg:
    """``cfg`` for a runner that only acts: no ``algorithm.mini_batch_size``, which must divide an iteration's
    samples at the world count it trains with (the paper's 4096 of 4096 x 32), not at the one it is evaluated
    with (1000 worlds: 32 000 samples), and splits no update here."""
    if getattr(cfg.algorithm, "mini_batch_size", None) is None:
        return cfg
    return dataclasses.replace(cfg, algorithm=dataclasses.replace(cfg.algorithm, mini_batch_size=None))


CPU_EVAL_WORLDS = 16  # see default_eval_worlds; docs/benchmarks.md "Tracking evaluation"


def default_eval_worlds(device: str, clips: int) -> int:
    """How many worlds play a tracking evaluation's clips: one per clip on a GPU, where worlds run in parallel;
    at most ``CPU_EVAL_WORLDS`` on the CPU, where Warp simulates them one after another and a world whose clip
    has ended costs as much as one still tracking (most CMU clips are a few seconds, the longest 45 s)."""
    return clips if device.startswith("cuda") else min(clips, CPU_EVAL_WORLDS)


def evaluate_tracking(
    task: str,
    config: str | Path | None,
    library: str | Path | None,
    checkpoint: Path | None,
    device: str,
    include_flagged: bool = False,
    record: str | Path | None = None,
    teacher: bool = False,
    subset: list[str] | None = None,
    fail_error_m: float | None = None,
    repeats: int = 1,
    action_noise: float = 1e-3,
    worlds: int | None = None,
) -> dict:
    """Every usable clip of ``library`` (default: the config's) from its start, one world each, under the
    ``checkpoint``'s policy (None: the reference-PD baseline; a distillation checkpoint: its student, z = the
    encoder mean, or with ``teacher`` the teacher it holds); eval/track.py's summary (by category, and of the
    ``subset`` of categories, default the config's training ``categories``, and the rest apart) and per-clip rows.
    The clips outside the training categories are played too: how far a tracker carries beyond them is part of
    the result. A clip fails past ``fail_error_m`` of mean body error (default PHC's 0.5 m); the success at the
    config's training termination (``task.max_error``) is reported beside it. With ``repeats`` > 1 the clips are
    played that many times in all, every run after the first with its actions perturbed by ``action_noise``
    (eval/track.py ``perturbed``, seeded by the run): ``repeats`` holds the spread; every other figure is the
    first, unperturbed run's. ``worlds`` play the clips, taking them in turn (default ``default_eval_worlds``)."""
    from nap_newton.envs.clips import worlds_for_clips
    from nap_newton.eval import EVAL_FAIL_ERROR_M
    from nap_newton.eval.policies import reference_pd_policy
    from nap_newton.eval.track import evaluate_clips, perturbed, summarise_by_category, summarise_repeats
    from nap_newton.motion.library import MotionLibrary
    from nap_newton.motion.quality import usable_clips

    cfg, task_cfg = load_train_cfg(task, config)
    library = str(library or task_cfg.motion_library)
    lib = MotionLibrary(library)
    clips, flagged = usable_clips(lib, [] if include_flagged else task_cfg.exclude_flags)
    left_out = [{"clip": Path(lib.sources[c]).stem, "why": why} for c, why in flagged.items()]
    subset = subset if subset is not None else task_cfg.categories
    fail = EVAL_FAIL_ERROR_M if fail_error_m is None else fail_error_m
    trained = task_cfg.max_error
    worlds = default_eval_worlds(device, len(clips)) if worlds is None else min(worlds, len(clips))
    cfg, tcfg = worlds_for_clips(cfg, task_cfg, library, clips, worlds, max_error=fail)
    loaded = load_policy(task, cfg, tcfg, device, checkpoint, scripted=reference_pd_policy, teacher=teacher)
    rows = evaluate_clips(loaded.env, loaded.policy, clips, record)
    summary = summarise_by_category(rows, subset, trained if trained < fail else None)
    if repeats > 1:
        runs = [rows] + [evaluate_clips(loaded.env, perturbed(loaded.policy, action_noise, seed=r), clips)
                         for r in range(1, repeats)]  # fmt: skip
        summary["repeats"] = summarise_repeats(runs, subset, action_noise)
    return {"library": library, "worlds": worlds, "fail_error_m": fail, "training_error_m": trained, **summary,
            "left_out": left_out, "per_clip": rows}  # fmt: skip
