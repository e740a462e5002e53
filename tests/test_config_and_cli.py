"""Configs reject what does not exist, naming it; scripts fail with the valid choices listed."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from nap_newton.compose import load_train_cfg
from nap_newton.config import ConfigError, from_dict, load
from nap_newton.envs.registry import get_task
from nap_newton.rl.config import TrainCfg

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_config_loads_typed():
    cfg, tcfg = load_train_cfg("stand")
    assert isinstance(cfg.env.scene.substeps, int) and cfg.env.scene.substeps == 4
    assert cfg.runner.obs_groups == {"actor": ["policy"], "critic": ["critic"]}
    assert tcfg.push_interval_s == (2.0, 4.0)


def test_unknown_key_names_key_and_lists_valid():
    with pytest.raises(ConfigError) as e:
        from_dict(TrainCfg, {"env": {"scene": {"substep": 4}}})
    msg = str(e.value)
    assert "env.scene.substep" in msg and "substeps" in msg and "nconmax" in msg


def test_wrong_type_is_named():
    with pytest.raises(ConfigError, match=r"num_envs: expected an integer"):
        from_dict(TrainCfg, {"num_envs": "many"})
    with pytest.raises(ConfigError, match=r"algorithm.learning_rate: expected a number"):
        from_dict(TrainCfg, {"algorithm": {"learning_rate": "fast"}})


def test_unknown_task_key_in_yaml(tmp_path):
    text = (ROOT / "rsl_configs/stand.yaml").read_text().replace("push_velocity:", "push_speed:")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_train_cfg("stand", path)
    assert str(path) in str(e.value) and "task.push_speed" in str(e.value) and "push_velocity" in str(e.value)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load(TrainCfg, tmp_path / "nope.yaml")
    (tmp_path / "x.yaml").write_text("a: [1, 2")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load(TrainCfg, tmp_path / "x.yaml")


def test_base_config_merges_and_names_errors(tmp_path):
    cfg, _ = load_train_cfg("stand", ROOT / "rsl_configs/stand_cpu_finetune.yaml")
    base, _ = load_train_cfg("stand")
    assert (cfg.num_envs, cfg.runner.save_interval, cfg.algorithm.desired_kl) == (64, 50, 0.005)
    # everything the variant does not name comes from the base, nested sections key by key
    # (values that differ from the dataclass defaults, so a lost base shows)
    assert cfg.runner.experiment_name == "stand" and cfg.actor.distribution_cfg.init_std == 0.02
    assert cfg.task == base.task and cfg.actor_output_init_scale == 0.01 and cfg.max_iterations == 50
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ConfigError, match="chain loops"):
        load(TrainCfg, tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("base: gone.yaml\n")
    with pytest.raises(ConfigError, match=r"gone.yaml \(the base of .*c.yaml\)"):
        load(TrainCfg, tmp_path / "c.yaml")
    (tmp_path / "d.yaml").write_text(f"base: {ROOT / 'rsl_configs/stand.yaml'}\nalgorithm:\n  desired_k: 0.1\n")
    with pytest.raises(ConfigError, match=r"algorithm\.desired_k.*desired_kl"):
        load(TrainCfg, tmp_path / "d.yaml")


def test_unknown_task_lists_valid():
    valid = "distill, goal, reach, sit, stand, track, velocity"
    with pytest.raises(ConfigError, match=rf"unknown task .sofa.; valid tasks: {valid}"):
        get_task("sofa")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "script",
    [
        "train.py",
        "play.py",
        "render.py",
        "generate_terrain.py",
        "bench_heightmap.py",
        "bench_sim.py",
        "build_motion_library.py",
        "motion_report.py",
        "eval_track.py",
        "export_checkpoint.py",
        "eval_latent.py",
        "collect_latent_dataset.py",
        "train_prior.py",
        "mutation_check.py",
        "eval_prior.py",
        "results_table.py",
        "chain.py",
        "bench_inference.py",
        "bench_update.py",
        "sweep_guidance.py",
        "export_controller.py",
        "play_exported.py",
        "soak_cli.py",
        "device/precompile_kernels.py",
    ],
)
def test_scripts_have_help(script):
    r = _run(f"scripts/{script}", "--help")
    assert r.returncode == 0 and "usage" in r.stdout.lower()


@pytest.mark.parametrize(
    "argv",
    [["chain.py", "--help"], ["train.py", "--help"], ["play.py", "--help"], ["train.py", "--task", "fly"],
     ["train.py", "--task", "stand", "--resume", "/no/such/run"]],
)  # fmt: skip
def test_help_and_refusals_do_not_wait_for_the_simulator(argv):
    """``--help``, an unknown task and a missing ``--resume`` import neither torch nor Warp nor Newton (~9 s here),
    which only the work needs: cli/errors.py looks CheckpointError up only once something failed, the task registry
    names its tasks by module, train.py checks the task and the resume path first."""
    code = (f"import runpy, sys; sys.argv = {['scripts/' + argv[0], *argv[1:]]!r}\n"
            f"try:\n    runpy.run_path('scripts/{argv[0]}', run_name='__main__')\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('torch', 'warp', 'newton') if m in sys.modules))")  # fmt: skip
    r = _run("-c", code)
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == "[]", r.stdout + r.stderr


def test_every_registered_task_resolves():
    """The registry's "module:Name" references name real classes (a typo would surface only when training)."""
    from nap_newton.envs.base import Task
    from nap_newton.envs.registry import TASKS

    for name, entry in TASKS.items():
        assert issubclass(entry.task_cls, Task) and dataclasses.is_dataclass(entry.cfg_cls), name
        assert (ROOT / "rsl_configs" / entry.config).is_file(), name
    assert TASKS["distill"].task_cls is TASKS["track"].task_cls
    assert [TASKS[n].task_cls.__name__ for n in ("stand", "goal", "sit")] == ["StandTask", "GoalTask", "SitTask"]


@pytest.mark.parametrize("script", sorted(str(p.relative_to(ROOT)) for p in (ROOT / "scripts").rglob("*.sh")))
def test_shell_scripts_have_help_and_do_nothing_else(script, tmp_path):
    """``--help`` prints the script's opening comment and exits before any work (installing, packing, training):
    run from a copy in an empty folder, where any work would fail or leave files."""
    lines = (ROOT / script).read_text().splitlines()
    header = lines[1 : next(i for i, ln in enumerate(lines) if i and not ln.startswith("#"))]
    copy = tmp_path / "scripts" / "device" / Path(script).name
    copy.parent.mkdir(parents=True)
    copy.write_text("\n".join(lines) + "\n")
    r = subprocess.run(["bash", str(copy), "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and r.stdout.splitlines() == header and len(header) >= 2
    assert {p.name for p in tmp_path.rglob("*")} == {"scripts", "device", Path(script).name}


def test_train_script_rejects_unknown_task_and_resume():
    r = _run("scripts/train.py", "--task", "fly")
    assert r.returncode == 2 and "valid tasks: distill, goal, reach, sit, stand, track, velocity" in r.stderr
    r = _run("scripts/train.py", "--task", "stand", "--resume", "/no/such/run")
    assert r.returncode == 2 and "no checkpoint or run directory" in r.stderr


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("runner:\n  save_interval: 0\n", "runner.save_interval: 0 is out of range (must be >= 1)"),
        ("runner:\n  save_interval: -5\n", "runner.save_interval: -5 is out of range (must be >= 1)"),
        ("env:\n  scene:\n    substeps: 0\n", "env.scene.substeps: 0 is out of range (must be >= 1)"),
        ("env:\n  episode_length_s: -1\n", "env.episode_length_s: -1.0 is out of range (must be > 0)"),
        ("algorithm:\n  num_mini_batches: 0\n", "algorithm.num_mini_batches: 0 is out of range (must be >= 1)"),
        ("algorithm:\n  gamma: 1.5\n", "algorithm.gamma: 1.5 is out of range (must be > 0 and <= 1)"),
        ("num_envs: 0\n", "num_envs: 0 is out of range (must be >= 1)"),
        ("actor:\n  hidden_dims: [256, 0]\n", "actor.hidden_dims[1]: 0 is out of range (must be >= 1)"),
        ("task:\n  push_velocity: -0.5\n", "task.push_velocity: -0.5 is out of range (must be >= 0)"),
        ("env:\n  scene:\n    cone: round\n", "env.scene.cone: 'round' is not one of: pyramidal, elliptic"),
        ("task:\n  pose: sitting\n", "task.pose: 'sitting' is not one of: rest, zero"),
        ("env:\n  scene:\n    humanoid:\n      friction: -1\n", "env.scene.humanoid.friction: -1.0 is out of range"),
    ],
)
def test_out_of_range_numbers_are_named_when_read(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"base: {ROOT / 'rsl_configs/stand.yaml'}\n{text}")
    with pytest.raises(ConfigError) as e:
        load_train_cfg("stand", path)
    assert message in str(e.value) and "bad.yaml" in str(e.value)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["scripts/train.py", "--task", "stand", "--num-envs", "0"], "argument --num-envs: must be >= 1, got 0"),
        (["scripts/train.py", "--task", "stand", "--max-iterations", "0"], "--max-iterations: must be >= 1, got 0"),
        (["scripts/train.py", "--task", "stand", "--max-minutes", "-1"], "--max-minutes: must be > 0, got -1"),
        (["scripts/play.py", "--task", "stand", "--policy", "zero", "--episodes", "0"], "--episodes: must be >= 1"),
        (
            ["scripts/generate_terrain.py", "--config", "terrains/flat.yaml", "--out", "X", "--mesh-stride", "0"],
            "--mesh-stride: must be >= 1, got 0",
        ),
    ],
)
def test_out_of_range_flags_fail_before_any_work(args, message):
    r = _run(*args)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert not (ROOT / "X").exists()


def test_precompiled_kernels_go_where_warp_looks_for_them():
    """Warp keeps a module's compiled files in the folder ``wp_<module>_<hash>`` of its versioned cache, and a
    module's name may hold dots (mujoco_warp._src.derivative): the archive of scripts/device/precompile_kernels.py
    puts each CUBIN, PTX and meta file there, and leaves the generated source out."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "device" / "precompile_kernels.py"
    spec = importlib.util.spec_from_file_location("precompile_kernels", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    stem = "wp_mujoco_warp._src.derivative_82b7ef7"
    assert mod.cache_name(f"{stem}.sm90.cubin", "1.19.0") == f"wcache/1.19.0/{stem}/{stem}.sm90.cubin"
    assert mod.cache_name(f"{stem}.sm75.ptx", "1.19.0") == f"wcache/1.19.0/{stem}/{stem}.sm75.ptx"
    assert mod.cache_name(f"{stem}.meta", "1.19.0") == f"wcache/1.19.0/{stem}/{stem}.meta"
    assert mod.cache_name(f"{stem}.cu", "1.19.0") is None
