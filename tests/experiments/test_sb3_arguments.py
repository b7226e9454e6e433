"""The hyperparameters a config may give are SB3's constructor arguments, read from the
classes' signatures; schedules and action noise have a plain-data form; objects are refused."""

from __future__ import annotations

import inspect
import re

import pytest
import stable_baselines3
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.sb3_arguments import (
    SET_BY_THE_RUN,
    accepted_hyperparams,
    build_schedule,
    constructor_arguments,
    parse_schedule,
)
from lrpg.experiments.train import build_model, make_train_env

LAVAGAP = "MiniGrid-LavaGapS6-v0"
MOUNTAINCAR = "MountainCarContinuous-v0"


def _built(method: str, env_id: str, overrides: list[str]):
    config = resolve_run_config(method, env_id, seed=0, preset="quick", overrides=overrides)
    env = make_train_env(config, None)
    try:
        return build_model(config, env)
    finally:
        env.close()


@pytest.mark.parametrize("algo", ["ppo", "a2c", "sac"])
def test_every_constructor_argument_is_known(algo):
    cls = {"ppo": stable_baselines3.PPO, "a2c": stable_baselines3.A2C, "sac": stable_baselines3.SAC}
    names = set(inspect.signature(cls[algo].__init__).parameters) - SET_BY_THE_RUN
    assert set(constructor_arguments(algo)) == names
    # the keys the hand-written tables missed
    expected = {"rollout_buffer_kwargs"} if algo != "sac" else {"replay_buffer_kwargs"}
    expected |= {"action_noise", "optimize_memory_usage"} if algo == "sac" else set()
    assert expected <= set(accepted_hyperparams(algo))


def test_buffer_kwargs_reach_sb3():
    model = _built(
        "sac", MOUNTAINCAR, ["sac:replay_buffer_kwargs={handle_timeout_termination: false}"]
    )
    assert model.replay_buffer.handle_timeout_termination is False
    model = _built(
        "ppo",
        LAVAGAP,
        [
            "n_steps=32",
            "batch_size=32",
            "n_envs=1",
            "ppo:rollout_buffer_kwargs={}",
            "n_timesteps=64",
        ],
    )
    assert model.rollout_buffer_kwargs == {}


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("rollout_buffer_class=RolloutBuffer", "'rollout_buffer_class' takes a Python object"),
        ("learning_rate=lin_", "a linear schedule 'lin_<initial value>'"),
        ("learning_rate=fast", "a linear schedule 'lin_<initial value>'"),
        ("learning_rate=lin_0", "must be a finite number > 0"),
        ("rollout_buffer_kwargs=[1]", "'rollout_buffer_kwargs' must be dict or null"),
        ("tensorboard_log=/tmp/x", "unknown key 'tensorboard_log'"),  # set by the run
    ],
)
def test_what_cannot_be_given_is_refused_by_name(override, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        resolve_run_config("ppo", LAVAGAP, seed=0, preset="quick", overrides=[override])


def test_a_linear_schedule_decays_to_zero():
    schedule = build_schedule("lin_7.3e-4")
    assert schedule(1.0) == pytest.approx(7.3e-4)
    assert schedule(0.5) == pytest.approx(3.65e-4)
    assert schedule(0.0) == 0.0
    assert parse_schedule("lin_0.5", "x") == 0.5


def test_a_schedule_reaches_the_model():
    model = _built("sac", MOUNTAINCAR, ["sac:learning_rate=lin_0.001", "sac:n_timesteps=1000"])
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    model = _built("ppo", LAVAGAP, ["clip_range=lin_0.2", "n_timesteps=64"])
    assert model.clip_range(0.5) == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("kind", "cls"),
    [("normal", NormalActionNoise), ("ornstein-uhlenbeck", OrnsteinUhlenbeckActionNoise)],
)
def test_action_noise_is_built_on_the_action_space(kind, cls):
    model = _built("sac", MOUNTAINCAR, [f"sac:action_noise={{type: {kind}, sigma: 0.3}}"])
    assert isinstance(model.action_noise, cls)
    assert "sigma=[0.3]" in repr(model.action_noise)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("{type: uniform, sigma: 0.3}", "'type' must be one of"),
        ("{type: normal, sigma: -1}", "'sigma' must be a finite number > 0"),
        ("{type: normal}", "must be a mapping"),
    ],
)
def test_bad_action_noise_is_refused(value, message):
    with pytest.raises(ValueError, match=message):
        resolve_run_config("sac", MOUNTAINCAR, seed=0, overrides=[f"sac:action_noise={value}"])


def test_the_jax_trainer_refuses_a_schedule():
    pytest.importorskip("jax")
    from lrpg.experiments.jax_trainer import check_jax_config

    config = resolve_run_config(
        "ppo", LAVAGAP, seed=0, preset="quick", overrides=["learning_rate=lin_0.001", "trainer=jax"]
    )
    with pytest.raises(ValueError, match="'learning_rate' is a schedule"):
        check_jax_config(config)
