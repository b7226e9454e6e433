"""The JAX trainer: it compiles and runs with vmap over seeds (fast), learns LavaGap and the
learnt agent transfers to the real MiniGrid through the SB3 export (slow)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("jax.numpy")
import jax  # noqa: E402

from lrpg.jax import losses  # noqa: E402
from lrpg.jax.onpolicy import OnPolicy, TrainConfig, train  # noqa: E402
from lrpg.lexicographic import LexicographicConfig  # noqa: E402

ENV_ID = "MiniGrid-LavaGapS6-v0"
#: Table 6's LavaGap row (PPO), as lrpg/experiments/configs/ppo.yaml has it
PPO_ROW = {
    "n_envs": 8,
    "n_steps": 256,
    "batch_size": 64,
    "n_epochs": 10,
    "gamma": 0.95,
    "learning_rate": 1e-3,
    "max_grad_norm": 1.0,
    "adam_eps": 1e-8,
    "gae_lambda": 0.95,
}


def four_small_updates(**changes: object) -> TrainConfig:
    """PPO on LavaGap in updates of 4 envs x 64 steps, 4 updates in all, with ``changes``."""
    base = {
        "env_id": ENV_ID,
        "n_envs": 4,
        "n_steps": 64,
        "batch_size": 64,
        "total_timesteps": 4 * 256,
        "loss": losses.LossConfig("ppo", ent_coef=0.01),
    }
    return TrainConfig(**{**base, **changes})


def test_lrppo_kt_runs_vmapped_over_seeds_and_moves_the_lexicographic_state() -> None:
    config = four_small_updates(
        n_epochs=2,
        robust=losses.RobustConfig("kt", gradient="disturbed", kernel="uniform", scale=2.0),
        lexicographic=LexicographicConfig(warmup_fraction=0.5, window=2),
    )
    state, metrics = train(config, seeds=[0, 1], n_updates=4, chunk=4)
    assert metrics.ep_rew_mean.shape == (4, 2)
    np.testing.assert_array_equal(np.asarray(metrics.num_timesteps)[:, 0], [256, 512, 768, 1024])
    # the two seeds are different agents
    kernel = np.asarray(state.params["conv0"]["kernel"])
    assert not np.allclose(kernel[0], kernel[1])
    for leaf in jax.tree.leaves(metrics.loss):
        assert np.all(np.isfinite(np.asarray(leaf)))
    # the robust term is on after half the steps (strictly more than 512)
    robust = np.asarray(metrics.loss.robust_loss)
    assert np.all(robust[2:] > 0)
    # K1 estimates only once episodes have ended
    seen = np.asarray(state.episode_count) > 0
    assert np.all(np.asarray(state.lex.has_reference) == seen)


@pytest.mark.slow
def test_episode_window_counts_monitor_returns() -> None:
    """Finished episodes' returns enter the window in order; the running return restarts."""
    config = TrainConfig(
        env_id="MiniGrid-Dynamic-Obstacles-6x6-v0",  # random agents die fast: many episodes
        n_envs=8,
        n_steps=32,
        batch_size=256,
        n_epochs=1,
        stats_window_size=5,
    )
    trainer = OnPolicy(config)
    state = jax.jit(trainer.init)(jax.random.key(0))
    state, traj = jax.jit(trainer.rollout)(state, jax.random.key(1))
    dones = np.asarray(traj.dones)
    count = int(state.episode_count)
    assert count == dones.sum() > 5
    # replay the episodes' undiscounted returns (no timeouts in 32 steps of a 144-step limit)
    rewards = np.asarray(traj.rewards)
    running, finished = np.zeros(8), []
    for t in range(32):
        running += rewards[t]
        for e in np.flatnonzero(dones[t]):
            finished.append(running[e])
            running[e] = 0.0
    window = np.zeros(5)
    for i, r in enumerate(finished):
        window[i % 5] = r
    np.testing.assert_allclose(np.asarray(state.episode_returns), window, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(state.episode_return), running, rtol=1e-6)


def test_reward_scale_scales_the_learning_rewards_not_the_episode_returns() -> None:
    """The same agent and keys with ``reward_scale=10``: each rollout reward is ten times the
    plain one (no time-limit bootstraps in 64 steps), the Monitor-style episode returns equal."""
    base = four_small_updates(env_id="MiniGrid-Dynamic-Obstacles-6x6-v0")
    runs = []
    for scale in (1.0, 10.0):
        trainer = OnPolicy(dataclasses.replace(base, reward_scale=scale))
        state = jax.jit(trainer.init)(jax.random.key(0))
        runs.append(jax.jit(trainer.rollout)(state, jax.random.key(1)))
    (plain_state, plain), (scaled_state, scaled) = runs
    assert np.any(np.asarray(plain.rewards) != 0)  # a collision happened
    np.testing.assert_allclose(
        np.asarray(scaled.rewards), 10 * np.asarray(plain.rewards), rtol=1e-6
    )
    np.testing.assert_array_equal(
        np.asarray(scaled_state.episode_returns), np.asarray(plain_state.episode_returns)
    )
    assert int(scaled_state.episode_count) == int(plain_state.episode_count) > 0
    with pytest.raises(ValueError, match="reward_scale must be a finite number > 0"):
        dataclasses.replace(base, reward_scale=0.0)


@pytest.mark.slow
def test_ppo_learns_lavagap_and_transfers_to_minigrid(tmp_path) -> None:  # noqa: ANN001
    """Table 6's row for 60k steps: the JAX agent reaches the goal, in JAX and in real MiniGrid."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    from lrpg.envs import make_vec_env
    from lrpg.jax.export import to_sb3
    from lrpg.nets import minigrid_policy_kwargs

    config = TrainConfig(env_id=ENV_ID, total_timesteps=61_440, **PPO_ROW)
    state, metrics = train(config, seeds=[0], chunk=10)
    assert float(metrics.ep_rew_mean[-1, 0]) > 0.6
    env = make_vec_env(ENV_ID, n_envs=4, seed=123)
    model = PPO(
        "MlpPolicy",
        env,
        device="cpu",
        policy_kwargs=minigrid_policy_kwargs(optimizer_kwargs={"eps": 1e-8}),
    )
    params = jax.tree.map(lambda x: x[0], state.params)
    to_sb3(OnPolicy(config).net, params, model, path=tmp_path / "agent.zip")
    loaded = PPO.load(tmp_path / "agent.zip", device="cpu")
    mean_reward, _ = evaluate_policy(loaded, env, n_eval_episodes=40, deterministic=False)
    assert mean_reward > 0.6


def test_sappo_regulariser_starts_after_the_warm_up_at_the_attack_radius() -> None:
    """SA-PPO in the JAX loop: no term during the warm-up, then the SGLD attack's KL at eps."""
    config = four_small_updates(
        n_epochs=1,
        sa=losses.SAConfig(kappa=1.0, attack_eps=1.0, attack_steps=2),
        lexicographic=LexicographicConfig(warmup_fraction=0.5),
    )
    state, metrics = train(config, seeds=[0, 1], n_updates=4, chunk=4)
    np.testing.assert_array_equal(np.asarray(metrics.sa_eps), [[0, 0], [0, 0], [1, 1], [1, 1]])
    kl = np.asarray(metrics.loss.robust_loss)
    assert np.all(kl[2:] > 0) and np.all(np.isfinite(kl))
    assert np.all(np.asarray(state.lex.lam) == 0)  # SA-PPO has no multiplier


def test_sappo_eps_ramp_is_sappos_schedule() -> None:
    """``eps = attack_eps * clip((t - warmup * T) / (ramp * T), 0, 1)`` (SAPPO.current_attack_eps)."""
    sa = losses.SAConfig(attack_eps=2.0, eps_ramp_fraction=0.25)
    got = [float(sa.eps_at(t, 1000, 0.5)) for t in (0, 500, 550, 625, 750, 1000)]
    np.testing.assert_allclose(got, [0.0, 0.0, 0.4, 1.0, 2.0, 2.0], rtol=1e-6)
    assert float(losses.SAConfig(attack_eps=2.0).eps_at(0, 1000, 0.5)) == 2.0
    with pytest.raises(ValueError, match="sa \\(SA-PPO\\) needs"):
        TrainConfig(sa=sa, loss=losses.LossConfig("a2c"))
    with pytest.raises(ValueError, match="attack_eps > 0"):
        losses.SAConfig(attack_eps=0.0)


def test_train_config_of_an_sappo_model_carries_its_attack() -> None:
    from lrpg.experiments.config import resolve_run_config
    from lrpg.experiments.jax_trainer import check_jax_config

    config = resolve_run_config("sa_ppo_k0.1", ENV_ID, 0, "paper", ["n_timesteps=4096"])
    train_config = check_jax_config(config)
    assert train_config.robust is None
    assert train_config.sa == losses.SAConfig(
        kappa=0.1, attack_eps=2.0, attack_steps=10, attack_norm="l2", attack_method="sgld"
    )
    assert train_config.lexicographic.warmup_fraction == pytest.approx(1 / 3)
    authors = resolve_run_config(
        "sa_ppo_k1", ENV_ID, 0, "paper", ["n_timesteps=4096", "method_options.sa_loss=authors"]
    )
    assert check_jax_config(authors).sa.loss == "authors"
    with pytest.raises(ValueError, match="loss must be one of"):
        losses.SAConfig(loss="kldiv")
