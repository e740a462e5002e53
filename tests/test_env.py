"""The frame env, the chunked action interface and the rsl-rl VecEnv contract."""

from __future__ import annotations

import contextlib
import dataclasses
import math

import pytest
import torch
from tensordict import TensorDict

from conftest import stand_cfg
from nap_newton.actions.identity import IdentityCfg, IdentityLayer
from nap_newton.compose import build_env
from nap_newton.envs.chunked import ChunkedEnv, chunk_weights
from nap_newton.eval.episodes import run_episodes
from nap_newton.humanoid import spec


def identity(chunk: int, n: int = 4) -> IdentityLayer:
    return IdentityLayer(IdentityCfg(chunk=chunk), n, "cpu")


@pytest.fixture(scope="module")
def vec():
    cfg, tcfg = stand_cfg(num_envs=4, push_velocity=0.0)
    cfg.env = dataclasses.replace(cfg.env, episode_length_s=0.2)  # 6 frames: time-outs come quickly
    return build_env("stand", cfg, tcfg, "cpu")


def test_vecenv_contract(vec):
    obs = vec.get_observations()
    assert isinstance(obs, TensorDict) and set(obs.keys()) == {"policy", "critic"}
    assert obs["policy"].shape == (4, 358) and obs["policy"].dtype == torch.float32
    assert vec.num_actions == 69 and vec.num_envs == 4 and vec.max_episode_length == 6
    _obs2, rew, done, extras = vec.step(torch.zeros(4, 69))
    assert rew.shape == (4,) and rew.dtype == torch.float32
    assert done.shape == (4,) and done.dtype == torch.long
    assert extras["time_outs"].shape == (4,) and extras["time_outs"].dtype == torch.bool


def test_observations_are_clones(vec):
    obs = vec.get_observations()
    kept = obs["policy"].clone()
    scene = vec.unwrapped.frame_env.scene
    assert obs["policy"].data_ptr() != scene.body_q.data_ptr()
    vec.step(torch.zeros(4, 69))
    torch.testing.assert_close(obs["policy"], kept)  # a later step does not write into what we hold
    assert not torch.equal(vec.get_observations()["policy"], kept)


def test_time_outs_and_auto_reset(vec):
    vec.unwrapped.frame_env.reset(torch.arange(4))
    outs = [vec.step(torch.zeros(4, 69)) for _ in range(6)]
    _, _, done, extras = outs[-1]
    for _, _, d, _ in outs[:-1]:
        assert not d.any()  # nobody falls from a near-standing pose in 0.2 s with zero targets
    assert done.all() and extras["time_outs"].all()
    assert "/episode/length_s" in extras["log"]
    assert (vec.unwrapped.frame_env.frame_count == 0).all()  # auto-reset at the chunk end
    assert (vec.episode_length_buf == 0).all()


def test_rollout_under_inference_mode(vec):
    """rsl-rl collects rollouts under torch.inference_mode(); the env must keep working outside it after,
    also when its very first step ran inside it."""
    fresh = ChunkedEnv(vec.unwrapped.frame_env, identity(1))
    with torch.inference_mode():
        fresh.step(torch.zeros(4, 69))
    fresh.step(torch.zeros(4, 69))
    with torch.inference_mode():
        for _ in range(8):
            vec.step(torch.zeros(4, 69))
    obs, *_ = vec.step(torch.zeros(4, 69))
    obs["policy"].add_(1.0)  # a normal tensor: writable outside inference mode


def test_fall_termination_fires(vec):
    fe = vec.unwrapped.frame_env
    fe.reset(torch.arange(4))
    low = torch.tensor([[0.0, 0.0, 0.12]])  # pelvis below 0.15 m
    kneeling = torch.tensor([[0.0, 0.0, 0.5]])  # pelvis above 0.15 m, but the knees are on the ground
    upright = torch.tensor([[0.0, 0.0, 0.0, 1.0]])
    fe.scene.reset(torch.tensor([0]), low, upright, torch.zeros(1, 69))
    fe.scene.reset(torch.tensor([1]), kneeling, upright, torch.zeros(1, 69))
    assert fe.fallen().tolist() == [True, True, False, False]
    fe.cfg.termination.contact = False
    try:
        assert fe.fallen().tolist() == [True, False, False, False]  # only the height rule is left
    finally:
        fe.cfg.termination.contact = True
    out = fe.step_frame(torch.zeros(4, 69))  # the frame step judges with the same rule
    assert out.terminated[1] and not out.terminated[2:].any()


@contextlib.contextmanager
def _frame_rewards(fe):
    """Collect every frame's reward that the chunked env sees, by spying on the frame step."""
    seen: list[torch.Tensor] = []
    real_step = fe.step_frame

    def spy(targets):
        out = real_step(targets)
        seen.append(out.reward.clone())
        return out

    fe.step_frame = spy
    try:
        yield seen
    finally:
        del fe.step_frame


class _Recorder(IdentityLayer):
    def __init__(self, chunk: int) -> None:
        super().__init__(IdentityCfg(chunk=chunk), 4, "cpu")
        self.seen: list[torch.Tensor] = []

    def observe_frame(self, env, alive):
        self.seen.append(env.scene.root_pos.clone())


def test_chunk_of_four_gives_discounted_sum_of_frame_rewards(vec):
    """gamma is per MDP step; frame i of a k = 4 chunk is weighted gamma ** (i / 4): for gamma 0.9 the weights are
    1, 0.9740037, 0.9486833, 0.9240211 (worked out by hand)."""
    fe = vec.unwrapped.frame_env
    fe.reset(torch.arange(4))
    layer = _Recorder(chunk=4)
    chunked = ChunkedEnv(fe, layer, gamma=0.9)
    with _frame_rewards(fe) as frame_rewards:
        out = chunked.step(torch.zeros(4, spec.NUM_DOFS))
    assert len(frame_rewards) == 4 and len(layer.seen) == 4  # four frames, each state handed back
    weights = (1.0, 0.9740037, 0.9486833, 0.9240211)
    expect = sum(w * r for w, r in zip(weights, frame_rewards, strict=True))
    torch.testing.assert_close(out.reward, expect)
    assert not out.done.any()


def test_discount_across_chunks_matches_the_per_frame_discount():
    """With gamma 0.99 per chunk of k = 4 frames, a reward of 1 every frame is worth the same whether summed per
    frame at 0.99 ** (1/4) = 0.9974906 (1 / (1 - 0.9974906) = 398.497) or per chunk: chunk reward 3.984969,
    discounted by PPO's 0.99 per step (3.984969 / 0.01). The paper's choice (0.99 per frame inside the chunk)
    would give 3.940399 / 0.01 = 394.04 instead."""
    weights = chunk_weights(0.99, 4)
    assert weights == pytest.approx([1.0, 0.9974906, 0.9949874, 0.9924906], abs=1e-7)
    chunk_reward = sum(weights)
    assert chunk_reward == pytest.approx(3.984969, abs=1e-6)
    across = sum(0.99**t * chunk_reward for t in range(20000))
    assert across == pytest.approx(398.497, abs=1e-3)


def test_ppo_discounts_each_chunk_by_the_configured_gamma():
    from nap_newton.rl.runner import make_runner

    cfg, tcfg = stand_cfg(num_envs=2)
    cfg.action = {"name": "identity", "chunk": 4}
    cfg.algorithm.gamma = 0.97
    vec4 = build_env("stand", cfg, tcfg, "cpu")
    assert vec4.unwrapped.chunk == 4 and vec4.unwrapped.gamma == 0.97
    assert make_runner(vec4, cfg, None, "cpu").alg.gamma == 0.97  # one value: PPO's per-step discount


def test_chunk_stops_accumulating_at_termination(vec):
    fe = vec.unwrapped.frame_env
    fe.reset(torch.arange(4))
    fe.scene.reset(
        torch.tensor([2]), torch.tensor([[0.0, 0.0, 0.12]]), torch.tensor([[0.0, 0.0, 0.0, 1.0]]), torch.zeros(1, 69)
    )
    chunked = ChunkedEnv(fe, identity(4), gamma=0.9)
    with _frame_rewards(fe) as first:
        out = chunked.step(torch.zeros(4, spec.NUM_DOFS))
    assert out.done.tolist() == [False, False, True, False] and not out.time_out[2]
    torch.testing.assert_close(out.reward[2], first[0][2])  # only the frame it terminated in counts
    assert float(out.log["/episode/length_s"]) == pytest.approx(1 / 30)  # ended in its first frame
    assert fe.frame_count[2] == 0  # reset at the chunk's end


@pytest.mark.parametrize("plant", ["nan", "fast"])
def test_diverged_world_fails_is_reset_and_never_reaches_the_policy(vec, plant):
    """A world the solver loses (NaN here, or hinges spinning at 1000 rad/s) ends that frame as a failure with
    reward 0, is counted in /episode/diverged, and the observations handed on are finite in every world; the
    other worlds go on untouched."""
    fe = vec.unwrapped.frame_env
    fe.reset(torch.arange(4))
    fe.scene.joint_qd[2, 6:] = float("nan") if plant == "nan" else 1000.0
    obs, rew, done, extras = vec.step(torch.zeros(4, 69))
    assert done.tolist() == [0, 0, 1, 0] and not extras["time_outs"].any()
    assert rew[2] == 0.0 and torch.isfinite(rew).all() and (rew[[0, 1, 3]] > 0).all()
    log = extras["log"]
    assert float(log["/episode/diverged"]) == 1.0 and float(log["/episode/fell"]) == 1.0
    assert all(torch.isfinite(v).all() for v in obs.values())
    assert torch.isfinite(fe.scene.body_qd).all() and int(fe.frame_count[2]) == 0  # reset to a fresh episode
    _, rew, done, _ = vec.step(torch.zeros(4, 69))
    assert not done.any() and torch.isfinite(rew).all()  # the reset world steps normally again


def test_a_contact_overflow_ends_every_episode_and_the_training_log_says_so(vec, monkeypatch):
    """A pooled contact buffer that overflows flags every world (BROADPHASE, test_sim): each episode ends that frame
    as diverged, and train()'s progress line names the frames lost, the kind and the fix (on 12-21 the far goal
    trained for 70 iterations with most of its frames in overflow, the log silent). A world's own constraint buffer
    (NEFC, bit 1) flags that world alone: only its episode ends, and the fix named is njmax. A solver stopped at its
    iteration limit (ITERATIONS, LS_ITERATIONS: the only kinds the 2026-12-22 distillation logged) loses nothing: the
    episode goes on and the log says so apart. Planted for a step."""
    from types import SimpleNamespace

    from nap_newton.eval.episodes import run_episodes
    from nap_newton.rl.runner import _overflow_note

    fe = vec.unwrapped.frame_env
    fe.reset(torch.arange(4))
    vec.step(torch.zeros(4, 69))
    fe.take_overflow_count()  # start counting here
    runner = SimpleNamespace(env=vec)
    assert _overflow_note(runner) == ""  # nothing overflowed: the progress line is as before
    vec.step(torch.zeros(4, 69))
    monkeypatch.setattr(fe.scene, "overflow_bits", lambda: torch.full((4,), 4, dtype=torch.int32))
    _, rew, done, extras = vec.step(torch.zeros(4, 69))
    assert done.tolist() == [1, 1, 1, 1] and (rew == 0).all()
    assert float(extras["log"]["/episode/diverged"]) == 1.0
    assert _overflow_note(runner) == (
        "; the solver overflowed (BROADPHASE) in 1 of 2 frames, 4 world-frames of 8 (160 contacts a world): those "
        "worlds' episodes ended there as diverged; raise env.scene.nconmax"
    )
    assert fe.take_overflow_count().frames == 0  # the note took the count
    stats = run_episodes(vec.unwrapped, lambda obs: torch.zeros(4, 69), 4, progress=False)  # an evaluation too
    assert (stats["diverged"], stats["contact_overflow_frames"]) == (4, 1)  # every episode ended on its 1st frame
    assert (stats["overflow_world_frames"], stats["overflow_kinds"]) == (4, ["BROADPHASE"])

    monkeypatch.setattr(fe.scene, "overflow_bits", lambda: torch.tensor([0, 1, 0, 0], dtype=torch.int32))
    fe.reset(torch.arange(4))
    _, _, done, _ = vec.step(torch.zeros(4, 69))
    assert done.tolist() == [0, 1, 0, 0]
    assert _overflow_note(runner) == (
        "; the solver overflowed (NEFC) in 1 of 1 frames, 1 world-frames of 4 (160 contacts a world): those "
        "worlds' episodes ended there as diverged; raise env.scene.njmax"
    )

    # a line search at its limit (mujoco-warp's LS_ITERATIONS, 1 << 10) in world 2 and a solver at its limit
    # (ITERATIONS, 1 << 9) in world 3 lose no contacts: the episodes go on, the log says so apart
    monkeypatch.setattr(fe.scene, "overflow_bits", lambda: torch.tensor([0, 0, 1024, 512], dtype=torch.int32))
    _, rew, done, _ = vec.step(torch.zeros(4, 69))
    assert done.tolist() == [0, 0, 0, 0] and (rew[2:] != 0).all()
    assert _overflow_note(runner) == (
        "; the solver stopped at its iteration limit (ITERATIONS, LS_ITERATIONS) in 1 of 1 frames, 2 world-frames of "
        "4: those steps stand, less converged (no contacts lost, no episode ended); raise env.scene.iterations or "
        "env.scene.ls_iterations to converge them"
    )
    # both at once in two worlds: the evaluation counts them apart (every episode ends on its first frame again)
    monkeypatch.setattr(fe.scene, "overflow_bits", lambda: torch.tensor([4 | 1024, 4, 4 | 512, 4], dtype=torch.int32))
    fe.reset(torch.arange(4))
    stats = run_episodes(vec.unwrapped, lambda obs: torch.zeros(4, 69), 4, progress=False)
    assert (stats["diverged"], stats["contact_overflow_frames"], stats["overflow_world_frames"]) == (4, 1, 4)
    assert (stats["unconverged_frames"], stats["unconverged_world_frames"]) == (1, 2)
    assert stats["overflow_kinds"] == ["BROADPHASE", "ITERATIONS", "LS_ITERATIONS"]


def test_episode_length_buf_is_in_chunks_and_the_frame_counter_in_frames():
    """rsl-rl reads and writes episode lengths in MDP steps; with k = 4 a length of 3 steps is 12 frames."""
    cfg, tcfg = stand_cfg(num_envs=2)
    cfg.action = {"name": "identity", "chunk": 4}
    vec4 = build_env("stand", cfg, tcfg, "cpu")
    vec4.episode_length_buf = torch.tensor([3, 5])
    assert vec4.unwrapped.frame_env.frame_count.tolist() == [12, 20]
    assert vec4.episode_length_buf.tolist() == [3, 5]


def test_an_episode_ending_inside_a_chunk_is_counted_once_with_its_end_frame(monkeypatch):
    """Issue 27: 6-frame episodes in chunks of 4 frames end on the second frame of a chunk; world 1 starts with its
    pelvis below the fall height and fails on the first frame of the first chunk. Each episode is recorded once, at
    its own length (world 1: 1 frame, failed, then 6), and one world's reset leaves the other's counter alone."""
    from nap_newton.eval import episodes as E

    cfg, tcfg = stand_cfg(num_envs=2)
    tcfg.push_velocity = 0.0
    cfg.action = {"name": "identity", "chunk": 4}
    cfg.env.episode_length_s = 6 / 30
    env = build_env("stand", cfg, tcfg, "cpu").unwrapped
    s = env.frame_env.scene
    low = s.root_pos.clone()
    low[1, 2] = 0.1  # below the 0.15 m fall height
    ids = torch.arange(2)
    s.reset(ids, low, s.root_rot.clone(), s.dof_pos.clone())
    seen = []
    monkeypatch.setattr(E, "summarise_episodes", lambda records, n, wall: {"records": records})

    def zero(obs):
        seen.append(env.frame_env.frame_count.tolist())
        return torch.zeros(2, 69)

    out = E.run_episodes(env, zero, episodes=4, progress=False)
    got = sorted((r["world"], r["index"], round(r["length_s"] * 30), r["failed"], r["fell_reference"])
                 for r in out["records"])  # fmt: skip
    assert got == [(0, 0, 6, False, False), (0, 1, 6, False, False), (1, 0, 1, True, True), (1, 1, 6, False, False)]
    # frame counters before each chunk: world 1 restarts after chunk 1 while world 0 runs on, and so on
    assert seen[:4] == [[0, 0], [4, 0], [0, 4], [4, 0]]


def _upright_at(env, height: float) -> None:
    """Every world in the zero pose, upright, its pelvis origin ``height`` m above the ground."""
    s = env.scene
    ids = torch.arange(env.num_envs)
    pos = torch.zeros(env.num_envs, 3)
    pos[:, 2] = height
    rot = torch.tensor([[0.0, 0.0, 0.0, 1.0]]).repeat(env.num_envs, 1)
    s.reset(ids, pos, rot, torch.zeros(env.num_envs, s.dof_pos.shape[1]))


def test_the_two_fall_rules_on_poses_worked_out_from_the_body_table():
    """smpl_humanoid.md, zero pose upright: the knee capsules' lowest points lie 0.0914 + 0.3752 + 0.3184 + 0.0541 =
    0.8391 m (left) and 0.0905 + 0.3826 + 0.3187 + 0.0541 = 0.8459 m (right) below the pelvis origin. With the
    pelvis at 0.80 m both knees are in the ground (a non-foot contact) though the pelvis is far above 0.15 m; at
    0.95 m the lowest knee is 0.104 m up (no contact); at 0.10 m the pelvis is low. The NaP tasks' configs end
    episodes on the pelvis alone (``contact: false``), the reference on both."""
    cfg, tcfg = stand_cfg(num_envs=1)
    cfg.env.termination.contact = False
    env = build_env("stand", cfg, tcfg, "cpu").unwrapped.frame_env
    for height, low, contact in ((0.80, False, True), (0.95, False, False), (0.10, True, True)):
        _upright_at(env, height)
        assert (env.pelvis_low().item(), env.ground_contact().item()) == (low, contact), height
        assert env.fallen().item() == low  # the pelvis rule alone
    env.cfg.termination.contact = True
    _upright_at(env, 0.80)
    assert env.fallen().item()


def test_an_evaluation_counts_the_reference_fall_where_the_task_does_not_end_on_it():
    """World 1 starts on its back (pitched -90 deg about y, the pelvis origin 0.2 m up: the pelvis box's back and
    the chest capsule 0.11 m and 0.08 m above the ground) and drops onto it within the first 5 frames of its
    10-frame episode; world 0 stands. With the pelvis rule off (fall height 0) and ``contact: false`` neither
    episode ends early, and only world 1's meets the reference's rule: 1 of 2, success without it 0.5."""
    from nap_newton.eval.policies import zero_policy

    cfg, tcfg = stand_cfg(num_envs=2)
    tcfg.push_velocity = 0.0
    cfg.env.episode_length_s = 10 / 30
    cfg.env.termination.fall_height = 0.0
    cfg.env.termination.contact = False
    env = build_env("stand", cfg, tcfg, "cpu").unwrapped
    s = env.frame_env.scene
    pos, rot = s.root_pos.clone(), s.root_rot.clone()
    pos[1, 2] = 0.2
    rot[1] = torch.tensor([0.0, -math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])  # xyzw
    s.reset(torch.tensor([1]), pos[1:], rot[1:], s.dof_pos[1:].clone())
    out = run_episodes(env, zero_policy(env), episodes=2, progress=False)
    assert (out["failed"], out["fell_reference"]) == (0, 1)
    assert (out["success_rate"], out["success_rate_no_reference_fall"]) == (1.0, 0.5)
