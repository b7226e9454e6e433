"""Tabular LRPG (Theorem 2): exact lexicographic robust policy gradient on a DOMDP.

Problem 1 asks for the most robust policy among the epsilon-optimal ones::

    minimise K_T~(pi)  subject to  J(pi) >= k1_hat - epsilon      (k1_hat = J*).

LRPG solves it with the PB-LRL scheme of eq. 1 on two objectives:

* ``K1 = J`` with its exact gradient (policy gradient theorem,
  ``dJ / dpi(x, u) = d^pi(x) Q^pi(x, u) / (1 - gamma)``, Sutton et al. 2000; Agarwal et al. 2021);
* ``K2 = -K_T~`` with, by default, its true gradient (:func:`kt_true_gradient`, through
  ``<pi, T~>`` and ``mu_pi`` too), or eq. 7's pseudo-gradient
  ``g(x, u) = mu_pi(x) (pi(x, u) - <pi, T~>(x, u))`` (``pi(y)`` and ``mu_pi`` held fixed).

One iteration, in the order of Algorithm 1 (K1 -> lambda -> weights -> step)::

    lam    <- max(0, lam + eta_t * (k1_hat - epsilon - J(theta)))        (eq. 1, multiplier_step)
    theta  <- proj_Theta[ theta + lr * beta2 * (lam grad J - grad K_T~) ]   (weights="lagrangian")
    theta  <- proj_Theta[ theta + lr * ((beta1 + lam beta2) grad J - beta2 grad' K_T~) ]
                                                                         (weights="paper", eq. 8)

The default, ``weights="lagrangian"``, is the Lagrangian of Problem 1: its stationary points
are Problem 1's KKT points. Eq. 8 as printed keeps the fixed pull ``beta1 grad J``, so its
multiplier of ``J`` is ``beta1 / beta2 + lam >= 2``; whenever Problem 1's KKT multiplier is
smaller (0.30 on the DOMDP of ``lrpg theory``) it stops where the constraint is slack, near
``pi*``. ``beta1`` acts in the default only during ``warmup_iterations`` (Algorithm 1's
"K1 not converged" phase; 0 by default, since ``k1_hat = J*`` is known exactly). Eq. 7's
pseudo-gradient is not the gradient of any function, and its fixed point with the constraint
is not Problem 1's solution either (``docs/theory.md``, "Problem 1, solved exactly").
Updating ``lam`` first and stepping ``theta`` with the new value (not both at once) is what
lets constant step sizes converge instead of cycling; ``eta_t = eta / ||grad J(pi_1)||^2``
(``eta_scale="gradient"``) makes one ``eta`` serve multipliers of any size.
Here ``epsilon`` is an absolute tolerance on ``J``. Eq. 8 writes ``+ beta2 grad K'``: ascent on
``K2 = -K_T~``. :func:`lrpg.theory.problem1.solve_problem1` solves the same problem directly.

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

from lrpg._checks import NONNEGATIVE, check_number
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
Weights = Literal["lagrangian", "paper"]
KTGradient = Literal["true", "pseudo"]
EtaScale = Literal["gradient", "none"]

#: Floor of ``||grad J||^2`` in the ``eta_scale="gradient"`` step size (a ``J`` that does not
#: depend on the policy has a zero gradient).
GRADIENT_FLOOR: float = 1e-12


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


def _objectives(
    mdp: DOMDP, pi: FloatArray, kernel: FloatArray, exact_kt: bool = True
) -> tuple[float, FloatArray, float, FloatArray]:
    """``J``, ``dJ/dpi``, ``K_T~`` and its gradient (true, or eq. 7's) from one pass.

    The one place where both :func:`tabular_lrpg` and :func:`lrpg.theory.problem1.solve_problem1`
    get the values and gradients of Problem 1's objective and constraint.
    """
    p_pi = policy_transition(mdp, pi)
    factor = lu_factor(np.eye(mdp.n_states) - mdp.gamma * p_pi)
    V = lu_solve(factor, np.einsum("xu,xu->x", pi, mdp.r))
    visitation = (1.0 - mdp.gamma) * lu_solve(factor, mdp.mu0, trans=1)
    Q = mdp.r + mdp.gamma * np.einsum("xuy,y->xu", mdp.P, V)
    grad_j = visitation[:, None] * Q / (1.0 - mdp.gamma)
    mu = stationary_of_chain(p_pi)
    if exact_kt:
        value, grad_k = _kt_value_gradient(mdp, pi, kernel, p_pi, mu)
    else:
        residual = pi - kernel @ pi
        value = 0.5 * float(mu @ np.einsum("xu,xu->x", residual, residual))
        grad_k = mu[:, None] * residual
    return float(mdp.mu0 @ V), grad_j, value, grad_k


def kt_pseudo_gradient(mdp: DOMDP, pi: ArrayLike, T: ArrayLike | None = None) -> FloatArray:
    """Eq. 7 in expectation over ``y ~ T(. | x)``: ``mu_pi(x) (pi(x, u) - <pi, T>(x, u))``.

    It is the gradient of ``K_T`` (eq. 6) with ``mu_pi`` and the disturbed policy ``pi(y)``
    held constant; its descent drives ``pi`` towards a fixed point of ``<., T>``.
    """
    pi = check_policy(pi, mdp.n_states, mdp.n_actions)
    kernel = mdp.T if T is None else check_kernel(T, mdp.n_states)
    return _stationary(mdp, pi)[:, None] * (pi - kernel @ pi)


def kt_true_gradient(mdp: DOMDP, pi: ArrayLike, T: ArrayLike | None = None) -> FloatArray:
    """The true gradient of ``K_T`` (eq. 6) with respect to the entries of ``pi``.

    Unlike eq. 7 it differentiates every occurrence of ``pi``: the disturbed policy
    ``<pi, T>`` (the term ``(I - T)^T (mu_pi * r)`` with ``r = pi - <pi, T>``) and the
    stationary distribution ``mu_pi`` (``d mu^T = mu^T dP_pi Z`` with the fundamental matrix
    ``Z = (I - P_pi + 1 mu^T)^-1``, Kemeny & Snell 1960), so that with
    ``e(x) = 1/2 ||r(x)||^2``::

        dK_T / dpi(x, u) = [(I - T)^T (mu r)](x, u) + mu(x) sum_y P(x, u, y) (Z e)(y).

    Like :func:`policy_gradient` it extends ``K_T`` off the simplex; only its tangent part
    (row sums removed) is meaningful, and that is all the simplex projection and the softmax
    use.
    """
    pi = check_policy(pi, mdp.n_states, mdp.n_actions)
    kernel = mdp.T if T is None else check_kernel(T, mdp.n_states)
    p_pi = policy_transition(mdp, pi)
    return _kt_value_gradient(mdp, pi, kernel, p_pi, stationary_of_chain(p_pi))[1]


def _kt_value_gradient(
    mdp: DOMDP, pi: FloatArray, kernel: FloatArray, p_pi: FloatArray, mu: FloatArray
) -> tuple[float, FloatArray]:
    """``K_T`` and its true gradient (:func:`kt_true_gradient`) given ``P_pi`` and ``mu_pi``."""
    residual = pi - kernel @ pi
    half_squares = 0.5 * np.einsum("xu,xu->x", residual, residual)
    n = mdp.n_states
    fundamental = np.eye(n) - p_pi + np.outer(np.ones(n), mu)
    h = np.linalg.solve(fundamental, half_squares)
    direct = (np.eye(n) - kernel).T @ (mu[:, None] * residual)
    through_mu = mu[:, None] * np.einsum("xuy,y->xu", mdp.P, h)
    return float(mu @ half_squares), direct + through_mu


def softmax_backward(pi: FloatArray, grad_pi: FloatArray) -> FloatArray:
    """Chain rule through the softmax: ``dF/dtheta(x, v) = pi(x, v) (g(x, v) - <pi(x), g(x)>)``."""
    return pi * (grad_pi - np.einsum("xu,xu->x", pi, grad_pi)[:, None])


def multiplier_step(lam: float, violation: float, eta: float) -> float:
    """Eq. 1's projected ascent step on the Lagrange multiplier: ``max(0, lam + eta * violation)``.

    ``violation = k1_hat - epsilon - K1``: positive while the constraint ``K1 >= k1_hat -
    epsilon`` is broken (``lam`` grows), negative when it is slack (``lam`` decays to 0).
    """
    return max(0.0, float(lam) + float(eta) * float(violation))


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
    :ivar weights: ``"lagrangian"`` or ``"paper"`` (eq. 8), see :func:`tabular_lrpg`.
    :ivar kt_gradient: ``"true"`` or ``"pseudo"`` (eq. 7).
    """

    policy: FloatArray
    theta: FloatArray
    J: FloatArray
    K_T: FloatArray
    lam: FloatArray
    k1_hat: float
    epsilon: float
    weights: str = "lagrangian"
    kt_gradient: str = "true"


def _squared_norm(grad: FloatArray) -> float:
    """``||grad - row means||^2`` (the component along the simplex), at least
    :data:`GRADIENT_FLOOR`."""
    return max(float(np.sum((grad - grad.mean(axis=1, keepdims=True)) ** 2)), GRADIENT_FLOOR)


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
    parameterisation: Parameterisation = "direct",
    n_iterations: int = 2000,
    learning_rate: float = 0.2,
    beta1: float = 2.0,
    beta2: float = 1.0,
    eta: float = 10.0,
    k1_hat: float | None = None,
    pi0: ArrayLike | None = None,
    lam0: float = 0.0,
    weights: Weights = "lagrangian",
    kt_gradient: KTGradient = "true",
    warmup_iterations: int = 0,
    eta_scale: EtaScale = "gradient",
) -> LRPGResult:
    """Solve Problem 1 with exact LRPG (eq. 1 for ``lam``, then the step on ``theta``).

    Each iteration first steps ``lam`` (:func:`multiplier_step` on the violation
    ``k1_hat - epsilon - J``), then moves ``theta`` along the direction that uses the new
    ``lam``: ``beta2 (lam grad J - grad K_T~)`` for ``weights="lagrangian"`` (the default,
    the Lagrangian of Problem 1, whose fixed points are its KKT points), or eq. 8's
    ``(beta1 + lam beta2) grad J - beta2 grad K_T~`` for ``weights="paper"`` (fixed points
    where the constraint is slack whenever Problem 1's multiplier is below ``beta1 / beta2``).
    On the DOMDP of ``lrpg theory`` and on random small DOMDPs the default converges to the
    solution of :func:`lrpg.theory.problem1.solve_problem1` (``direct``; ``softmax`` only
    approaches solutions on the boundary of the simplex).

    :param mdp: the DOMDP; its reward and transitions define ``J``.
    :param epsilon: absolute tolerance, the constraint is ``J(pi) >= k1_hat - epsilon``.
    :param T_design: design kernel ``T~`` of ``K_T~``; defaults to ``mdp.T``. Section 5 advises
        an irreducible ``T~`` so that ``Pi_T~ = Pi-bar`` is contained in every ``Pi_T``.
    :param parameterisation: ``"direct"`` (default, ``pi = theta`` projected onto the simplex,
        Theorem 2's tabular case) or ``"softmax"``. Softmax policy gradient slows down near
        the boundary of the simplex (Mei et al. 2020), where Problem 1's solution often lies:
        on the DOMDP of ``lrpg theory`` it is still 2e-3 above the optimal ``K_T~`` after
        20000 iterations, where ``direct`` is exact after 2000.
    :param n_iterations: number of exact gradient steps (warm-up included).
    :param learning_rate: step size on ``theta``. With the true gradient of ``K_T~``, 0.5
        (the default before the Lagrangian phase) makes the descent on ``K_T~`` itself
        oscillate on some random DOMDPs.
    :param beta1: weight of ``K1`` alone: during the warm-up, and throughout with
        ``weights="paper"`` (paper: 2).
    :param beta2: weight of ``K2`` and of ``lam * K1`` (paper: 1).
    :param eta: step size of ``lam``. With ``eta_scale="gradient"`` (default) the multiplier
        moves by ``eta_t = eta / ||grad J(pi_1)||^2`` per unit of violation, ``grad J`` with
        its row means removed (its component along the simplex) and taken once, at the first
        iteration that steps ``lam``; then ``lam`` and ``learning_rate * lam * grad J`` move
        ``J`` by about ``learning_rate * eta`` times the violation per step, whatever the units
        of ``J`` and the size of the multiplier (0.30 on the random DOMDP of ``lrpg theory``,
        6 on ``conflicting_actions`` at ``epsilon = 0.02``). The linearised alternating update
        is stable for ``learning_rate * eta`` below about 4 and slow below about 0.2; the
        default 0.2 * 10 = 2 matched the oracle on 39 small DOMDPs, and ``eta = 20`` cycled on
        four of them. ``eta_scale="none"`` is eq. 1 with the constant ``eta_t = eta``.
    :param k1_hat: reference ``K1(theta')``; defaults to the exact ``J*``.
    :param pi0: initial policy; defaults to uniform.
    :param lam0: initial Lagrange multiplier (>= 0).
    :param weights: ``"lagrangian"`` (default) or ``"paper"`` (eq. 8 at every step).
    :param kt_gradient: ``"true"`` (default, :func:`kt_true_gradient`) or ``"pseudo"``
        (eq. 7, :func:`kt_pseudo_gradient`, whose fixed point is not Problem 1's).
    :param warmup_iterations: first iterations that ascend ``beta1 grad J`` alone with ``lam``
        held (Algorithm 1 while "K1 not converged"); 0 by default since ``k1_hat = J*``.
    :param eta_scale: ``"gradient"`` (default) or ``"none"`` (``eta`` in units of ``1 / J``),
        see ``eta``.
    :raises ValueError: on a bad argument, or when an iterate's chain ``P_pi`` has several
        closed classes (Assumption 2 fails, so ``mu_pi`` in eq. 6-7 is not defined).
    """
    values = {"epsilon": epsilon, "learning_rate": learning_rate, "eta": eta, "lam0": lam0}
    values |= {"beta1": beta1, "beta2": beta2}
    for name, value in values.items():
        check_number(name, value, NONNEGATIVE)
    if parameterisation not in ("softmax", "direct"):
        raise ValueError(f"parameterisation = {parameterisation!r}: expected 'softmax' or 'direct'")
    if weights not in ("lagrangian", "paper"):
        raise ValueError(f"weights = {weights!r}: expected 'lagrangian' or 'paper'")
    if eta_scale not in ("gradient", "none"):
        raise ValueError(f"eta_scale = {eta_scale!r}: expected 'gradient' or 'none'")
    if kt_gradient not in ("true", "pseudo"):
        raise ValueError(f"kt_gradient = {kt_gradient!r}: expected 'true' or 'pseudo'")
    if n_iterations < 1:
        raise ValueError(f"n_iterations = {n_iterations}: expected at least 1")
    if not 0 <= warmup_iterations <= n_iterations:
        raise ValueError(
            f"warmup_iterations = {warmup_iterations}: expected 0 <= warmup <= n_iterations"
        )
    kernel = mdp.T if T_design is None else check_kernel(T_design, mdp.n_states, "T_design")
    reference = optimal_value(mdp) if k1_hat is None else float(k1_hat)
    theta = _initial_theta(mdp, parameterisation, pi0)
    lam = float(lam0)
    step_size: float | None = None  # of lam, fixed at the first step that moves lam
    history = np.zeros((3, n_iterations))
    for step in range(n_iterations):
        pi = softmax(theta) if parameterisation == "softmax" else theta
        J, grad_j, K, grad_k = _objectives(mdp, pi, kernel, exact_kt=kt_gradient == "true")
        if step < warmup_iterations:
            direction = beta1 * grad_j
        else:
            if step_size is None:
                step_size = eta / _squared_norm(grad_j) if eta_scale == "gradient" else eta
            lam = multiplier_step(lam, reference - epsilon - J, step_size)
            if weights == "lagrangian":
                direction = beta2 * (lam * grad_j - grad_k)
            else:
                direction = (beta1 + lam * beta2) * grad_j - beta2 * grad_k
        if parameterisation == "softmax":
            theta = theta + learning_rate * softmax_backward(pi, direction)
        else:
            theta = project_simplex(theta + learning_rate * direction)
        history[:, step] = (J, K, lam)
    policy = softmax(theta) if parameterisation == "softmax" else theta.copy()
    return LRPGResult(
        policy=policy,
        theta=theta,
        J=history[0],
        K_T=history[1],
        lam=history[2],
        k1_hat=reference,
        epsilon=float(epsilon),
        weights=weights,
        kt_gradient=kt_gradient,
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
