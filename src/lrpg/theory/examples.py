"""Worked DOMDPs: Appendix A of the paper, the Corollary 1 constructions, random instances.

Appendix A's figure is missing from the paper's source; its text fixes the model: the
transitions do not depend on the action, the initial state is uniform on ``{x1, x2}`` and the
stationary probability of ``x1`` is 1/2. We therefore use ``P(x, u, y) = 1/2`` everywhere and
the noise map of Example 2, ``T(. | x) = (1/2, 1/2)``, as the default kernel.

States and actions are 0-based: ``x1, x2 -> 0, 1`` and ``u1, u2 -> 0, 1``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from lrpg.theory.domdp import DOMDP, FloatArray, check_kernel, check_policy
from lrpg.theory.values import occupancy

AppendixReward = Literal["R1", "R2", "example2"]

_APPENDIX_REWARDS: dict[str, list[list[float]]] = {
    # Example 1, R1: R(x1, ., .) = 10, R(x2, ., .) = 0 ("dummy" MDP, all policies max. robust)
    "R1": [[10.0, 10.0], [0.0, 0.0]],
    # Example 1, R2: 10 for (x1, u1) only (only fixed points are maximally robust)
    "R2": [[10.0, 0.0], [0.0, 0.0]],
    # Example 2: 10 for u1 in both states (Pi_D strictly inside Pi_0)
    "example2": [[10.0, 0.0], [10.0, 0.0]],
}


def appendix_a(
    reward: AppendixReward = "R2", gamma: float = 0.9, T: ArrayLike | None = None
) -> DOMDP:
    """The two-state DOMDP of Appendix A.

    :param reward: ``"R1"`` (Example 1, ``R(x1, ., .) = 10``), ``"R2"`` (Example 1,
        ``R(x1, u1, .) = 10``) or ``"example2"`` (``R(x1, u1, .) = R(x2, u1, .) = 10``); zero
        elsewhere.
    :param gamma: discount factor.
    :param T: noise kernel; default ``T(. | x) = (1/2, 1/2)`` for both states (Example 2).
    """
    if reward not in _APPENDIX_REWARDS:
        raise ValueError(f"reward = {reward!r}: expected one of {sorted(_APPENDIX_REWARDS)}")
    kernel = np.full((2, 2), 0.5) if T is None else T
    return DOMDP(
        P=np.full((2, 2, 2), 0.5),
        R=np.array(_APPENDIX_REWARDS[reward]),
        T=kernel,
        gamma=gamma,
        mu0=np.array([0.5, 0.5]),
    )


def example2_policy() -> FloatArray:
    """Example 2's policy ``pi(x1) = (1, 0)``, ``pi(x2) = (0, 1)``: in ``Pi_0`` but not ``Pi_D``."""
    return np.array([[1.0, 0.0], [0.0, 1.0]])


def constant_reward(mdp: DOMDP, c: float = 1.0) -> DOMDP:
    """Corollary 1 (A): ``R = c`` everywhere, so ``J(pi) = c / (1 - gamma)`` for every policy
    and ``Pi_D = Pi_0 = Pi``."""
    return mdp.replace(R=np.full((mdp.n_states, mdp.n_actions), float(c)))


def separating_reward(
    mdp: DOMDP, pi: ArrayLike, T: ArrayLike | None = None, c: float = 1.0
) -> DOMDP:
    """Corollary 1 (B): a reward ``R(x*, u*, .) = +-c`` (zero elsewhere) with ``rho(pi, T) > 0``.

    For a fixed policy the return is linear in the reward, ``J = <w_pi, r> / (1 - gamma)`` with
    ``w_pi`` the discounted occupancy (:func:`lrpg.theory.values.occupancy`), so this reward
    gives ``rho(pi, T) = +-c (w_pi - w_<pi,T>)(x*, u*) / (1 - gamma)``. We take the pair
    ``(x*, u*)`` maximising ``|w_pi - w_<pi,T>|`` and the sign making ``rho > 0``. The paper's
    proof picks any pair where ``pi`` and ``<pi, T>`` differ, which can leave ``rho = 0`` when
    the visitation also changes; the maximiser cannot. In an ergodic DOMDP with ``gamma > 0``
    every state is visited, so ``w_pi != w_<pi,T>`` exactly when ``pi`` is not a fixed point.

    :param c: magnitude of the reward (non-zero).
    :raises ValueError: if ``c == 0`` or if ``pi`` and ``<pi, T>`` have the same occupancy
        (e.g. ``pi`` is a fixed point), so no such reward exists.
    """
    if not np.isfinite(c) or c == 0:
        raise ValueError(f"c = {c}: expected a finite non-zero reward magnitude")
    policy = check_policy(pi, mdp.n_states, mdp.n_actions)
    kernel = mdp.T if T is None else check_kernel(T, mdp.n_states)
    disturbed = kernel @ policy
    difference = occupancy(mdp, policy) - occupancy(mdp, disturbed)
    x_star, u_star = np.unravel_index(int(np.argmax(np.abs(difference))), difference.shape)
    if abs(difference[x_star, u_star]) <= 1e-12:
        raise ValueError(
            "pi and <pi, T> have the same discounted occupancy (pi is a fixed point of <., T> "
            "on the visited states), so every reward gives rho(pi, T) = 0"
        )
    reward = np.zeros((mdp.n_states, mdp.n_actions))
    reward[x_star, u_star] = abs(c) * np.sign(difference[x_star, u_star])
    return mdp.replace(R=reward)


def conflicting_actions(
    n_states: int = 2, gap: float = 0.01, noise: float = 1.0, gamma: float = 0.9
) -> DOMDP:
    """A DOMDP whose optimal policy is *not* robust: neighbouring states want different actions.

    Two actions; action ``x % 2`` earns 1 in state ``x``, the other earns ``1 - gap``.
    Transitions are uniform and action-independent, ``mu0`` is uniform and the kernel mixes
    states, ``T = (1 - noise) I + noise 11^T / X``. ``pi*`` alternates between the actions, so
    ``<pi*, T>`` loses about ``noise * gap / 2`` per step, while a constant policy gives up
    ``gap / 2`` per step and is exactly robust: with a small ``gap`` a tolerance ``epsilon``
    buys robustness cheaply (Problem 1).
    """
    if n_states < 2:
        raise ValueError(f"n_states = {n_states}: expected at least 2 states")
    if not 0.0 < gap <= 1.0:
        raise ValueError(f"gap = {gap}: expected a value in (0, 1]")
    if not 0.0 <= noise <= 1.0:
        raise ValueError(f"noise = {noise}: expected a mixing weight in [0, 1]")
    reward = np.full((n_states, 2), 1.0 - gap)
    reward[np.arange(n_states), np.arange(n_states) % 2] = 1.0
    kernel = (1.0 - noise) * np.eye(n_states) + noise / n_states
    return DOMDP(
        P=np.full((n_states, 2, n_states), 1.0 / n_states),
        R=reward,
        T=kernel,
        gamma=gamma,
        mu0=np.full(n_states, 1.0 / n_states),
    )


def random_domdp(
    seed: int | np.random.Generator,
    n_states: int,
    n_actions: int,
    gamma: float = 0.9,
    kernel_blocks: int = 1,
    concentration: float = 1.0,
) -> DOMDP:
    """A random ergodic DOMDP (dense Dirichlet transitions, standard normal rewards).

    :param seed: seed or numpy ``Generator``.
    :param kernel_blocks: number of closed classes of the noise kernel ``T``: 1 gives a dense
        (irreducible) ``T`` whose only fixed points are constants; ``k > 1`` gives a
        block-diagonal ``T`` on ``k`` contiguous groups of states, so ``Pi_T`` is larger than
        ``Pi-bar`` (policies constant on each group are fixed points).
    :param concentration: Dirichlet concentration of the rows of ``P`` and ``T``.
    """
    if n_states < 1 or n_actions < 1:
        raise ValueError(
            f"n_states = {n_states}, n_actions = {n_actions}: expected at least 1 of each"
        )
    if not 1 <= kernel_blocks <= n_states:
        raise ValueError(f"kernel_blocks = {kernel_blocks}: expected 1 <= blocks <= {n_states}")
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(n_states, concentration), size=(n_states, n_actions))
    R = rng.standard_normal((n_states, n_actions))
    T = np.zeros((n_states, n_states))
    for group in np.array_split(np.arange(n_states), kernel_blocks):
        T[np.ix_(group, group)] = rng.dirichlet(np.full(len(group), concentration), len(group))
    mu0 = rng.dirichlet(np.ones(n_states))
    return DOMDP(P=P, R=R, T=T, gamma=gamma, mu0=mu0)
