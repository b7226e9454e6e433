"""lrpg.jax.minigrid under jit and vmap: 64 environments stepped with auto-reset in a lax.scan."""

from __future__ import annotations

import numpy as np
import pytest

# "jax.numpy", not "jax": see test_minigrid_lockstep.py
pytest.importorskip("jax.numpy")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from lrpg.jax.minigrid import ENV_IDS, make  # noqa: E402

N_ENVS, N_STEPS = 64, 200


def _rollout(jenv, key):
    """N_STEPS of uniformly random actions in N_ENVS environments, with auto-reset."""
    step = jax.vmap(jenv.step_auto_reset)
    observe = jax.vmap(jenv.observation)

    def body(carry, key):
        states, _ = carry
        key_act, key_step = jax.random.split(key)
        actions = jax.random.randint(key_act, (N_ENVS,), 0, jenv.n_actions)
        states, obs, reward, terminated, truncated, final_obs = step(
            jax.random.split(key_step, N_ENVS), states, actions
        )
        record = (obs, observe(states), final_obs, reward, terminated, truncated, states.step_count)
        return (states, obs), record

    key_reset, key_run = jax.random.split(key)
    states, obs = jax.vmap(jenv.reset)(jax.random.split(key_reset, N_ENVS))
    _, records = jax.lax.scan(body, (states, obs), jax.random.split(key_run, N_STEPS))
    return records


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vmap_auto_reset(env_id):
    jenv = make(env_id)
    records = jax.jit(_rollout, static_argnums=0)(jenv, jax.random.key(0))
    obs, current, final_obs, reward, terminated, truncated, step_count = map(np.asarray, records)
    assert obs.shape == (N_STEPS, N_ENVS, 3, 7, 7) and obs.dtype == np.float32
    assert reward.dtype == np.float32 and terminated.dtype == truncated.dtype == np.bool_
    done = terminated | truncated
    assert done.sum() > N_ENVS, "random actions should end many episodes"
    np.testing.assert_array_equal(obs, current)  # obs is the (possibly new) state's observation
    np.testing.assert_array_equal(step_count[done], 0)  # a reset where an episode ended
    np.testing.assert_array_equal(obs[~done], final_obs[~done])
    assert (step_count[~done] > 0).all()
    assert np.all((reward == 0) | terminated), "rewards only on termination"
    if jenv.layout == "dynamic_obstacles":
        assert (reward == -1).any() and (reward > 0).any()
    else:
        assert (reward >= 0).all()


def test_vmap_matches_single_environment():
    """Environment 3 of the batch follows the same trajectory as when stepped alone."""
    jenv = make("MiniGrid-Dynamic-Obstacles-6x6-v0")
    keys = jax.random.split(jax.random.key(1), 64)
    states, _ = jax.vmap(jenv.reset)(keys)
    step_batch = jax.jit(jax.vmap(jenv.step))
    step_one = jax.jit(jenv.step)
    one = jax.tree.map(lambda x: x[3], states)
    for t in range(20):
        actions = jnp.full(64, t % 3)
        step_keys = jax.random.split(jax.random.key(100 + t), 64)
        states, *batch = step_batch(step_keys, states, actions)
        one, *single = step_one(step_keys[3], one, actions[3])
        for x, y in zip(jax.tree.leaves(states), jax.tree.leaves(one), strict=True):
            np.testing.assert_array_equal(np.asarray(x)[3], np.asarray(y))
        for x, y in zip(batch, single, strict=True):
            np.testing.assert_array_equal(np.asarray(x)[3], np.asarray(y))
