"""Returns and advantages as SB3 computes them: the timeout bootstrap and GAE.

* :func:`bootstrap_timeouts` is what ``OnPolicyAlgorithm.collect_rollouts`` does for episodes
  cut by the time limit (``info["TimeLimit.truncated"]``, which ``DummyVecEnv`` sets to
  ``truncated and not terminated``): the reward of that step becomes
  ``r + gamma * V(terminal_obs)``.
* :func:`gae` is ``RolloutBuffer.compute_returns_and_advantage``: backwards over the rollout,
  ``delta_t = r_t + gamma * V_{t+1} * (1 - done_t) - V_t`` and
  ``A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}``, with ``V_T`` the value of the
  observation after the last step; ``returns = A + V``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def bootstrap_timeouts(
    rewards: jnp.ndarray,
    terminated: jnp.ndarray,
    truncated: jnp.ndarray,
    terminal_values: jnp.ndarray,
    gamma: float,
) -> jnp.ndarray:
    """``rewards + gamma * V(terminal_obs)`` where an episode was truncated and not terminated."""
    timeout = jnp.asarray(truncated, bool) & ~jnp.asarray(terminated, bool)
    return jnp.where(timeout, rewards + gamma * terminal_values, rewards)


def gae(
    rewards: jnp.ndarray,
    values: jnp.ndarray,
    dones: jnp.ndarray,
    last_values: jnp.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(advantages, returns)`` of a rollout, as SB3's ``compute_returns_and_advantage``.

    :param rewards: ``(T, N)`` rewards (after :func:`bootstrap_timeouts`).
    :param values: ``(T, N)`` values of the observations the actions were taken at.
    :param dones: ``(T, N)`` whether the episode ended with step ``t`` (terminated or truncated;
        SB3's ``episode_starts[t + 1]``, and ``dones`` for the last step).
    :param last_values: ``(N,)`` values of the observations after the last step.
    """
    not_done = 1.0 - jnp.asarray(dones, jnp.float32)
    next_values = jnp.concatenate([values[1:], last_values[None]], axis=0)
    deltas = rewards + gamma * next_values * not_done - values

    def back(last_gae, inputs):
        delta, nd = inputs
        last_gae = delta + gamma * gae_lambda * nd * last_gae
        return last_gae, last_gae

    _, advantages = jax.lax.scan(
        back, jnp.zeros_like(last_values), (deltas, not_done), reverse=True
    )
    return advantages, advantages + values
