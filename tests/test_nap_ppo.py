"""PPO with the bound loss and the LayerNorm MLP: the loss's formula by hand, coefficient 0 reproducing rsl-rl's
PPO update bit for bit, the bound pulling an out-of-box mean back, and the network's layer layout."""

from __future__ import annotations

import copy

import pytest
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from nap_newton.rl.models import LayerNormMLPModel
from nap_newton.rl.ppo import BoundPPO, bound_loss

ENVS, STEPS, OBS, ACT = 8, 6, 5, 3


def test_bound_loss_by_hand():
    mean = torch.tensor([[1.5, -0.2, 1.0], [-3.0, 0.9, -1.0]])
    # row 0: (1.5 - 1)^2 = 0.25; row 1: (-3 + 1)^2 = 4; +-1 exactly and inside cost nothing; mean over rows
    assert bound_loss(mean).item() == pytest.approx(2.125)
    assert bound_loss(torch.full((4, 3), 0.999)).item() == 0.0
    assert bound_loss(torch.tensor([[2.5]]), bound=2.0).item() == pytest.approx(0.25)


def _obs(n: int = ENVS) -> TensorDict:
    return TensorDict({"policy": torch.randn(n, OBS)}, batch_size=[n])


def _models(mean_bias: float = 0.0):
    obs = _obs()
    groups = {"actor": ["policy"], "critic": ["policy"]}
    dist = {"class_name": "GaussianDistribution", "init_std": 0.37, "learn_std": False}
    actor = LayerNormMLPModel(obs, groups, "actor", ACT, [16, 8, 8], "swish", True, dist)
    critic = LayerNormMLPModel(obs, groups, "critic", 1, [16, 8, 8], "swish", True)
    with torch.no_grad():
        actor.mlp[-1].bias.fill_(mean_bias)
    return actor, critic


def _fill_and_update(alg: PPO, seed: int) -> dict[str, float]:
    """The same rollout (seeded) into ``alg``'s storage, returns, and one update (mini-batches seeded too)."""
    torch.manual_seed(seed)
    for _ in range(STEPS):
        obs = _obs()
        alg.act(obs)
        alg.process_env_step(obs, torch.randn(ENVS), torch.zeros(ENVS, dtype=torch.long), {})
    alg.compute_returns(_obs())
    torch.manual_seed(seed + 1)
    return alg.update()


def _alg(cls, actor, critic, lr: float = 1e-3, **kw):
    storage = RolloutStorage("rl", ENVS, STEPS, _obs(), [ACT], "cpu")
    return cls(
        copy.deepcopy(actor), copy.deepcopy(critic), storage, num_learning_epochs=2, num_mini_batches=2,
        learning_rate=lr, schedule="fixed", use_clipped_value_loss=False, value_loss_coef=5.0,
        entropy_coef=0.0, max_grad_norm=50.0, **kw,
    )  # fmt: skip


def _params(alg: PPO) -> list[torch.Tensor]:
    return [p.detach().clone() for net in (alg.actor, alg.critic) for p in net.parameters()]


def test_coefficient_zero_is_the_parents_update_bit_for_bit():
    actor, critic = _models(mean_bias=2.0)  # outside the box, so a nonzero coefficient would matter
    parent = _alg(PPO, actor, critic)
    ours = _alg(BoundPPO, actor, critic, bound_loss_coef=0.0)
    lp = _fill_and_update(parent, seed=3)
    lo = _fill_and_update(ours, seed=3)
    for a, b in zip(_params(parent), _params(ours), strict=True):
        assert torch.equal(a, b)
    assert lo["surrogate"] == lp["surrogate"] and lo["value"] == lp["value"]
    assert lo["bound"] > 1.0  # reported even at coefficient 0 (the mean sits near 2.0 on every dim)


def test_bound_loss_pulls_the_mean_back_into_the_box():
    actor, critic = _models(mean_bias=2.0)
    parent = _alg(PPO, actor, critic, lr=0.05)  # 4 Adam steps of ~0.05 each
    ours = _alg(BoundPPO, actor, critic, lr=0.05, bound_loss_coef=10.0)
    _fill_and_update(parent, seed=5)
    _fill_and_update(ours, seed=5)
    obs = _obs(64)
    with torch.no_grad():
        excess_parent = bound_loss(parent.actor(obs)).item()
        excess_ours = bound_loss(ours.actor(obs)).item()
    assert excess_ours < 0.8 * excess_parent


def test_layernorm_mlp_layout():
    """Linear -> SiLU, then LayerNorm before each hidden-to-hidden Linear, then the output Linear."""
    actor, _ = _models()
    names = [type(m).__name__ for m in actor.mlp]
    assert names == ["Linear", "SiLU", "LayerNorm", "Linear", "SiLU", "LayerNorm", "Linear", "SiLU", "Linear"]
    shapes = [(m.in_features, m.out_features) for m in actor.mlp if isinstance(m, torch.nn.Linear)]
    assert shapes == [(OBS, 16), (16, 8), (8, 8), (8, ACT)]
    assert [m.normalized_shape for m in actor.mlp if isinstance(m, torch.nn.LayerNorm)] == [(16,), (8,)]


def test_bound_keys_need_bound_ppo(tmp_path):
    """The bound loss's keys belong to the bound_ppo algorithm: under plain ppo they are unknown keys, named."""
    from nap_newton.compose import load_train_cfg
    from nap_newton.config import ConfigError

    path = tmp_path / "bad.yaml"
    path.write_text("base: " + str(load_train_cfg.__globals__["CONFIG_DIR"] / "stand.yaml") + "\n"
                    "algorithm:\n  bound_loss_coef: 10.0\n")  # fmt: skip
    with pytest.raises(ConfigError, match=r"unknown config key 'algorithm\.bound_loss_coef'; valid keys here: .*gamma"):
        load_train_cfg("stand", path)


def test_paper_ppo_settings_are_the_nap_defaults():
    from nap_newton.compose import load_train_cfg
    from nap_newton.rl.runner import rsl_dict

    cfg, _ = load_train_cfg("goal")
    cfg.num_envs = 4096
    d = rsl_dict(cfg)["algorithm"]
    assert d["class_name"] == "nap_newton.rl.ppo:BoundPPO"
    paper = {
        "learning_rate": 2e-5, "schedule": "fixed", "gamma": 0.99, "lam": 0.95, "clip_param": 0.2,
        "num_learning_epochs": 8, "value_loss_coef": 5.0, "bound_loss_coef": 10.0, "action_bound": 1.0,
        "entropy_coef": 0.0, "max_grad_norm": 50.0, "use_clipped_value_loss": False,
        "num_mini_batches": 4096 * 32 // 4096,
    }  # fmt: skip
    assert {k: d[k] for k in paper} == paper
    assert cfg.runner.num_steps_per_env == 32
    assert cfg.actor.hidden_dims == [2048, 1024, 512] and cfg.actor.activation == "swish"
    assert cfg.actor.distribution_cfg.init_std == 0.37 and not cfg.actor.distribution_cfg.learn_std


def test_mini_batch_size_splits_training_and_not_evaluation():
    """The paper's 4096 samples a mini-batch: 4096 worlds x 32 steps are 32 mini-batches, 16 worlds (512 samples,
    a CPU run) one; 1000 worlds (32 000 samples) cannot be split for training, and an evaluation at 1000 worlds,
    which makes no update, is not refused for it (the chain's far-goal evaluation plays 1000 episodes at once)."""
    from nap_newton.compose import for_inference, load_train_cfg
    from nap_newton.config import ConfigError
    from nap_newton.rl.runner import rsl_dict

    cfg, _ = load_train_cfg("goal")
    for worlds, minibatches in ((4096, 32), (8192, 64), (16, 1)):
        cfg.num_envs = worlds
        assert rsl_dict(cfg)["algorithm"]["num_mini_batches"] == minibatches
    cfg.num_envs = 1000
    with pytest.raises(ConfigError, match="1000 x 32 = 32000"):
        rsl_dict(cfg)
    acting = for_inference(cfg)
    assert acting.algorithm.mini_batch_size is None and cfg.algorithm.mini_batch_size == 4096
    assert rsl_dict(acting)["algorithm"]["num_mini_batches"] == cfg.algorithm.num_mini_batches


def test_return_normalizer_divides_by_the_std_of_every_return_seen():
    """Two worlds, gamma 0.5, rewards (1, 3) then (1, 3) with world 1's episode ending at the first step:
    returns step 1: (1, 3); step 2: (0.5 + 1, 0 + 3) = (1.5, 3). Population std of {1, 3, 1.5, 3} by hand:
    mean 2.125, squared deviations 1.265625, 0.765625, 0.390625, 0.765625 -> var 0.796875, std 0.892679."""
    import math

    from nap_newton.rl.vecenv import ReturnNormalizer

    norm = ReturnNormalizer(2, gamma=0.5, device="cpu", warmup=3)
    first = norm(torch.tensor([1.0, 3.0]), torch.tensor([False, True]))
    torch.testing.assert_close(first, torch.tensor([1.0, 3.0]))  # 2 returns seen < warmup: unscaled
    second = norm(torch.tensor([1.0, 3.0]), torch.tensor([False, False]))
    std = math.sqrt(0.796875)
    assert norm.std == pytest.approx(std, rel=1e-9) and std == pytest.approx(0.892679, abs=1e-6)
    torch.testing.assert_close(second, torch.tensor([1.0, 3.0]) / std)


def test_reward_normalization_trains_and_its_statistics_resume(tmp_path):
    from nap_newton.cli.train import main as train_main
    from nap_newton.compose import load_train_cfg

    root = load_train_cfg.__globals__["CONFIG_DIR"]
    cfg = tmp_path / "s.yaml"
    cfg.write_text(f"base: {root / 'stand.yaml'}\nreward_normalization: true\nrunner:\n  num_steps_per_env: 4\n"
                   "  save_interval: 1\n")  # fmt: skip
    run = tmp_path / "run"
    args = ["--task", "stand", "--config", str(cfg), "--num-envs", "2", "--run-dir", str(run)]
    assert train_main([*args, "--max-iterations", "2"]) == 0
    saved = torch.load(run / "model_1.pt", weights_only=False)["reward_normalizer"]
    assert saved["count"] == 2 * 2 * 4  # worlds x iterations x steps: every return seen
    assert train_main([*args, "--max-iterations", "1", "--resume", str(run)]) == 0
    again = torch.load(run / "model_2.pt", weights_only=False)["reward_normalizer"]
    assert again["count"] == 3 * 2 * 4  # continued, not restarted
