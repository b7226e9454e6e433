import doctest

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecNormalize

from lrpg import envs
from lrpg.envs import ScaledReward, make_env, make_vec_env, reward_scale_of
from lrpg.experiments.paper import MINIGRID_ENV_IDS


def test_doctests() -> None:
    assert doctest.testmod(envs, raise_on_error=True).attempted > 0


@pytest.mark.parametrize("env_id", MINIGRID_ENV_IDS)
def test_minigrid_observation_is_channel_first_float_symbolic_image(env_id: str) -> None:
    env = make_env(env_id)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (3, 7, 7) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    # the integers of MiniGrid's symbolic encoding, unchanged (not scaled like pixels)
    raw = env.unwrapped.gen_obs()["image"]
    np.testing.assert_array_equal(obs, raw.transpose(2, 0, 1).astype(np.float32))
    assert np.all(obs == np.round(obs)) and obs.max() <= 10


def test_lunar_lander_continuous_alias() -> None:
    env = make_env("LunarLanderContinuous")
    assert env.action_space.shape == (2,)
    assert env.observation_space.shape == (8,)


def test_vec_env_seeding_is_reproducible_and_normalize_wraps() -> None:
    a = make_vec_env("MiniGrid-LavaGapS6-v0", n_envs=2, seed=5)
    b = make_vec_env("MiniGrid-LavaGapS6-v0", n_envs=2, seed=5)
    np.testing.assert_array_equal(a.reset(), b.reset())
    assert a.num_envs == 2
    venv = make_vec_env("MountainCarContinuous-v0", n_envs=1, seed=0, normalize=True)
    assert isinstance(venv, VecNormalize)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"env_id": "NoSuchEnv-v9"}, "NoSuchEnv-v9"),
        ({"env_id": "CartPole-v1", "n_envs": 0}, "n_envs"),
    ],
)
def test_bad_input_is_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_vec_env(**kwargs)


def test_scaled_reward_scales_what_the_agent_sees_and_not_what_monitor_records(tmp_path) -> None:
    """Rewards times the scale at every step; Monitor's episode returns (below the wrapper) and
    its CSV stay in the task's units."""
    plain = make_vec_env("MiniGrid-Dynamic-Obstacles-6x6-v0", n_envs=4, seed=2)
    scaled = ScaledReward(
        make_vec_env(
            "MiniGrid-Dynamic-Obstacles-6x6-v0", n_envs=4, seed=2, monitor_dir=str(tmp_path)
        ),
        10.0,
    )
    assert (
        reward_scale_of(scaled) == 10.0 and reward_scale_of(plain) == reward_scale_of(None) == 1.0
    )
    np.testing.assert_array_equal(plain.reset(), scaled.reset())
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(60):
        actions = rng.integers(0, 3, size=4)
        _, plain_rewards, _, _ = plain.step(actions)
        _, rewards, _, infos = scaled.step(actions)
        np.testing.assert_array_equal(rewards, 10.0 * plain_rewards)
        assert rewards.dtype == plain_rewards.dtype
        episodes += [info["episode"]["r"] for info in infos if "episode" in info]
    assert episodes and all(-1.0 <= r <= 1.0 for r in episodes)
    assert any(r == -1.0 for r in episodes)  # a collision: -1 in the task's units, not -10
    scaled.close()
    written = [  # Monitor's CSVs: a JSON header line, then r,l,t per finished episode
        float(line.split(",")[0])
        for path in sorted(tmp_path.glob("*.monitor.csv"))
        for line in path.read_text().splitlines()[2:]
    ]
    assert sorted(written) == sorted(float(r) for r in episodes)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf"), "10"])
def test_scaled_reward_refuses_a_scale_that_is_not_a_positive_number(scale: object) -> None:
    with pytest.raises(ValueError, match="reward scale must be a finite number > 0"):
        ScaledReward(make_vec_env("MiniGrid-LavaGapS6-v0"), scale)  # type: ignore[arg-type]
