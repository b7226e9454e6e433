"""The observationally-disturbed MDP (DOMDP, Definition 1) and input validation.

A tabular DOMDP is the tuple ``(X, U, P, R, T, gamma)`` plus an initial distribution ``mu0``.
Everything is a dense numpy array indexed by integer states ``0..X-1`` and actions ``0..U-1``:

* ``P[x, u, y]`` -- probability of moving from ``x`` to ``y`` under action ``u``;
* ``R[x, u, y]`` or ``R[x, u]`` -- reward of that transition (an ``(X, U)`` reward is the
  expected reward of taking ``u`` in ``x``);
* ``T[x, y]`` -- probability of *measuring* ``y`` while the true state is ``x`` (the noise
  kernel, row-stochastic);
* ``gamma`` in ``[0, 1)`` and ``mu0`` a distribution over ``X``.

Bad inputs raise :class:`ValueError` naming the argument, the offending index and what was
expected, so a mistake in a hand-written example is found at construction, not as a wrong
number later.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Tolerance on row sums of probability arrays (issue 2: "about 1e-8").
PROB_ATOL: float = 1e-8

FloatArray = NDArray[np.float64]


def _as_float_array(value: ArrayLike, name: str) -> FloatArray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric array, got {value!r}") from error
    bad = ~np.isfinite(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name}{list(index)} = {array[index]}: expected finite values")
    return array


def check_stochastic(value: ArrayLike, name: str, shape: tuple[int, ...]) -> FloatArray:
    """Validate an array whose last axis holds probability distributions.

    :param value: the array (``P``, ``T``, ``pi`` or ``mu0``).
    :param name: argument name used in error messages.
    :param shape: expected shape.
    :return: a float64 copy.
    :raises ValueError: wrong shape, NaN/inf, a negative entry or a row not summing to 1
        (within :data:`PROB_ATOL`), naming the first offending index.
    """
    array = _as_float_array(value, name)
    if array.shape != shape:
        raise ValueError(f"{name} has shape {array.shape}, expected {shape}")
    negative = array < -PROB_ATOL
    if negative.any():
        index = tuple(int(i) for i in np.argwhere(negative)[0])
        raise ValueError(
            f"{name}{list(index)} = {array[index]:.6g} is negative: probabilities must be >= 0"
        )
    sums = array.sum(axis=-1)
    off = np.abs(sums - 1.0) > PROB_ATOL
    if np.ndim(off) == 0:
        off = np.asarray(off).reshape(1)
        sums = np.asarray(sums).reshape(1)
    if off.any():
        row = tuple(int(i) for i in np.argwhere(off)[0])
        where = "" if array.ndim == 1 else str(list(row)).rstrip("]") + ", :]"
        raise ValueError(
            f"{name}{where} sums to {sums[row]:.10g}, expected 1 "
            f"(each distribution must be normalised, atol={PROB_ATOL:g})"
        )
    return np.clip(array, 0.0, None)


def check_policy(pi: ArrayLike, n_states: int, n_actions: int, name: str = "pi") -> FloatArray:
    """Validate a stochastic policy ``pi[x, u]`` of shape ``(X, U)`` (rows are distributions)."""
    return check_stochastic(pi, name, (n_states, n_actions))


def check_kernel(T: ArrayLike, n_states: int, name: str = "T") -> FloatArray:
    """Validate a noise kernel ``T[x, y]`` of shape ``(X, X)`` (row-stochastic)."""
    return check_stochastic(T, name, (n_states, n_states))


def check_gamma(gamma: float) -> float:
    """Validate a discount factor: a finite number in ``[0, 1)``."""
    try:
        value = float(gamma)
    except (TypeError, ValueError) as error:
        raise ValueError(f"gamma must be a number in [0, 1), got {gamma!r}") from error
    if not np.isfinite(value) or not 0.0 <= value < 1.0:
        raise ValueError(f"gamma = {value} is outside [0, 1): the discounted value must be finite")
    return value


@dataclass(frozen=True, eq=False)
class DOMDP:
    """A tabular observationally-disturbed MDP (Definition 1 of the paper).

    :param P: transition probabilities, shape ``(X, U, X)``.
    :param R: rewards, shape ``(X, U, X)`` (per transition) or ``(X, U)`` (expected).
    :param T: noise kernel, shape ``(X, X)``; ``T[x, y]`` is the probability of measuring ``y``
        in true state ``x``.
    :param gamma: discount factor in ``[0, 1)``.
    :param mu0: initial state distribution, shape ``(X,)``.

    The arrays are copied and made read-only. ``r`` is the expected reward
    ``r[x, u] = sum_y P[x, u, y] R[x, u, y]`` used by every linear solve.
    """

    P: FloatArray
    R: FloatArray
    T: FloatArray
    gamma: float
    mu0: FloatArray
    r: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        P = _as_float_array(self.P, "P")
        if P.ndim != 3 or P.shape[0] != P.shape[2] or P.shape[0] == 0 or P.shape[1] == 0:
            raise ValueError(f"P has shape {P.shape}, expected (X, U, X) with X, U >= 1")
        n_states, n_actions = P.shape[0], P.shape[1]
        P = check_stochastic(P, "P", (n_states, n_actions, n_states))
        R = _as_float_array(self.R, "R")
        if R.shape == (n_states, n_actions):
            r = R.copy()
        elif R.shape == (n_states, n_actions, n_states):
            r = np.einsum("xuy,xuy->xu", P, R)
        else:
            raise ValueError(
                f"R has shape {R.shape}, expected (X, U) = {(n_states, n_actions)} "
                f"or (X, U, X) = {(n_states, n_actions, n_states)}"
            )
        T = check_kernel(self.T, n_states)
        mu0 = check_stochastic(self.mu0, "mu0", (n_states,))
        for name, array in (("P", P), ("R", R), ("T", T), ("mu0", mu0), ("r", r)):
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        object.__setattr__(self, "gamma", check_gamma(self.gamma))

    @property
    def n_states(self) -> int:
        """Number of states ``|X|``."""
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``|U|``."""
        return int(self.P.shape[1])

    def replace(
        self,
        *,
        P: ArrayLike | None = None,
        R: ArrayLike | None = None,
        T: ArrayLike | None = None,
        gamma: float | None = None,
        mu0: ArrayLike | None = None,
    ) -> DOMDP:
        """A copy with some components replaced (validated again), e.g. a new reward."""
        return DOMDP(
            P=self.P if P is None else P,
            R=self.R if R is None else R,
            T=self.T if T is None else T,
            gamma=self.gamma if gamma is None else gamma,
            mu0=self.mu0 if mu0 is None else mu0,
        )
