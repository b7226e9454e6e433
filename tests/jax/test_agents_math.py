"""The JAX agents' bookkeeping against SB3 and lrpg: GAE with the timeout bootstrap, PB-LRL state."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

pytest.importorskip("jax.numpy")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import torch as th  # noqa: E402
from gymnasium import spaces  # noqa: E402
from stable_baselines3.common.buffers import RolloutBuffer  # noqa: E402

from lrpg.jax import lexicographic as jlex  # noqa: E402
from lrpg.jax.advantages import bootstrap_timeouts, gae  # noqa: E402
from lrpg.lexicographic import LexicographicConfig, LexicographicState  # noqa: E402


@pytest.mark.parametrize(("gamma", "gae_lambda"), [(0.99, 0.95), (0.9, 1.0)])
def test_gae_equals_sb3_rollout_buffer(gamma: float, gae_lambda: float) -> None:
    n_steps, n_envs = 16, 4
    rng = np.random.default_rng(0)
    rewards = rng.standard_normal((n_steps, n_envs)).astype(np.float32)
    values = rng.standard_normal((n_steps, n_envs)).astype(np.float32)
    dones = rng.random((n_steps, n_envs)) < 0.2
    last_values = rng.standard_normal(n_envs).astype(np.float32)

    buffer = RolloutBuffer(
        n_steps,
        spaces.Box(-1, 1, (2,)),
        spaces.Discrete(3),
        gamma=gamma,
        gae_lambda=gae_lambda,
        n_envs=n_envs,
    )
    episode_starts = np.ones(n_envs, dtype=bool)  # as collect_rollouts starts
    for t in range(n_steps):
        buffer.add(
            np.zeros((n_envs, 2), np.float32),
            np.zeros((n_envs, 1)),
            rewards[t],
            episode_starts,
            th.as_tensor(values[t]),
            th.zeros(n_envs),
        )
        episode_starts = dones[t]
    buffer.compute_returns_and_advantage(th.as_tensor(last_values), dones[-1])

    advantages, returns = gae(
        jnp.asarray(rewards),
        jnp.asarray(values),
        jnp.asarray(dones),
        jnp.asarray(last_values),
        gamma,
        gae_lambda,
    )
    np.testing.assert_allclose(np.asarray(advantages), buffer.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(returns), buffer.returns, rtol=1e-5, atol=1e-6)


def test_timeout_bootstrap_only_where_truncated_and_not_terminated() -> None:
    rewards = jnp.array([1.0, 1.0, 1.0, 1.0])
    terminated = jnp.array([False, True, False, True])
    truncated = jnp.array([False, False, True, True])
    out = bootstrap_timeouts(rewards, terminated, truncated, jnp.full(4, 2.0), gamma=0.5)
    np.testing.assert_array_equal(np.asarray(out), [1.0, 1.0, 2.0, 1.0])


CONFIGS = [
    LexicographicConfig(),
    LexicographicConfig(eta=0.3, tolerance=0.05, window=3, weighting="paper"),
    LexicographicConfig(reference="mean", violation_scale="none", window=1, eta=0.01),
    LexicographicConfig.authors_code(),
    LexicographicConfig(beta1=0.0, beta2=1.0, window=2),
]


@pytest.mark.parametrize("config", CONFIGS, ids=range(len(CONFIGS)))
def test_lexicographic_state_matches_the_class_on_random_sequences(
    config: LexicographicConfig,
) -> None:
    rng = np.random.default_rng(7)
    reference = LexicographicState(config)
    lex = jlex.init(config)
    step = jax.jit(partial(jlex.maybe_step, config))
    weights = jax.jit(partial(jlex.weights, config))
    level = 0.0
    for i in range(120):
        level += 0.05 * rng.standard_normal() + (0.02 if i < 40 else -0.03)  # rises, then falls
        k1 = float(np.float32(level + 0.1 * rng.standard_normal()))
        if i % 17 == 5:
            k1 = 0.0  # k1_hat may be 0: the violation's scale becomes 1
        has_k1 = rng.random() > 0.2  # rollouts without a finished episode: no estimate
        active = i >= 10
        if has_k1:
            reference.step(k1, active=active)
        lex = step(lex, k1, has_k1, active)
        assert int(lex.n_updates) == reference.n_updates
        np.testing.assert_allclose(float(lex.lam), reference.lam, rtol=1e-4, atol=1e-5)
        assert bool(lex.has_reference) == (reference.k1_hat is not None)
        if reference.k1_hat is not None:
            np.testing.assert_allclose(float(lex.k1_hat), reference.k1_hat, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(
            [float(w) for w in weights(lex)], reference.weights(), rtol=1e-4, atol=1e-6
        )
    assert reference.n_updates > 0
    # round trips with the class's snapshots
    again = jlex.from_state(reference)
    snapshot = jlex.to_state_dict(config, again)
    assert snapshot["n_updates"] == reference.n_updates
    np.testing.assert_allclose(snapshot["history"], list(reference.history), rtol=1e-6)


def test_robust_active_is_strict() -> None:
    config = LexicographicConfig(warmup_fraction=0.5)
    state = LexicographicState(config)
    for n in (0, 50, 51, 100):
        assert bool(jlex.robust_active(config, jnp.int32(n), 100)) == state.robust_active(n, 100)
