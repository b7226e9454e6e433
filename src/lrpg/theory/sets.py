"""The sets of robust policies of Section 3 and membership tests.

Theorem 1 (policy inclusions): ``Pi-bar ⊆ Pi_T ⊆ Pi_D ⊆ Pi_0`` where

* ``Pi-bar`` -- constant policies, ``pi(x) = pi(y)`` for all states;
* ``Pi_T`` -- fixed points of the disturbance operator, ``<pi, T> = pi``;
* ``Pi_D`` -- zero weighted noise disadvantage, ``mu_pi(x) D^pi(x, T) = 0`` for all ``x``;
* ``Pi_0`` -- maximally robust policies, ``rho(pi, T) = 0`` (Definition 2 with kappa = 0).

``Pi_T`` depends on ``T`` only: a policy is a fixed point when each action column lies in
``{f : T f = f}``, whose dimension is the number of closed classes of ``T``
(:func:`fixed_point_dimension`); constants are the only fixed points when it is 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lrpg.theory.domdp import DOMDP, FloatArray, check_kernel, check_policy
from lrpg.theory.values import (
    EDGE_ATOL,
    _evaluate,
    _stationary,
    closed_classes,
    stationary_of_class,
)

#: Default absolute tolerance of the membership tests.
SET_ATOL: float = 1e-8


def _policy(pi: ArrayLike) -> FloatArray:
    array = np.asarray(pi, dtype=np.float64)
    if array.ndim != 2:
        raise ValueError(f"pi has shape {array.shape}, expected (X, U)")
    return check_policy(array, array.shape[0], array.shape[1])


def is_constant(pi: ArrayLike, atol: float = SET_ATOL) -> bool:
    """Whether ``pi(x) = pi(y)`` for all states (``pi`` in ``Pi-bar``), within ``atol``."""
    policy = _policy(pi)
    return bool(np.all(np.abs(policy - policy[0]) <= atol))


def is_fixed_point(pi: ArrayLike, T: ArrayLike, atol: float = SET_ATOL) -> bool:
    """Whether ``<pi, T> = pi`` (``pi`` in ``Pi_T``), within ``atol`` in every entry."""
    policy = _policy(pi)
    kernel = check_kernel(T, policy.shape[0])
    return bool(np.all(np.abs(kernel @ policy - policy) <= atol))


def fixed_point_dimension(T: ArrayLike, atol: float = EDGE_ATOL) -> int:
    """``dim {f : T f = f}``: the number of closed (recurrent) classes of ``T``.

    For a row-stochastic matrix the eigenvalue 1 is semisimple and its multiplicity is the
    number of closed communicating classes, so the count is combinatorial (strongly connected
    components of the graph ``T[x, y] > atol``) and needs no rank decision on a nearly singular
    ``I - T``. It is 1 exactly when the constant policies are the only fixed points (e.g. for
    any irreducible ``T``, Section 5).
    """
    kernel = np.asarray(T, dtype=np.float64)
    if kernel.ndim != 2:
        raise ValueError(f"T has shape {kernel.shape}, expected (X, X)")
    kernel = check_kernel(kernel, kernel.shape[0])
    return len(closed_classes(kernel, atol))


def fixed_point_projector(T: ArrayLike, atol: float = EDGE_ATOL) -> FloatArray:
    """The Cesàro limit ``E = lim_n (1/n) sum_k T^k``, the projector onto ``{f : T f = f}``.

    ``E[x, y] = sum_c h_c(x) nu_c(y)`` with ``nu_c`` the stationary distribution of closed
    class ``c`` and ``h_c(x)`` the probability of being absorbed in ``c`` from ``x``. ``T E = E``
    and ``E E = E``; ``E @ pi`` is a fixed point of ``<., T>`` for every policy ``pi``, and it is
    where the mean dynamics of the stochastic iteration of Theorem 2's proof go.
    """
    kernel = np.asarray(T, dtype=np.float64)
    if kernel.ndim != 2:
        raise ValueError(f"T has shape {kernel.shape}, expected (X, X)")
    kernel = check_kernel(kernel, kernel.shape[0])
    n = kernel.shape[0]
    classes = closed_classes(kernel, atol)
    recurrent = np.zeros(n, dtype=bool)
    for members in classes:
        recurrent[members] = True
    transient = np.flatnonzero(~recurrent)
    projector = np.zeros((n, n))
    for members in classes:
        nu = stationary_of_class(kernel, members)
        h = np.zeros(n)
        h[members] = 1.0
        if transient.size:
            # absorption probabilities: h_T = T_TT h_T + T_Tc 1
            t_tt = kernel[np.ix_(transient, transient)]
            into = kernel[np.ix_(transient, members)].sum(axis=1)
            h[transient] = np.linalg.solve(np.eye(transient.size) - t_tt, into)
        projector[:, members] += np.outer(h, nu)
    return projector


def fixed_point_projection(pi: ArrayLike, T: ArrayLike) -> FloatArray:
    """The fixed point ``E @ pi`` of ``<., T>`` reached by averaging ``pi`` under ``T``.

    For an irreducible ``T`` this is the constant policy ``1 (nu_T^T pi)``; with several closed
    classes it is constant on each class and a mixture on the transient states.
    """
    policy = _policy(pi)
    projected = fixed_point_projector(T) @ policy
    return projected / projected.sum(axis=1, keepdims=True)


def is_kappa_robust(mdp: DOMDP, pi: ArrayLike, kappa: float, T: ArrayLike | None = None) -> bool:
    """Whether ``rho(pi, T) <= kappa`` (Definition 2); ``T`` defaults to ``mdp.T``."""
    kappa = float(kappa)
    if not np.isfinite(kappa):
        raise ValueError(f"kappa = {kappa} must be a finite number")
    policy = check_policy(pi, mdp.n_states, mdp.n_actions)
    kernel = mdp.T if T is None else check_kernel(T, mdp.n_states)
    rho = _evaluate(mdp, policy).J - _evaluate(mdp, kernel @ policy).J
    return bool(rho <= kappa)


@dataclass(frozen=True)
class Membership:
    """Which of the sets of Theorem 1 a policy belongs to, with the numbers behind it.

    :ivar constant: ``pi`` in ``Pi-bar``.
    :ivar fixed_point: ``pi`` in ``Pi_T``.
    :ivar zero_disadvantage: ``pi`` in ``Pi_D`` (``mu_pi(x) D^pi(x, T) = 0`` for all ``x``).
    :ivar maximally_robust: ``pi`` in ``Pi_0 = {rho(pi, T) <= 0}`` (Definition 2, kappa = 0).
    :ivar J: ``J(pi)``.
    :ivar rho: robustness regret ``rho(pi, T)``.
    :ivar max_abs_disadvantage: ``max_x |D^pi(x, T)|``.
    :ivar k_t: ``K_T(pi)`` of eq. 6.
    """

    constant: bool
    fixed_point: bool
    zero_disadvantage: bool
    maximally_robust: bool
    J: float
    rho: float
    max_abs_disadvantage: float
    k_t: float


def classify(
    mdp: DOMDP, pi: ArrayLike, T: ArrayLike | None = None, atol: float = SET_ATOL
) -> Membership:
    """Membership of ``pi`` in ``Pi-bar``, ``Pi_T``, ``Pi_D`` and ``Pi_0`` for kernel ``T``.

    Policy-space tests (constant, fixed point) use ``atol`` on the entries of ``pi``. Value-space
    tests use ``atol * max(1, max |Q^pi|)`` so that one tolerance serves rewards of any scale.
    ``Pi_0`` is ``{rho <= 0}`` (Definition 2 with kappa = 0): a policy that gains from the noise
    is maximally robust too.

    :raises ValueError: on an invalid policy or kernel, or when ``mu_pi`` is not unique.
    """
    policy = check_policy(pi, mdp.n_states, mdp.n_actions)
    kernel = mdp.T if T is None else check_kernel(T, mdp.n_states)
    values = _evaluate(mdp, policy)
    disturbed = kernel @ policy
    residual = policy - disturbed
    disadvantage = values.V - np.einsum("xu,xu->x", disturbed, values.Q)
    mu = _stationary(mdp, policy)
    rho = values.J - _evaluate(mdp, disturbed).J
    value_atol = atol * max(1.0, float(np.max(np.abs(values.Q))))
    return Membership(
        constant=bool(np.all(np.abs(policy - policy[0]) <= atol)),
        fixed_point=bool(np.all(np.abs(residual) <= atol)),
        zero_disadvantage=bool(np.all(np.abs(mu * disadvantage) <= value_atol)),
        maximally_robust=bool(rho <= value_atol),
        J=values.J,
        rho=float(rho),
        max_abs_disadvantage=float(np.max(np.abs(disadvantage))),
        k_t=0.5 * float(mu @ np.einsum("xu,xu->x", residual, residual)),
    )
