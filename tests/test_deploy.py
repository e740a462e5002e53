"""The exported controller (issue 30): onnxruntime reproduces the training-time NaP layer's latents and PD targets
for the same observation, history and noise, and the standalone player runs on the exported files alone, without
importing rsl-rl."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

ort = pytest.importorskip("onnxruntime")
ROOT = Path(__file__).resolve().parents[1]


def _export(task: str, prior_setup: dict, tmp: Path) -> dict:
    """A NaP policy for ``task`` trained one iteration on the tests' tiny prior (k = 4, full-sequence sampling, to
    keep the export short), exported."""
    from nap_newton.cli.export_controller import main as export_main
    from nap_newton.cli.train import main as train_main

    cfg = tmp / "nap.yaml"
    cfg.write_text(f"base: {ROOT / f'rsl_configs/nap_{task}.yaml'}\naction:\n  prior: {prior_setup['prior']}\n"
                   f"  latent: {prior_setup['latent']}\n  chunk: 4\n  schedule: full_sequence\n"
                   "runner:\n  num_steps_per_env: 2\n"
                   "actor:\n  hidden_dims: [32, 32]\ncritic:\n  hidden_dims: [32]\n")  # fmt: skip
    run = tmp / "run"
    assert train_main(["--task", task, "--config", str(cfg), "--num-envs", "2", "--max-iterations", "1",
                       "--run-dir", str(run)]) == 0  # fmt: skip
    out = tmp / "exported"
    assert export_main(["--task", task, "--config", str(cfg), "--checkpoint", str(run), "--out", str(out)]) == 0
    return {"cfg": cfg, "run": run, "out": out}


@pytest.fixture(scope="module")
def exported(prior_setup, tmp_path_factory):
    """The far goal's exported controller (``_export``)."""
    return _export("goal", prior_setup, tmp_path_factory.mktemp("deploy"))


def test_onnxruntime_gives_the_training_time_layers_actions(exported):
    """The NaP layer in a real scene (one world, after one chunk, so the history is real) against the exported
    graphs fed the same observation and history: the same latents and the same PD targets."""
    from nap_newton.compose import load_policy, load_train_cfg
    from nap_newton.prior.tokens import FRAME_DIM

    cfg, tcfg = load_train_cfg("goal", exported["cfg"])
    cfg.num_envs = 1
    loaded = load_policy("goal", cfg, tcfg, "cpu", exported["run"] / "model_0.pt")
    policy, env = loaded.policy, loaded.env
    layer, fe = env.layer, env.frame_env
    obs = env.observations()
    with torch.inference_mode():
        env.step(policy(obs))  # fills the 4-frame history with real frames
        obs = env.observations()
        hist = layer.hist
        frames = torch.cat([hist[k] for k in ("z", "root_pos", "root_rot", "root_lin_vel", "root_ang_vel",
                                               "dof_pos", "dof_vel")], -1)  # fmt: skip
        assert frames.shape == (1, 4, FRAME_DIM)
        layer.begin_chunk(policy(obs), fe)
        want_z = layer.latents.numpy()
        want_pd = layer.frame_targets(0, fe).numpy()
        real = layer.count.clamp(max=4).numpy()
    chunk = ort.InferenceSession(str(exported["out"] / "chunk.onnx"), providers=["CPUExecutionProvider"])
    decoder = ort.InferenceSession(str(exported["out"] / "decoder.onnx"), providers=["CPUExecutionProvider"])
    got_z = chunk.run(None, {"obs": obs["policy"].numpy(), "history": frames.numpy(), "real_frames": real})[0]
    np.testing.assert_allclose(got_z, want_z, atol=2e-5, rtol=0)
    got_pd = decoder.run(None, {"proprio": fe.proprioception().numpy(), "z": got_z[:, 0]})[0]
    np.testing.assert_allclose(got_pd, want_pd, atol=2e-4, rtol=0)  # radians
    # an episode's first chunk: no real frame (the stale history is ignored; mean tokens stand in)
    with torch.inference_mode():
        layer.reset(torch.tensor([0]), fe)
        layer.begin_chunk(policy(obs), fe)
    first = chunk.run(
        None, {"obs": obs["policy"].numpy(), "history": frames.numpy(), "real_frames": np.zeros(1, np.int64)}
    )[0]
    np.testing.assert_allclose(first, layer.latents.numpy(), atol=2e-5, rtol=0)
    assert not np.allclose(first, got_z, atol=1e-3)  # and it is not the chunk the real history gave
    layout = json.loads((exported["out"] / "controller.json").read_text())
    assert layout["chunk"] == 4 and layout["history"] == 4 and layout["schedule"] == "full_sequence"
    assert layout["onnxruntime_max_abs_difference"]["latents"] < 1e-4


def test_the_standalone_player_needs_no_rsl_rl(exported):
    """The player walks the exported controller through a waypoint with rsl-rl made unimportable."""
    argv = ["--controller", str(exported["out"]), "--seconds", "0.5", "--waypoints", "1,0"]
    code = ("import sys; sys.modules['rsl_rl'] = None; sys.modules['tensordict'] = None; "
            f"from nap_newton.cli.play_exported import main; sys.exit(main({argv!r}))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "[play] goal: 15 frames in" in r.stdout


def test_a_trained_controller_is_benchmarked_as_exported(exported, tmp_path):
    """``bench_inference --controller`` times what export_controller.py wrote: its chunk and schedule, named by the
    policy and prior it was exported from (the tests' prior is the tiny preset); another task is refused."""
    import shutil

    from nap_newton.cli.bench_inference import controller_row
    from nap_newton.cli.bench_inference import main as bench_main
    from nap_newton.paths import file_id

    out, md = tmp_path / "inference.json", tmp_path / "benchmarks.md"
    argv = ["--controller", str(exported["out"]), "--repeats", "1", "--loop-seconds", "1"]
    assert bench_main([*argv, "--json", str(out), "--markdown", str(md)]) == 0
    (row,) = json.loads(out.read_text())
    layout = json.loads((exported["out"] / "controller.json").read_text())
    policy, prior = Path(layout["policy"]["file"]), Path(layout["prior"]["file"])
    assert row["method"] == f"NaP k=4 full_sequence, onnxruntime (exported {policy})"
    assert row["weights"] == f"trained (policy {file_id(policy)}, prior {file_id(prior)})"
    assert row["prior"].startswith("tiny (") and row["batch"] == 1
    assert f"| {row['method']} | 1 |" in md.read_text()
    other = tmp_path / "velocity"
    shutil.copytree(exported["out"], other)
    (other / "controller.json").write_text(json.dumps({**layout, "task": "velocity"}))
    with pytest.raises(ValueError, match="a 'velocity' controller"):
        controller_row(other, 1, 1.0, 1)


def test_a_velocity_controller_plays_timed_commands_from_its_layout(prior_setup, tmp_path, capsys):
    """controller.json carries the training environment and task settings; the player rebuilds the velocity task
    from them and steers it by timed commands. A flag that steers another task is refused by name."""
    from nap_newton.cli.play_exported import main as play_main
    from nap_newton.deploy.player import ExportedController, player_env

    out = _export("velocity", prior_setup, tmp_path)["out"]
    layout = json.loads((out / "controller.json").read_text())
    assert layout["obs_dim"] == 362 and layout["env"]["episode_length_s"] == 6.6666667  # nap_velocity.yaml
    assert "num_envs" not in layout["env"]["scene"] and layout["task_cfg"]["change_every_s"] == [2.0, 4.0]
    fe = player_env(ExportedController(out), 1.0)
    assert type(fe.task).__name__ == "VelocityTask" and fe.task.cfg.change_every_s == (2.0, 4.0)
    assert fe.cfg.episode_length_s == 2.0  # the play's length (1 s) and a second more
    capsys.readouterr()
    assert play_main(["--controller", str(out), "--seconds", "0.4", "--velocities", "0:1,0 0.2:0,1"]) == 0
    printed = capsys.readouterr().out
    assert "[play] velocity: 12 frames in" in printed and "velocity_error" in printed
    assert play_main(["--controller", str(out), "--waypoints", "1,0"]) == 2
    assert "--waypoints steers a goal controller; this one is for velocity" in capsys.readouterr().err
    assert play_main(["--controller", str(out), "--seconds", "0.4", "--tile", "stairs_up:1"]) == 2
    assert "but this environment is flat ground (no env.terrain)" in capsys.readouterr().err


def test_a_partial_benchmark_run_replaces_its_rows_and_keeps_the_rest():
    """Re-measuring a few methods (``bench_inference --methods``) must not drop the other rows of the device: the
    measured rows replace theirs in place, a new method goes after its family."""
    from nap_newton.cli.bench_inference import merge_rows

    def row(method: str, ms: float, prior: str = "paper") -> dict:
        return {"device": "CPU", "prior": prior, "batch": 1, "method": method, "ms_per_decision": ms}

    old = [row("NaP k=8", 1.0), row("guidance 1", 2.0), row("guidance 4", 3.0), row("raw PPO", 4.0),
           row("NaP k=8", 5.0, "small")]  # fmt: skip
    new = [row("guidance 20", 9.0), row("NaP k=8", 7.0)]
    merged = [(r["prior"], r["method"], r["ms_per_decision"]) for r in merge_rows(old, new)]
    assert merged == [("paper", "NaP k=8", 7.0), ("paper", "guidance 1", 2.0), ("paper", "guidance 4", 3.0),
                      ("paper", "guidance 20", 9.0), ("paper", "raw PPO", 4.0), ("small", "NaP k=8", 5.0)]  # fmt: skip
    assert merge_rows([], new) == new


def test_benchmark_timings_are_medians_of_the_timed_calls_after_the_warm_ups(monkeypatch):
    """The shared timer (nap_newton/timing.py) skips its warm-up calls and reports the median, not the mean: calls
    lasting 100 (warm-up), 40, 1 and 30 ms give 30 ms (the mean would be 23.7, with the warm-up timed 40)."""
    from nap_newton import timing

    clock, durations = [0.0], iter([0.100, 0.040, 0.001, 0.030])

    def call() -> None:
        clock[0] += next(durations)

    monkeypatch.setattr(timing.time, "perf_counter", lambda: clock[0])
    assert timing.median_ms(call, "cpu", repeats=3, warmup=1) == pytest.approx(30.0)
    with pytest.raises(ValueError, match="repeats must be >= 1"):
        timing.median_ms(call, "cpu", repeats=0)


@pytest.mark.parametrize("task", ["goal", "reach", "velocity", "sit"])
def test_the_layout_describes_each_tasks_real_observation(task):
    """controller.json's words for the policy's input fit the task's real observation (358 + 3, 3, 4 and 8, the
    tasks' docstrings); a width other than the described one is refused, not written down."""
    from nap_newton.cli.export_controller import obs_layout
    from nap_newton.envs.base import EnvCfg, FrameEnv
    from nap_newton.envs.registry import get_task
    from nap_newton.sim.scene import SceneCfg

    entry = get_task(task)
    scene = SceneCfg(num_envs=1, device="cpu", use_graph=False, nconmax=160)  # the sofa needs 150
    fe = FrameEnv(EnvCfg(scene=scene), entry.task_cls, entry.cfg_cls())
    width = int(fe.observations()["policy"].shape[-1])
    assert width == 358 + {"goal": 3, "reach": 3, "velocity": 4, "sit": 8}[task]
    assert obs_layout(task, {"policy": width}).startswith("proprioception (358")
    with pytest.raises(RuntimeError, match="differ from the layout"):
        obs_layout(task, {"policy": width + 1})


def test_a_task_of_ones_own_is_described_by_its_width(monkeypatch):
    """A registered task without ``obs_words`` still exports; its inputs are named by their width and method."""
    from nap_newton.cli.export_controller import obs_layout
    from nap_newton.envs import registry
    from nap_newton.envs.tasks.goal import GoalCfg, GoalTask

    class MineTask(GoalTask):
        obs_words = None

    monkeypatch.setitem(registry.TASKS, "mine", registry.TaskEntry(MineTask, GoalCfg, "nap_goal.yaml"))
    assert obs_layout("mine", {"proprio": 358, "task": 7}) == (
        "proprioception (358, docs/state_layouts.md), then the task's inputs (7, MineTask.task_obs)"
    )
