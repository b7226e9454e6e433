"""The PB-LRL state of :mod:`lrpg.lexicographic` as pure functions on a small pytree.

The rules are :class:`lrpg.lexicographic.LexicographicState`'s, one for one (its docstring has the
reasoning); the config stays the same :class:`~lrpg.lexicographic.LexicographicConfig` (static,
a Python object), the state is arrays, so that one update runs under ``jit`` and ``vmap``:

* :func:`step` (``LexicographicState.step``): when ``active``, lambda moves against the *old*
  reference, ``lambda <- max(0, lambda + eta * v)`` with ``v = (threshold - K1) / |k1_hat|``
  clipped to ``[-1, 1]`` (``|k1_hat| = 0`` counts as 1; ``violation_scale="none"``:
  ``threshold - K1``) and ``threshold = k1_hat - tolerance * |k1_hat|``; nothing moves before
  there is a reference. Then K1 joins the window of the last ``window`` estimates and the
  reference becomes the best (``reference="best"``) or the latest (``"mean"``) window mean, the
  mean kept inside the window's range.
* :func:`maybe_step`: :func:`step` where ``has_k1`` (the SB3 classes skip rollouts in which no
  episode ended: ``recent_return()`` is ``None``).
* :func:`weights` (``LexicographicState.weights``): eq. 8's ``(w_k1, w_robust)``.
* :func:`robust_active`: the warm-up test ``num_timesteps > warmup_fraction * total``.

Arithmetic is in float32 (the class uses Python floats and ``math.fsum``); ``tests/jax``
checks both against each other on random K1 sequences.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from lrpg.lexicographic import LexicographicConfig, LexicographicState


class LexState(NamedTuple):
    """Lambda, the reference and the K1 window (oldest first, the last ``count`` valid)."""

    lam: jnp.ndarray
    k1_hat: jnp.ndarray
    has_reference: jnp.ndarray
    history: jnp.ndarray
    count: jnp.ndarray
    n_updates: jnp.ndarray


def init(config: LexicographicConfig) -> LexState:
    """The state of a fresh ``LexicographicState(config)``: lambda 0, no reference, no window."""
    return LexState(
        lam=jnp.float32(0.0),
        k1_hat=jnp.float32(0.0),
        has_reference=jnp.bool_(False),
        history=jnp.zeros((config.window,), jnp.float32),
        count=jnp.int32(0),
        n_updates=jnp.int32(0),
    )


def from_state(state: LexicographicState) -> LexState:
    """The pytree of a :class:`LexicographicState` (e.g. to resume or to compare)."""
    window = state.config.window
    values = list(state.history)
    history = [0.0] * (window - len(values)) + values
    return LexState(
        lam=jnp.float32(state.lam),
        k1_hat=jnp.float32(0.0 if state.k1_hat is None else state.k1_hat),
        has_reference=jnp.bool_(state.k1_hat is not None),
        history=jnp.asarray(history, jnp.float32),
        count=jnp.int32(len(values)),
        n_updates=jnp.int32(state.n_updates),
    )


def to_state_dict(config: LexicographicConfig, lex: LexState) -> dict[str, Any]:
    """A :meth:`LexicographicState.state_dict` snapshot of ``lex`` (for export and resume)."""
    count = int(lex.count)
    history = [float(v) for v in list(lex.history)[config.window - count :]] if count else []
    state = LexicographicState(config)
    state.load_state_dict(
        {
            "lam": float(lex.lam),
            "k1_hat": float(lex.k1_hat) if bool(lex.has_reference) else None,
            "n_updates": int(lex.n_updates),
            "history": history,
        }
    )
    return state.state_dict()


def violation(config: LexicographicConfig, lex: LexState, k1: jnp.ndarray) -> jnp.ndarray:
    """``LexicographicState.violation`` (meaningful only where ``lex.has_reference``)."""
    threshold = lex.k1_hat - config.tolerance * jnp.abs(lex.k1_hat)
    shortfall = threshold - k1
    if config.violation_scale == "none":
        return shortfall
    scale = jnp.where(lex.k1_hat != 0.0, jnp.abs(lex.k1_hat), 1.0)
    return jnp.clip(shortfall / scale, -1.0, 1.0)


def observe_k1(config: LexicographicConfig, lex: LexState, k1: jnp.ndarray) -> LexState:
    """``LexicographicState.observe_k1``: K1 joins the window, the reference follows."""
    window = config.window
    history = jnp.concatenate([lex.history[1:], jnp.reshape(k1, (1,)).astype(jnp.float32)])
    count = jnp.minimum(lex.count + 1, window)
    valid = jnp.arange(window) >= window - count
    smoothed = jnp.where(valid, history, 0.0).sum() / count.astype(jnp.float32)
    low = jnp.where(valid, history, jnp.inf).min()
    high = jnp.where(valid, history, -jnp.inf).max()
    smoothed = jnp.minimum(jnp.maximum(smoothed, low), high)
    if config.reference == "mean":
        k1_hat = smoothed
    else:
        k1_hat = jnp.where(lex.has_reference, jnp.maximum(lex.k1_hat, smoothed), smoothed)
    return lex._replace(k1_hat=k1_hat, has_reference=jnp.bool_(True), history=history, count=count)


def step(config: LexicographicConfig, lex: LexState, k1: Any, active: Any = True) -> LexState:
    """``LexicographicState.step(k1, active)``: lambda first (when active), then the reference."""
    k1 = jnp.asarray(k1, jnp.float32)
    moves = jnp.asarray(active, bool) & lex.has_reference
    lam = jnp.maximum(0.0, lex.lam + config.eta * violation(config, lex, k1))
    lex = lex._replace(
        lam=jnp.where(moves, lam, lex.lam).astype(jnp.float32),
        n_updates=lex.n_updates + moves.astype(jnp.int32),
    )
    return observe_k1(config, lex, k1)


def maybe_step(
    config: LexicographicConfig, lex: LexState, k1: Any, has_k1: Any, active: Any = True
) -> LexState:
    """:func:`step` where ``has_k1``, ``lex`` unchanged elsewhere (no new episode: no estimate)."""
    stepped = step(config, lex, k1, active)
    has_k1 = jnp.asarray(has_k1, bool)
    return LexState(*(jnp.where(has_k1, new, old) for new, old in zip(stepped, lex, strict=True)))


def weights(config: LexicographicConfig, lex: LexState) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Eq. 8's ``(w_k1, w_robust)``: ``(beta1 + lam beta2, beta2)`` or that pair normalised."""
    w_k1 = config.beta1 + lex.lam * config.beta2
    if config.weighting == "paper":
        return w_k1, jnp.float32(config.beta2)
    zero = w_k1 == 0.0
    safe = jnp.where(zero, 1.0, w_k1)
    return jnp.where(zero, 0.0, 1.0), jnp.where(zero, 1.0, config.beta2 / safe)


def robust_active(config: LexicographicConfig, num_timesteps: Any, total_timesteps: Any) -> Any:
    """Whether the warm-up is over: ``num_timesteps > warmup_fraction * total_timesteps``."""
    return num_timesteps > config.warmup_fraction * total_timesteps
