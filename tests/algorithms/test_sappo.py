"""SA-PPO: bit-for-bit PPO with kappa = 0 or before the warm-up, the eps ramp, lower KL under
attack than PPO, save/load, VecNormalize and the progress bar."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from lrpg.algorithms.sappo import SAPPO, authors_sa_loss, default_attack_eps
from lrpg.disturbances import KLAttack, policy_kl
from lrpg.envs import make_vec_env as lrpg_make_vec_env
from lrpg.lexicographic import LexicographicConfig
from lrpg.toy_envs import LavaCorridor
from sb3_testing import RolloutSnapshots, assert_same_params, states_equal

SMALL = dict(
    n_steps=64,
    batch_size=64,
    n_epochs=2,
    policy_kwargs=dict(net_arch=[16, 16]),
    seed=1,
    device="cpu",
)


def _cartpole(n_envs: int = 2):
    return make_vec_env("CartPole-v1", n_envs=n_envs, seed=0)


def test_kappa_zero_is_ppo_bit_for_bit() -> None:
    upstream = PPO("MlpPolicy", _cartpole(), **SMALL).learn(512)
    ours = SAPPO(
        "MlpPolicy", _cartpole(), kappa=0.0, attack_eps=0.5, warmup_fraction=0.0, **SMALL
    ).learn(512)
    assert_same_params(upstream, ours)


def test_regulariser_changes_the_parameters_only_after_the_warmup() -> None:
    # 4 rollouts of 128 steps; the warm-up covers num_timesteps <= 256, i.e. the first two updates
    upstream_trace, ours_trace = RolloutSnapshots(), RolloutSnapshots()
    PPO("MlpPolicy", _cartpole(), **SMALL).learn(512, callback=upstream_trace)
    ours = SAPPO("MlpPolicy", _cartpole(), kappa=1.0, attack_eps=0.5, warmup_fraction=0.5, **SMALL)
    ours.learn(512, callback=ours_trace)
    assert len(upstream_trace.states) == len(ours_trace.states) == 4
    for before in range(3):  # the initial parameters and those after the two warm-up updates
        assert states_equal(upstream_trace.states[before], ours_trace.states[before]), before
    assert not states_equal(upstream_trace.states[3], ours_trace.states[3])
    assert ours.logger.name_to_value["train/sa_weight"] == 1.0
    assert ours.logger.name_to_value["train/sa_kl"] > 0.0


def test_warmup_one_is_ppo_bit_for_bit() -> None:
    upstream = PPO("MlpPolicy", _cartpole(), **SMALL).learn(256)
    ours = SAPPO(
        "MlpPolicy", _cartpole(), kappa=2.0, attack_eps=0.5, warmup_fraction=1.0, **SMALL
    ).learn(256)
    assert_same_params(upstream, ours)


def test_eps_ramp_is_linear_after_the_warmup() -> None:
    model = SAPPO(
        "MlpPolicy",
        _cartpole(),
        attack_eps=2.0,
        warmup_fraction=0.25,
        eps_ramp_fraction=0.5,
        **SMALL,
    )
    model._total_timesteps = 1000
    expected = {0: 0.0, 250: 0.0, 375: 0.5, 500: 1.0, 750: 2.0, 1000: 2.0}
    for t, eps in expected.items():
        model.num_timesteps = t
        assert model.current_attack_eps() == pytest.approx(eps), t
    assert model.make_attack().eps == pytest.approx(2.0)
    no_ramp = SAPPO("MlpPolicy", _cartpole(), attack_eps=2.0, **SMALL)
    no_ramp._total_timesteps, no_ramp.num_timesteps = 1000, 0
    assert no_ramp.current_attack_eps() == 2.0


def _kl_under_attack(model, eps: float) -> float:
    """Mean KL(pi(x) || pi(x_adv)) over the corridor's cells, for a fixed attack draw."""
    n_cells = model.observation_space.shape[0]
    obs = th.as_tensor(np.eye(n_cells, dtype=np.float32)[:-1])  # every cell but the goal
    x_adv = KLAttack(eps, steps=10).perturb(
        obs, policy=model.policy, generator=th.Generator().manual_seed(1)
    )
    with th.no_grad():
        return policy_kl(model.policy, obs, x_adv).mean().item()


def test_sappo_lowers_the_kl_under_attack_compared_with_ppo() -> None:
    """Pass bar: after 4000 steps on LavaCorridor (one-hot positions, eps = 0.5, L2 SGLD attack),
    SA-PPO's KL under attack is below half of PPO's (measured: 0.14 against 0.94)."""
    kwargs = dict(
        SMALL, n_epochs=4, learning_rate=3e-3, policy_kwargs=dict(net_arch=[32, 32]), seed=0
    )
    ppo = PPO("MlpPolicy", make_vec_env(LavaCorridor, n_envs=4, seed=0), **kwargs).learn(4000)
    sappo = SAPPO(
        "MlpPolicy",
        make_vec_env(LavaCorridor, n_envs=4, seed=0),
        kappa=1.0,
        attack_eps=0.5,
        **kwargs,
    ).learn(4000)
    assert _kl_under_attack(sappo, 0.5) < 0.5 * _kl_under_attack(ppo, 0.5)


def test_save_load_predict_and_settings(tmp_path) -> None:
    model = SAPPO(
        "MlpPolicy",
        _cartpole(),
        kappa=0.1,
        attack_eps=0.3,
        attack_steps=3,
        attack_norm="linf",
        attack_method="pgd",
        warmup_fraction=0.0,
        eps_ramp_fraction=0.2,
        sa_loss="authors",
        **SMALL,
    ).learn(128)
    path = tmp_path / "sappo.zip"
    model.save(path)
    loaded = SAPPO.load(path, device="cpu")
    obs = np.random.default_rng(0).normal(size=(32, 4)).astype(np.float32)
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    assert_same_params(model, loaded)
    for name in (
        "kappa",
        "attack_eps",
        "attack_steps",
        "attack_norm",
        "attack_method",
        "eps_ramp_fraction",
        "sa_loss",
    ):
        assert getattr(loaded, name) == getattr(model, name), name
    assert loaded.warmup_fraction == 0.0
    loaded.set_env(_cartpole())
    loaded.learn(128, reset_num_timesteps=False)
    assert loaded.logger.name_to_value["train/sa_weight"] == 0.1


def test_vecnormalize_progress_bar_and_the_paper_noise_bound() -> None:
    venv = VecNormalize(_cartpole(), norm_reward=False)
    model = SAPPO("MlpPolicy", venv, kappa=1.0, attack_eps=0.2, warmup_fraction=0.0, **SMALL)
    model.learn(128, progress_bar=True)
    assert model.logger.name_to_value["train/sa_eps"] == pytest.approx(0.2)
    # attack_eps=None: the paper's uniform bound of the environment (LavaGap: 2)
    lavagap = lrpg_make_vec_env("MiniGrid-LavaGapS6-v0", n_envs=1)
    assert default_attack_eps(lavagap) == 2.0
    with pytest.raises(ValueError, match="attack_eps"):
        SAPPO("MlpPolicy", _cartpole(), **SMALL)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(kappa=-1.0), "kappa"),
        (dict(attack_eps=0.0), "attack_eps"),
        (dict(attack_eps=1.0, eps_ramp_fraction=1.5), "eps_ramp_fraction"),
        (dict(attack_eps=1.0, attack_norm="l3"), "norm"),
        (dict(attack_eps=1.0, attack_method="fgsm"), "method"),
        (dict(attack_eps=1.0, warmup_fraction=2.0), "warmup_fraction"),
        (dict(attack_eps=1.0, sa_loss="KL"), "sa_loss must be one of"),
    ],
)
def test_rejects_bad_settings(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        SAPPO("MlpPolicy", _cartpole(), **kwargs, **SMALL)


_RAMP_MODEL: dict[str, SAPPO] = {}


@settings(max_examples=60, deadline=None)
@given(
    warmup=st.floats(0.0, 1.0),
    ramp=st.floats(0.0, 1.0),
    total=st.integers(1, 10**7),
    eps=st.floats(1e-3, 10.0),
    fractions=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=6),
)
def test_eps_ramp_properties(warmup, ramp, total, eps, fractions) -> None:
    """0 <= eps_t <= attack_eps, non-decreasing in t, 0 up to the warm-up's end and attack_eps
    from (warmup + ramp) * T on."""
    if "m" not in _RAMP_MODEL:
        _RAMP_MODEL["m"] = SAPPO("MlpPolicy", _cartpole(1), attack_eps=1.0, **SMALL)
    model = _RAMP_MODEL["m"]
    model.attack_eps, model.eps_ramp_fraction, model._total_timesteps = eps, ramp, total
    model.lexicographic_state.config = model.lexicographic = LexicographicConfig(
        warmup_fraction=warmup
    )
    values = []
    for t in sorted(int(f * total) for f in fractions):
        model.num_timesteps = t
        value = model.current_attack_eps()
        assert 0.0 <= value <= eps
        if ramp > 0 and t <= warmup * total:
            assert value == 0.0
        # from (warmup + ramp) * T on, written as the ramp's own progress >= 1 (with a ramp of
        # 1e-93, ``warmup + ramp`` rounds to ``warmup`` while the progress is still 0)
        if ramp == 0.0 or t - warmup * total >= ramp * total:
            assert value == pytest.approx(eps)
        values.append(value)
    assert values == sorted(values)


def test_same_seed_same_parameters_with_the_attack_on() -> None:
    """The attack draws from the model's seeded generator: two runs agree bit for bit."""
    runs = [
        SAPPO("MlpPolicy", _cartpole(), attack_eps=0.5, warmup_fraction=0.0, **SMALL).learn(256)
        for _ in range(2)
    ]
    assert_same_params(*runs)


class _LogitsPolicy:
    """A policy whose action distribution is ``Categorical(logits=obs)``."""

    def action_distributions(self, obs: th.Tensor) -> list:
        return [th.distributions.Categorical(logits=obs)]


def test_the_authors_term_by_hand() -> None:
    """p(x) = (1/2, 1/2), p(x_adv) = (1/4, 3/4): mean over the two actions of
    1/2 (log 1/2 - 1/4) and 1/2 (log 1/2 - 3/4) = (log(1/2) - 1/2) / 2."""
    x = th.log(th.tensor([[0.5, 0.5]]))
    x_adv = th.log(th.tensor([[0.25, 0.75]]))
    value = authors_sa_loss(_LogitsPolicy(), x, x_adv)
    assert value.item() == pytest.approx((np.log(0.5) - 0.5) / 2, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 9), actions=st.integers(2, 8))
def test_the_authors_term_is_their_kldivloss_call(seed: int, n: int, actions: int) -> None:
    """``torch.nn.KLDivLoss()(pi(x_adv), pi(x))`` as ``SAPPOAgent.sa_loss`` calls it
    (probabilities as the input, reduction 'mean'), and its gradient reaches x_adv's side only."""
    generator = th.Generator().manual_seed(seed)
    x = th.randn(n, actions, generator=generator, requires_grad=True)
    x_adv = th.randn(n, actions, generator=generator, requires_grad=True)
    ours = authors_sa_loss(_LogitsPolicy(), x, x_adv)
    with pytest.warns(UserWarning, match="reduction: 'mean'"):  # torch's note on the 'mean'
        theirs = th.nn.KLDivLoss()(th.softmax(x_adv, -1), th.softmax(x, -1).detach())
    th.testing.assert_close(ours, theirs, rtol=1e-5, atol=1e-7)
    ours.backward()
    assert x.grad is None or not x.grad.any()
    assert x_adv.grad is not None and x_adv.grad.abs().sum() > 0


def test_the_authors_term_trains_and_needs_discrete_actions() -> None:
    model = SAPPO(
        "MlpPolicy", _cartpole(), attack_eps=0.2, warmup_fraction=0.0, sa_loss="authors", **SMALL
    ).learn(128)
    # per sample, sum p log p >= -log |A| and p(x) . p(x_adv) is in (0, 1], so the mean over
    # samples and the |A| = 2 actions lies in [-(log 2 + 1) / 2, 0)
    assert -(np.log(2.0) + 1.0) / 2.0 <= model.logger.name_to_value["train/sa_kl"] < 0.0
    pendulum = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    with pytest.raises(ValueError, match="Discrete action space"):
        SAPPO("MlpPolicy", pendulum, attack_eps=0.2, sa_loss="authors", **SMALL)
