"""Tests of the probe environments in :mod:`lrpg.toy_envs`."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lrpg.toy_envs import LavaCorridor


@pytest.mark.parametrize("observation", ["onehot", "xy"])
def test_passes_gymnasium_checker(observation: str) -> None:
    check_env(LavaCorridor(observation=observation), skip_render_check=True)


def test_optimal_policy_returns_one_and_wrong_moves_are_lava() -> None:
    env = LavaCorridor()
    obs, info = env.reset(seed=0)
    total, steps, terminated = 0.0, 0, False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(env.correct_actions[info["cell"]])
        total += reward
        steps += 1
        assert not truncated and not info["lava"]
    assert steps == len(env.path) == 8
    assert total == pytest.approx(1.0)
    assert obs.argmax() == env.n_cells - 1
    env.reset()
    _, reward, terminated, _, info = env.step(LavaCorridor.DOWN)  # the first move is R
    assert (reward, terminated, info["lava"]) == (0.0, True, True)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(LavaCorridor.RIGHT)


def test_xy_coordinates_follow_the_path() -> None:
    env = LavaCorridor(path="RDDRUR", observation="xy")
    assert env.cells.tolist() == [[0, 0], [1, 0], [1, 1], [1, 2], [2, 2], [2, 1], [3, 1]]
    obs, _ = env.reset()
    assert obs.tolist() == [0.0, 0.0]
    assert env.step(LavaCorridor.RIGHT)[0].tolist() == [1.0, 0.0]
    assert env.observation_space.contains(obs)


def test_render_ansi() -> None:
    env = LavaCorridor(path="RD", render_mode="ansi")
    env.reset()
    assert env.render() == "A.\n~G"
    env.step(LavaCorridor.UP)
    assert env.render() == "X.\n~G"
    assert LavaCorridor().render() is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"path": ""}, "path"),
        ({"path": "RLX"}, "path"),
        ({"path": "RUD"}, "back"),
        ({"observation": "image"}, "observation"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LavaCorridor(**kwargs)


def test_registered_id_and_invalid_action() -> None:
    env = gym.make("lrpg/LavaCorridor-v0", path="RR")
    obs, _ = env.reset(seed=1)
    assert obs.shape == (3,)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(np.int64(5))


def test_module_doctests() -> None:
    import doctest

    import lrpg.toy_envs

    result = doctest.testmod(lrpg.toy_envs, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
