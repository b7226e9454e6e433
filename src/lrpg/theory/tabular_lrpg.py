"""Tabular LRPG (Theorem 2): exact lexicographic robust policy gradient on a DOMDP.

Problem 1 asks for the most robust policy among the epsilon-optimal ones. LRPG solves it with
the PB-LRL scheme of eq. 1 on two objectives:

* ``K1 = J`` with its exact gradient (policy gradient theorem,
  ``dJ / dpi(x, u) = d^pi(x) Q^pi(x, u) / (1 - gamma)``, Sutton et al. 2000; Agarwal et al. 2021);
* ``K2 = -K_T~`` with the pseudo-gradient of eq. 7,
  ``g(x, u) = mu_pi(x) (pi(x, u) - <pi, T~>(x, u))`` (``pi(y)`` and ``mu_pi`` held fixed).

One iteration (eq. 8 and eq. 1, the paper's unnormalised weights)::

    theta  <- proj_Theta[ theta + lr * ((beta1 + lam * beta2) grad J - beta2 grad' K_T~) ]
    lam    <- max(0, lam + eta * (k1_hat - epsilon - J(theta)))

so ``lam`` grows while the constraint ``J >= k1_hat - epsilon`` is violated and the utility
term then dominates. Here ``epsilon`` is an absolute tolerance on ``J`` (Problem 1's
``Pi*_epsilon`` with ``k1_hat = J*``). Eq. 8 writes ``+ beta2 grad K'``: ascent on ``K2 = -K_T~``.

Two parameterisations: ``"softmax"`` (``pi = softmax(theta)``, ``Theta = R^{X x U}``) and
``"direct"`` (``pi = theta``, ``proj_Theta`` is the Euclidean projection of each row onto the
simplex), the tabular case of Theorem 2's proof.

:func:`stochastic_fixed_point_iteration` is the stochastic approximation of that proof,
``pi(x) <- pi(x) - alpha_t (pi(x) - pi(y))`` with ``y ~ T~(. | x)``, which converges to a fixed
point of ``<., T~>`` (Borkar 2008, Thm 4 of Sec. 10.3).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import lu_factor, lu_solve

from lrpg.theory.domdp import DOMDP, FloatArray, check_kernel, check_policy
from lrpg.theory.planning import optimal_value
from lrpg.theory.values import (
    _discounted_visitation,
    _evaluate,
    _stationary,
    policy_transition,
    stationary_of_chain,
)

Parameterisation = Literal["softmax", "direct"]


def softmax(theta: FloatArray) -> FloatArray:
    """Row-wise softmax ``pi(x, u) = exp(theta[x, u]) / sum_v exp(theta[x, v])``."""
    shifted = np.exp(theta - theta.max(axis=1, keepdims=True))
    return shifted / shifted.sum(axis=1, keepdims=True)


def project_simplex(values: ArrayLike) -> FloatArray:
    """Euclidean projection of each row onto the probability simplex (Duchi et al., 2008)."""
    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    n = v.shape[1]
    ordered = -np.sort(-v, axis=1)
    cumulative = np.cumsum(ordered, axis=1) - 1.0
    index = np.arange(1, n + 1)
    support = ordered - cumulative / index > 0
    count = n - np.argmax(support[:, ::-1], axis=1)
    shift = cumulative[np.arange(v.shape[0]), count - 1] / count
    return np.maximum(v - shift[:, None], 0.0)


def policy_gradient(mdp: DOMDP, pi: ArrayLike) -> FloatArray:
    """Exact ``dJ / dpi(x, u) = d^pi(x) Q^pi(x, u) / (1 - gamma)`` (policy gradient theorem).

    The derivative is with respect to the unconstrained entries of ``pi`` (``J`` extended by
    its linear-solve formula); chain it through the parameterisation for ``dJ / dtheta``.
    """
    pi = check_policy(pi, mdp.n_states, mdp.n_actions)
    return _policy_gradient(mdp, pi)


def _policy_gradient(mdp: DOMDP, pi: FloatArray) -> FloatArray:
    visitation = _discounted_visitation(mdp, pi)
    return visitation[:, None] * _evaluate(mdp, pi).Q / (1.0 - mdp.gamma)


def _value_gradient_stationary(mdp: DOMDP, pi: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """``J``, ``dJ/dpi`` and ``mu_pi`` from one LU factorisation of ``I - gamma P_pi``."""
    p_pi = policy_transition(mdp, pi)
    factor = lu_factor(np.eye(mdp.n_states) - mdp.gamma * p_pi)
    V = lu_solve(factor, np.einsum("xu,xu->x", pi, mdp.r))
    visitation = (1.0 - mdp.gamma) * lu_solve(factor, mdp.mu0, trans=1)
    Q = mdp.r + mdp.gamma * np.einsum("xuy,y->xu", mdp.P, V)
    grad = visitation[:, None] * Q / (1.0 - mdp.gamma)
    return float(mdp.mu0 @ V), grad, stationary_of_chain(p_pi)


def kt_pseudo_gradient(mdp: DOMDP, pi: ArrayLike, T: ArrayLike | None = None) -> FloatArray:
    """Eq. 7 in expectation over ``y ~ T(. | x)``: ``mu_pi(x) (pi(x, u) - <pi, T>(x, u))``.

    It is the gradient of ``K_T`` (eq. 6) with ``mu_pi`` and the disturbed policy ``pi(y)``
    held constant; its descent drives ``pi`` towards a fixed point of ``<., T>``.
    """
    pi = check_policy(pi, mdp.n_states, mdp.n_actions)
    kernel = mdp.T if T is None else check_kernel(T, mdp.n_states)
    return _stationary(mdp, pi)[:, None] * (pi - kernel @ pi)


def softmax_backward(pi: FloatArray, grad_pi: FloatArray) -> FloatArray:
    """Chain rule through the softmax: ``dF/dtheta(x, v) = pi(x, v) (g(x, v) - <pi(x), g(x)>)``."""
    return pi * (grad_pi - np.einsum("xu,xu->x", pi, grad_pi)[:, None])


@dataclass(frozen=True)
class LRPGResult:
    """Result of :func:`tabular_lrpg`.

    :ivar policy: final policy ``(X, U)``.
    :ivar theta: final parameters (logits for softmax, the policy itself for direct).
    :ivar J: ``J`` per iteration (before the update of that iteration), shape ``(n,)``.
    :ivar K_T: ``K_T~`` per iteration, eq. 6 with the design kernel.
    :ivar lam: Lagrange multiplier per iteration (after its update).
    :ivar k1_hat: the reference value of ``K1`` used in the constraint.
    :ivar epsilon: the tolerance.
    """

    policy: FloatArray
    theta: FloatArray
    J: FloatArray
    K_T: FloatArray
    lam: FloatArray
    k1_hat: float
    epsilon: float


def _initial_theta(mdp: DOMDP, parameterisation: str, pi0: ArrayLike | None) -> FloatArray:
    if pi0 is None:
        pi = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    else:
        pi = check_policy(pi0, mdp.n_states, mdp.n_actions, name="pi0")
    if parameterisation == "direct":
        return pi.copy()
    # log of a deterministic policy: keep logits finite, still within 1e-12 of one-hot
    return np.log(np.maximum(pi, 1e-12))


def tabular_lrpg(
    mdp: DOMDP,
    epsilon: float,
    *,
    T_design: ArrayLike | None = None,
    parameterisation: Parameterisation = "softmax",
    n_iterations: int = 2000,
    learning_rate: float = 0.5,
    beta1: float = 2.0,
    beta2: float = 1.0,
    eta: float = 1.0,
    k1_hat: float | None = None,
    pi0: ArrayLike | None = None,
    lam0: float = 0.0,
) -> LRPGResult:
    """Solve Problem 1 with exact LRPG (eq. 8 for ``theta``, eq. 1 for ``lam``).

    :param mdp: the DOMDP; its reward and transitions define ``J``.
    :param epsilon: absolute tolerance, the constraint is ``J(pi) >= k1_hat - epsilon``.
    :param T_design: design kernel ``T~`` of ``K_T~``; defaults to ``mdp.T``. Section 5 advises
        an irreducible ``T~`` so that ``Pi_T~ = Pi-bar`` is contained in every ``Pi_T``.
    :param parameterisation: ``"softmax"`` or ``"direct"`` (projected onto the simplex).
    :param n_iterations: number of exact gradient steps.
    :param learning_rate: step size on ``theta``.
    :param beta1: weight of ``K1`` (paper: 2).
    :param beta2: weight of ``K2`` and of ``lam * K1`` (paper: 1).
    :param eta: step size of ``lam``.
    :param k1_hat: reference ``K1(theta')``; defaults to the exact ``J*``.
    :param pi0: initial policy; defaults to uniform.
    :param lam0: initial Lagrange multiplier (>= 0).
    :raises ValueError: on a bad argument, or when an iterate's chain ``P_pi`` has several
        closed classes (Assumption 2 fails, so ``mu_pi`` in eq. 6-7 is not defined).
    """
    values = {"epsilon": epsilon, "learning_rate": learning_rate, "eta": eta, "lam0": lam0}
    values |= {"beta1": beta1, "beta2": beta2}
    for name, value in values.items():
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} = {value}: expected a finite number >= 0")
    if parameterisation not in ("softmax", "direct"):
        raise ValueError(f"parameterisation = {parameterisation!r}: expected 'softmax' or 'direct'")
    if n_iterations < 1:
        raise ValueError(f"n_iterations = {n_iterations}: expected at least 1")
    kernel = mdp.T if T_design is None else check_kernel(T_design, mdp.n_states, "T_design")
    reference = optimal_value(mdp) if k1_hat is None else float(k1_hat)
    theta = _initial_theta(mdp, parameterisation, pi0)
    lam = float(lam0)
    history = np.zeros((3, n_iterations))
    for step in range(n_iterations):
        pi = softmax(theta) if parameterisation == "softmax" else theta
        J, grad_j, mu = _value_gradient_stationary(mdp, pi)
        residual = pi - kernel @ pi
        grad_k = mu[:, None] * residual
        direction = (beta1 + lam * beta2) * grad_j - beta2 * grad_k
        if parameterisation == "softmax":
            theta = theta + learning_rate * softmax_backward(pi, direction)
        else:
            theta = project_simplex(theta + learning_rate * direction)
        lam = max(0.0, lam + eta * (reference - epsilon - J))
        history[:, step] = (J, 0.5 * float(mu @ np.einsum("xu,xu->x", residual, residual)), lam)
    policy = softmax(theta) if parameterisation == "softmax" else theta.copy()
    return LRPGResult(
        policy=policy,
        theta=theta,
        J=history[0],
        K_T=history[1],
        lam=history[2],
        k1_hat=reference,
        epsilon=float(epsilon),
    )


def robbins_monro(a0: float = 1.0, power: float = 0.75) -> Callable[[int], float]:
    """Step sizes ``alpha_t = a0 / (1 + t)^power``: sum diverges, sum of squares converges for
    ``power`` in ``(1/2, 1]`` (the learning-rate conditions of Section 1.1)."""
    if not 0.5 < power <= 1.0:
        raise ValueError(f"power = {power}: expected 1/2 < power <= 1 (Robbins-Monro)")
    if not 0.0 < a0 <= 1.0:
        raise ValueError(f"a0 = {a0}: expected 0 < a0 <= 1 so that alpha_t is in (0, 1]")
    return lambda t: a0 / (1.0 + t) ** power


@dataclass(frozen=True)
class FixedPointIterationResult:
    """Result of :func:`stochastic_fixed_point_iteration`.

    :ivar policy: final policy.
    :ivar residual: ``max |pi_t - <pi_t, T>|`` per step, shape ``(n_steps + 1,)``.
    """

    policy: FloatArray
    residual: FloatArray


def stochastic_fixed_point_iteration(
    pi0: ArrayLike,
    T: ArrayLike,
    n_steps: int,
    seed: int | np.random.Generator = 0,
    step_size: Callable[[int], float] | None = None,
) -> FixedPointIterationResult:
    """The stochastic approximation of Theorem 2's proof, converging to a fixed point of ``T``.

    Each step samples ``y_x ~ T(. | x)`` for every state and sets
    ``pi(x) <- pi(x) - alpha_t (pi(x) - pi(y_x))``: a convex combination, so ``pi`` stays a
    policy. It is ``xi <- xi + alpha (F(xi) - xi + M)`` with the non-expansive
    ``F = <., T>`` and the martingale difference ``M = pi(y) - <pi, T>(x)``.

    :param pi0: initial policy ``(X, U)``.
    :param T: kernel ``(X, X)``.
    :param n_steps: number of steps.
    :param seed: seed or numpy ``Generator`` for the samples of ``y``.
    :param step_size: ``t -> alpha_t``; default :func:`robbins_monro` ``(1.0, 0.75)``.
    """
    pi = np.asarray(pi0, dtype=np.float64)
    if pi.ndim != 2:
        raise ValueError(f"pi0 has shape {pi.shape}, expected (X, U)")
    pi = check_policy(pi, pi.shape[0], pi.shape[1], name="pi0")
    kernel = check_kernel(T, pi.shape[0])
    if n_steps < 0:
        raise ValueError(f"n_steps = {n_steps}: expected a non-negative number of steps")
    alpha = robbins_monro() if step_size is None else step_size
    rng = np.random.default_rng(seed)
    cumulative = np.cumsum(kernel, axis=1)
    cumulative[:, -1] = 1.0
    residual = np.zeros(n_steps + 1)
    residual[0] = np.max(np.abs(pi - kernel @ pi))
    for t in range(n_steps):
        # inverse-CDF sampling of y_x ~ T(. | x) for all states at once
        y = (rng.random(pi.shape[0])[:, None] < cumulative).argmax(axis=1)
        a = float(alpha(t))
        pi = pi - a * (pi - pi[y])
        residual[t + 1] = np.max(np.abs(pi - kernel @ pi))
    return FixedPointIterationResult(policy=pi, residual=residual)
