"""The seams NaP builds on: action layers chosen by name in YAML, tasks that judge their own success and add
static geometry, one owner of paths and world counts, and the generic evaluation loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp

from conftest import stand_cfg
from nap_newton.actions.identity import IdentityCfg, IdentityLayer
from nap_newton.actions.registry import layer_config
from nap_newton.compose import load_train_cfg, make_env
from nap_newton.config import ConfigError
from nap_newton.envs.base import FOOT_IDS, FrameEnv
from nap_newton.envs.chunked import ChunkedEnv
from nap_newton.envs.tasks.stand import StandTask
from nap_newton.eval.episodes import JerkMeter, jerk, run_episodes
from nap_newton.eval.policies import zero_policy


def _write(tmp_path, text: str):
    path = tmp_path / "variant.yaml"
    path.write_text(f"base: {load_train_cfg.__globals__['CONFIG_DIR'] / 'stand.yaml'}\n{text}")
    return path


def test_action_layer_chosen_by_name_in_yaml(tmp_path):
    cfg, _ = load_train_cfg("stand", _write(tmp_path, "action:\n  name: identity\n  chunk: 3\n"))
    acfg = layer_config(cfg.action)
    assert type(acfg) is IdentityCfg and acfg.chunk == 3
    cfg.num_envs = 2
    env = make_env("stand", cfg, stand_cfg()[1], "cpu")
    assert isinstance(env.layer, IdentityLayer) and env.chunk == 3 and env.max_episode_length == 100  # 300 / 3


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "action:\n  name: warp_drive\n",
            "unknown action layer 'warp_drive'; valid layers: guidance, identity, latent, nap",
        ),
        ("action:\n  name: identity\n  ddim_steps: 5\n", "unknown config key 'action.ddim_steps'"),
        ("action:\n  chunk: 0\n", "action.chunk: 0 is out of range (must be >= 1)"),
        ("env:\n  scene:\n    num_envs: 8\n", "env.scene.num_envs is not set here; it comes from the top-level"),
        ("env:\n  scene:\n    device: cuda\n", "env.scene.device is not set here; it comes from --device"),
        ("chunk: 4\n", "unknown config key 'chunk'"),  # the old loose key moved under action:
    ],
)
def test_bad_action_and_duplicate_keys_are_named(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=r"variant\.yaml") as e:
        load_train_cfg("stand", path)
    assert message in str(e.value)


class _NeverSucceeds(StandTask):
    """Stand, judged by a rule no episode meets: success must come from the task, not from the time-out."""

    def success(self, env_ids, failed):
        return torch.zeros_like(failed)

    def metrics(self, env_ids):
        return {"pelvis_height": self.scene.root_pos[env_ids, 2]}


def _short_stand(task_cls, n: int = 3, seconds: float = 0.2) -> ChunkedEnv:
    cfg, tcfg = stand_cfg(num_envs=n, push_velocity=0.0, pose_noise=0.0, tilt_noise=0.0)
    scene = dataclasses.replace(cfg.env.scene, num_envs=n, device="cpu")
    fe = FrameEnv(dataclasses.replace(cfg.env, scene=scene, episode_length_s=seconds), task_cls, tcfg)
    return ChunkedEnv(fe, IdentityLayer(IdentityCfg(), n, "cpu"))


def test_success_is_counted_by_the_tasks_own_rule():
    """Six-frame stand episodes from the default pose all time out; stand calls that success, the subclass
    calls it failure, and its per-episode metric (pelvis height at the end, about 0.93 m) is averaged."""
    plain = run_episodes(_short_stand(StandTask), zero_policy(_short_stand(StandTask)), 6, progress=False)
    assert plain["success_rate"] == 1.0 and plain["failed"] == 0 and plain["episodes"] == 6
    env = _short_stand(_NeverSucceeds)
    judged = run_episodes(env, zero_policy(env), 6, progress=False)
    assert judged["success_rate"] == 0.0 and judged["failed"] == 0
    assert judged["mean_length_s"] == pytest.approx(0.2)
    assert 0.85 < judged["metrics"]["pelvis_height"] < 1.0


class _BoxTask(StandTask):
    """Stand with a 0.6 x 0.6 x 0.5 m box at x = 3 m in every world (body -1: static, shared by the worlds)."""

    @classmethod
    def add_static(cls, cfg, builder, num_envs):
        builder.add_shape_box(-1, xform=wp.transform((3.0, 0.0, 0.25), wp.quat_identity()), hx=0.3, hy=0.3, hz=0.25)


def test_task_adds_a_static_box_to_every_world_and_it_collides():
    """Dropped feet-first from 0.1 m above the box top, every world's feet come to rest on the box (z ~ 0.5 m);
    without the box they fall to the ground plane."""
    rest = []
    for task_cls in (_BoxTask, StandTask):
        env = _short_stand(task_cls, n=3, seconds=10.0)
        fe = env.frame_env
        ids = torch.arange(3)
        pose = fe.scene.default_joint_q[:3]
        root = torch.tensor([[3.0, 0.0, pose[0, 2].item() + 0.6]]).repeat(3, 1)
        fe.scene.reset(ids, root, pose[:, 3:7], pose[:, 7:])
        for _ in range(12):  # 0.4 s
            fe.step_frame(torch.zeros(3, 69))
        rest.append(fe.scene.body_pos[:, list(FOOT_IDS), 2].min(dim=1).values)
    on_box, on_ground = rest
    assert (on_box > 0.45).all() and (on_box < 0.6).all(), on_box
    assert (on_ground < 0.1).all(), on_ground


def test_jerk_meter_equals_jerk_of_the_recorded_positions():
    """The running per-world meter gives the spec's jerk of the same frames (numpy, from recorded positions),
    and a world that stops living stops contributing."""
    env = _short_stand(StandTask, n=2, seconds=10.0)
    fe = env.frame_env
    meter = JerkMeter(fe)
    pos = [fe.scene.body_pos.clone()]
    gen = torch.Generator().manual_seed(0)
    for i in range(8):
        fe.step_frame((torch.rand(2, 69, generator=gen) - 0.5) * 0.4)
        alive = torch.tensor([True, i < 5])
        meter.observe(fe, alive)
        pos.append(fe.scene.body_pos.clone())
    got = meter.take(torch.arange(2))
    p = torch.stack(pos).numpy()
    assert got[0].item() == pytest.approx(jerk(p[:, 0], 30.0), rel=1e-5)
    assert got[1].item() == pytest.approx(jerk(p[:6, 1], 30.0), rel=1e-5)  # reset state + 5 lived frames
    assert np.isfinite(got.numpy()).all() and got[0] > 0
