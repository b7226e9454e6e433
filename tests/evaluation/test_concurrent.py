"""evaluate_protocol: the same results as evaluate per condition, with merged attacks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from lrpg.disturbances import GaussianNoise, KLAttack, UniformNoise
from lrpg.evaluation import evaluate, evaluate_protocol


@pytest.fixture(scope="module")
def cartpole_ppo() -> PPO:
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=512, batch_size=128, seed=0, device="cpu")
    return model.learn(2048)


def make_vec(n: int) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make("CartPole-v1")] * n)


def test_every_condition_gets_the_same_episode_seeds_from_a_seeded_factory(cartpole_ppo) -> None:
    """A VecEnv made with ``seed=s`` passes ``s + k`` to slot ``k`` at its first reset; the
    protocol's own episode seeds must win, or the second condition's first wave would start
    from other episodes than the first's (common random numbers lost)."""
    from lrpg.envs import make_vec_env

    protocol = {"clean": None, "clean again": None, "T1": UniformNoise(0.5)}
    together = evaluate_protocol(
        cartpole_ppo,
        lambda n: make_vec_env("CartPole-v1", n_envs=n, seed=0),
        protocol,
        n_episodes=6,
        seed=100,
        envs_per_condition=3,
    )
    np.testing.assert_array_equal(together["clean"].lengths, together["clean again"].lengths)
    assert len(set(together["clean"].lengths.tolist())) > 1  # the episodes do differ
    alone = evaluate(
        cartpole_ppo,
        make_vec_env("CartPole-v1", n_envs=3, seed=0),
        UniformNoise(0.5),
        n_episodes=6,
        seed=100,
    )
    np.testing.assert_array_equal(together["T1"].lengths, alone.lengths)


def test_protocol_equals_evaluate_per_condition(cartpole_ppo) -> None:
    """Clean, noise and a single attack: identical returns and lengths to separate evaluate
    calls with n_envs equal to the group size (two waves of 3 for 5 episodes)."""
    protocol = {
        "clean": None,
        "T1": UniformNoise(0.5),
        "T2": GaussianNoise(0.3),
        "T_adv_1": KLAttack(1.0),
    }
    together = evaluate_protocol(
        cartpole_ppo, make_vec, protocol, n_episodes=5, seed=7, envs_per_condition=3
    )
    assert list(together) == list(protocol)
    for name, perturbation in protocol.items():
        alone = evaluate(cartpole_ppo, make_vec(3), perturbation, n_episodes=5, seed=7)
        np.testing.assert_array_equal(together[name].returns, alone.returns, err_msg=name)
        np.testing.assert_array_equal(together[name].lengths, alone.lengths, err_msg=name)
        assert together[name].perturbation == alone.perturbation
    assert len({tuple(r.lengths) for r in together.values()}) > 1  # the conditions differ


def test_attacks_differing_only_in_eps_share_one_call(cartpole_ppo, monkeypatch) -> None:
    calls: list[np.ndarray] = []
    original = KLAttack.perturb_radii

    def counting(self, obs, eps, policy=None, generator=None):
        calls.append(None if eps is None else eps.numpy().copy())
        return original(self, obs, eps, policy=policy, generator=generator)

    monkeypatch.setattr(KLAttack, "perturb_radii", counting)
    protocol = {"a": KLAttack(0.5), "b": KLAttack(1.0), "c": KLAttack(2.0)}
    results = evaluate_protocol(cartpole_ppo, make_vec(12), protocol, n_episodes=4, seed=0)
    longest = max(int(r.lengths.max()) for r in results.values())
    assert len(calls) == longest  # one merged attack call per step
    assert set(np.unique(calls[0]).tolist()) == {0.5, 1.0, 2.0}
    again = evaluate_protocol(cartpole_ppo, make_vec(12), protocol, n_episodes=4, seed=0)
    for name in protocol:
        np.testing.assert_array_equal(results[name].returns, again[name].returns)
    # larger radii hurt more (measured: mean lengths fall with eps)
    assert results["c"].mean <= results["a"].mean


def test_bad_arguments_raise(cartpole_ppo) -> None:
    with pytest.raises(ValueError, match="multiple"):
        evaluate_protocol(cartpole_ppo, make_vec(5), {"clean": None, "T1": UniformNoise(1.0)})
    with pytest.raises(ValueError, match="empty"):
        evaluate_protocol(cartpole_ppo, make_vec(2), {})
    with pytest.raises(ValueError, match="Perturbation"):
        evaluate_protocol(cartpole_ppo, make_vec(2), {"x": lambda o: o})


def test_one_loop_evaluate_is_a_protocol_of_one_condition(cartpole_ppo) -> None:
    """evaluate and evaluate_protocol are the same roll-out: one condition alone equals that
    condition in a one-condition protocol, attack included."""
    for perturbation in (None, UniformNoise(0.5), KLAttack(1.0)):
        alone = evaluate(cartpole_ppo, make_vec(3), perturbation, n_episodes=4, seed=3)
        protocol = evaluate_protocol(
            cartpole_ppo, make_vec(3), {"only": perturbation}, n_episodes=4, seed=3
        )
        np.testing.assert_array_equal(alone.returns, protocol["only"].returns)
        np.testing.assert_array_equal(alone.lengths, protocol["only"].lengths)


def test_several_conditions_need_per_slot_seeds(cartpole_ppo) -> None:
    """A VecEnv whose slots cannot be seeded one by one (not a DummyVecEnv) runs one condition
    (consecutive seeds, VecEnv.seed) but refuses several side by side, saying why."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([lambda: gym.make("CartPole-v1")] * 2, start_method="fork")
    try:
        alone = evaluate(cartpole_ppo, venv, n_episodes=2, seed=5)
        reference = evaluate(cartpole_ppo, make_vec(2), n_episodes=2, seed=5)
        np.testing.assert_array_equal(alone.returns, reference.returns)
        with pytest.raises(ValueError, match="DummyVecEnv"):
            evaluate_protocol(
                cartpole_ppo, venv, {"clean": None, "T1": UniformNoise(0.5)}, n_episodes=1
            )
    finally:
        venv.close()
