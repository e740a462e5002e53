"""docs/extending.md's three examples, taken from the page as written: each file is imported from its code block,
its registry line is added to the real registry, its YAML is loaded, and the result is trained or stepped. A
change to the registries or base classes that breaks the documented recipe fails here."""

from __future__ import annotations

import importlib.util
import math
import re
import sys
from pathlib import Path

import pytest
import torch

from nap_newton.paths import REPO_ROOT

DOC = REPO_ROOT / "docs" / "extending.md"


def _section(title: str) -> list[tuple[str, str]]:
    """The (language, code) blocks under the ``## title...`` heading of the page, in order."""
    text = DOC.read_text()
    part = text.split(f"\n## {title}", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```(\w+)\n(.*?)```", part, flags=re.S)


def _example(title: str, tmp_path: Path, stem: str, monkeypatch):
    """Import the section's file (as a module of its own, for this test), and return it with its registry line
    and its YAML."""
    (_, code), (_, line), (_, yaml_text) = _section(title)
    path = tmp_path / f"{stem}.py"
    path.write_text(code)
    spec = importlib.util.spec_from_file_location(f"doc_example_{stem}", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses resolve their annotations through it
    spec.loader.exec_module(module)
    return module, line.strip(), yaml_text.replace("base: stand.yaml", f"base: {REPO_ROOT / 'rsl_configs/stand.yaml'}")


def _register(registry: dict, line: str, namespace: dict, monkeypatch) -> str:
    """The documented ``"name": Entry(...),`` line as one more entry of ``registry`` (for this test only)."""
    entry = eval("{" + line + "}", namespace)  # the page's own registry line
    for key, value in entry.items():
        monkeypatch.setitem(registry, key, value)
    return next(iter(entry))


def _train_once(task: str, config: Path, run: Path) -> None:
    from nap_newton.cli.train import main as train_main

    args = ["--task", task, "--config", str(config), "--num-envs", "2", "--max-iterations", "1", "--run-dir", str(run)]
    assert train_main(args) == 0
    assert (run / "model_0.pt").is_file()


def _short(yaml_text: str) -> str:
    return yaml_text + "runner:\n  num_steps_per_env: 2\n  save_interval: 1\n"


def test_the_documented_task_registers_trains_and_rewards_rest_with_one(tmp_path, monkeypatch):
    from nap_newton.compose import load_train_cfg, make_env
    from nap_newton.envs import registry

    module, line, yaml_text = _example("A task", tmp_path, "still", monkeypatch)
    name = _register(registry.TASKS, line, {**vars(module), "TaskEntry": registry.TaskEntry}, monkeypatch)
    assert name == "still"
    cfg_path = tmp_path / "still.yaml"
    cfg_path.write_text(_short(yaml_text))
    cfg, task_cfg = load_train_cfg("still", cfg_path)
    assert type(task_cfg).__name__ == "StillCfg" and task_cfg.push_velocity == 0.0
    cfg.num_envs = 2
    env = make_env("still", cfg, task_cfg, "cpu")
    env.frame_env.reset(torch.arange(2))
    env.frame_env.scene.root_lin_vel[:] = 0.0  # at rest: exp(0) = 1 per world, the only term
    assert env.frame_env.task.reward() == {"still": pytest.approx(torch.ones(2))}
    env.frame_env.scene.root_lin_vel[:, 0] = 0.5  # 0.5 m/s forward: exp(-2 x 0.25) = 0.60653
    assert env.frame_env.task.reward()["still"].tolist() == pytest.approx([math.exp(-0.5)] * 2, rel=1e-6)
    _train_once("still", cfg_path, tmp_path / "run")


def test_the_documented_layer_scales_by_its_gain_and_trains(tmp_path, monkeypatch):
    from nap_newton.actions import registry
    from nap_newton.compose import load_train_cfg
    from nap_newton.config import ConfigError

    module, line, yaml_text = _example("An action layer", tmp_path, "damped", monkeypatch)
    _register(registry.LAYERS, line, {**vars(module), "LayerEntry": registry.LayerEntry}, monkeypatch)
    cfg_path = tmp_path / "damped.yaml"
    cfg_path.write_text(_short(yaml_text))
    cfg, _ = load_train_cfg("stand", cfg_path)
    layer_cfg = registry.layer_config(cfg.action)
    assert type(layer_cfg).__name__ == "DampedCfg" and layer_cfg.gain == 0.25
    layer = registry.get_layer("damped").layer_cls(layer_cfg, 1, "cpu")
    layer.begin_chunk(torch.ones(1, 69), None)
    # 0.25 x action 1 x scale: pi on every hinge, 5 rad on the knees' flexion (dofs 4 and 16, depth-first)
    want = torch.full((69,), 0.25 * math.pi)
    want[[4, 16]] = 0.25 * 5.0
    torch.testing.assert_close(layer.frame_targets(0, None)[0], want)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml_text.replace("gain: 0.25", "gain: 2.0"))
    with pytest.raises(ConfigError, match=r"action.gain: 2.0 is out of range"):
        load_train_cfg("stand", bad)
    _train_once("stand", cfg_path, tmp_path / "run")


def test_the_documented_algorithm_writes_one_step_updates_and_trains(tmp_path, monkeypatch):
    from nap_newton.compose import load_train_cfg
    from nap_newton.config import ConfigError
    from nap_newton.rl import registry
    from nap_newton.rl.runner import rsl_dict

    module, line, yaml_text = _example("An algorithm", tmp_path, "a2c", monkeypatch)
    _register(registry.ALGORITHMS, line, {**vars(module), "AlgorithmEntry": registry.AlgorithmEntry}, monkeypatch)
    cfg_path = tmp_path / "a2c.yaml"
    cfg_path.write_text(_short(yaml_text))
    cfg, _ = load_train_cfg("stand", cfg_path)
    assert type(cfg.algorithm).__name__ == "A2CCfg" and cfg.algorithm.learning_rate == 7e-4
    d = rsl_dict(cfg)["algorithm"]
    assert (d["class_name"], d["num_learning_epochs"], d["num_mini_batches"], d["gamma"]) == ("PPO", 1, 1, 0.99)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml_text + "  clip_param: 0.2\n")
    with pytest.raises(ConfigError, match=r"unknown config key 'algorithm.clip_param'; valid keys here: .*lam"):
        load_train_cfg("stand", bad)
    _train_once("stand", cfg_path, tmp_path / "run")
