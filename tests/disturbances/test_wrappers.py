"""NoisyObservation: doctest, spaces, seeding from env.np_random, untouched dynamics."""

from __future__ import annotations

import doctest

import gymnasium as gym
import minigrid  # noqa: F401
import numpy as np
import pytest
from minigrid.wrappers import ImgObsWrapper

import lrpg.disturbances.noise
import lrpg.disturbances.wrappers
from lrpg.disturbances import GaussianNoise, KLAttack, MatrixKernel, NoisyObservation, UniformNoise


@pytest.mark.parametrize("module", [lrpg.disturbances.wrappers, lrpg.disturbances.noise])
def test_doctests(module) -> None:
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def minigrid_env(env_id: str = "MiniGrid-Dynamic-Obstacles-6x6-v0") -> gym.Env:
    return ImgObsWrapper(gym.make(env_id))


def test_observation_space_becomes_float32_and_obs_stay_within_it() -> None:
    env = NoisyObservation(minigrid_env(), UniformNoise(2.0))
    assert env.observation_space.dtype == np.float32
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    clean = env.unwrapped.gen_obs()["image"]
    assert np.abs(obs - clean).max() <= 2.0 and np.abs(obs - clean).max() > 1.0


def test_same_seed_same_noise_other_seed_other_noise() -> None:
    env = NoisyObservation(gym.make("CartPole-v1"), GaussianNoise(0.5))

    def episode(seed: int) -> np.ndarray:
        obs = [env.reset(seed=seed)[0]]
        for action in (0, 1, 1, 0):
            obs.append(env.step(action)[0])
        return np.array(obs)

    np.testing.assert_array_equal(episode(0), episode(0))
    assert not np.array_equal(episode(0), episode(1))


def test_wrapped_dynamics_are_those_of_the_unwrapped_env() -> None:
    """The noise stream is a jumped copy of env.np_random, so the env's own stream is never
    consumed: slippery FrozenLake (whose moves are drawn from env.np_random) under the identity
    kernel walks exactly the same states as the unwrapped env, over several resets."""
    plain = gym.make("FrozenLake-v1", is_slippery=True)
    noisy = NoisyObservation(gym.make("FrozenLake-v1", is_slippery=True), MatrixKernel(np.eye(16)))
    rng = np.random.default_rng(0)
    for episode in range(5):
        seed = 11 if episode == 0 else None
        assert plain.reset(seed=seed)[0] == noisy.reset(seed=seed)[0]
        for _ in range(20):
            action = int(rng.integers(4))
            obs_a, _, term_a, trunc_a, _ = plain.step(action)
            obs_b, _, term_b, trunc_b, _ = noisy.step(action)
            assert (obs_a, term_a, trunc_a) == (obs_b, term_b, trunc_b)
            state_a = plain.unwrapped.np_random.bit_generator.state
            assert noisy.unwrapped.np_random.bit_generator.state == state_a
            if term_a or trunc_a:
                break


def test_matrix_kernel_on_a_discrete_env() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    T = np.full((16, 16), 1 / 16)
    noisy = NoisyObservation(env, MatrixKernel(T))
    assert noisy.observation_space == env.observation_space
    seen = {noisy.reset(seed=s)[0] for s in range(200)}
    assert len(seen) == 16  # uniform kernel: every state is observed from the start state


def test_attacks_and_non_kernels_are_rejected() -> None:
    with pytest.raises(ValueError, match="needs the policy"):
        NoisyObservation(gym.make("CartPole-v1"), KLAttack(0.5))
    with pytest.raises(ValueError, match="Perturbation"):
        NoisyObservation(gym.make("CartPole-v1"), lambda x: x)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ImgObsWrapper"):
        NoisyObservation(gym.make("MiniGrid-LavaGapS6-v0"), UniformNoise(1.0))
