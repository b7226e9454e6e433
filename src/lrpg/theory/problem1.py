"""Problem 1 solved directly: the most robust policy within ``epsilon`` of ``J*``.

Problem 1 of the paper is the constrained programme::

    minimise    K_T~(pi) = 1/2 sum_x mu_pi(x) ||pi(x) - <pi, T~>(x)||^2      (eq. 6)
    subject to  J(pi) >= k1_hat - epsilon        (k1_hat = J*: pi in Pi*_epsilon)
                pi(x) in the simplex for every x.

:func:`solve_problem1` solves it with SLSQP on the entries of ``pi``, with the exact values
and true gradients of both functions (:func:`lrpg.theory.tabular_lrpg.kt_true_gradient`, not
eq. 7's pseudo-gradient), from several starts: ``pi*``, mixtures of ``pi*`` with its
fixed-point projection ``E pi*`` (the best feasible mixture on a grid among them), ``E pi*``,
the uniform policy and a few random policies. The problem is not convex (``mu_pi`` and ``J``
are rational in ``pi``), so the answer is the best feasible local solution found; on small
DOMDPs it is the reference (the exact oracle) that :func:`~lrpg.theory.tabular_lrpg.tabular_lrpg`
and the deep LRPG implementations are checked against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize

from lrpg.theory.domdp import DOMDP, FloatArray, check_kernel, check_policy
from lrpg.theory.planning import optimal_policy, optimal_value
from lrpg.theory.sets import fixed_point_projection
from lrpg.theory.tabular_lrpg import _objectives

#: Mixing weights ``a`` of the starts ``(1 - a) pi* + a E pi*``, besides the best feasible one.
MIX_STARTS: tuple[float, ...] = (0.25, 0.5, 0.75)

#: Entries of ``pi`` at or below this count as on the boundary of the simplex (KKT estimate).
ACTIVE_ATOL: float = 1e-7


@dataclass(frozen=True)
class Problem1Solution:
    """Result of :func:`solve_problem1`.

    :ivar policy: the best feasible policy found ``(X, U)``.
    :ivar J: its exact return.
    :ivar K_T: its exact ``K_T~`` (eq. 6 with the design kernel).
    :ivar k1_hat: the reference of the constraint (``J*`` by default).
    :ivar epsilon: the absolute tolerance.
    :ivar multiplier: estimate of the KKT multiplier ``lam*`` of the constraint (0 when it is
        slack): the least-squares ``lam`` in ``grad K_T~ = lam grad J`` on the tangent space of
        the face of the simplex that ``policy`` lies on.
    :ivar success: whether at least one start converged (SLSQP ``success``).
    :ivar n_starts: number of starts tried.
    :ivar n_converged: number of starts where SLSQP reported convergence. Every start's result
        is made exactly feasible (moved towards ``pi*`` by bisection if rounding left it below
        the bound) before the best is chosen, so ``policy`` is feasible either way.
    :ivar start: label of the start that gave ``policy``.
    """

    policy: FloatArray
    J: float
    K_T: float
    k1_hat: float
    epsilon: float
    multiplier: float
    success: bool
    n_starts: int
    n_converged: int
    start: str

    @property
    def slack(self) -> float:
        """``J - (k1_hat - epsilon)``: >= 0 for a feasible policy, 0 when the bound binds."""
        return self.J - (self.k1_hat - self.epsilon)


def _normalised(z: FloatArray, shape: tuple[int, int]) -> tuple[FloatArray, FloatArray]:
    """``pi = z / row sums`` (``z >= 0``) and the row sums: the objective is defined off the
    simplex by normalising, so SLSQP's intermediate points need not satisfy the equalities."""
    matrix = np.maximum(z.reshape(shape), 0.0)
    sums = np.maximum(matrix.sum(axis=1), 1e-300)
    return matrix / sums[:, None], sums


def _through_normalisation(pi: FloatArray, sums: FloatArray, grad: FloatArray) -> FloatArray:
    """Chain rule of ``f(z / rowsum(z))``: ``(g - <g, pi>) / s`` per row."""
    centred = grad - np.einsum("xu,xu->x", grad, pi)[:, None]
    return (centred / sums[:, None]).ravel()


def _feasible_on_segment(
    mdp: DOMDP, pi: FloatArray, anchor: FloatArray, kernel: FloatArray, bound: float
) -> FloatArray:
    """Move an SLSQP result that misses the bound by rounding back towards ``anchor`` (``pi*``,
    feasible) by bisection on ``(1 - t) pi + t anchor``, so the returned policy is feasible."""
    if _objectives(mdp, pi, kernel)[0] >= bound:
        return pi
    low, high = 0.0, 1.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        candidate = (1.0 - middle) * pi + middle * anchor
        if _objectives(mdp, candidate, kernel)[0] >= bound:
            high = middle
        else:
            low = middle
    return (1.0 - high) * pi + high * anchor


def _kkt_multiplier(grad_j: FloatArray, grad_k: FloatArray, pi: FloatArray) -> float:
    free = pi > ACTIVE_ATOL
    counts = np.maximum(free.sum(axis=1, keepdims=True), 1)

    def tangent(grad: FloatArray) -> FloatArray:
        mean = np.where(free, grad, 0.0).sum(axis=1, keepdims=True) / counts
        return np.where(free, grad - mean, 0.0)

    j_tangent, k_tangent = tangent(grad_j), tangent(grad_k)
    norm = float(np.sum(j_tangent * j_tangent))
    if norm <= 1e-300:
        return 0.0
    return max(0.0, float(np.sum(k_tangent * j_tangent)) / norm)


def solve_problem1(
    mdp: DOMDP,
    epsilon: float,
    T_design: ArrayLike | None = None,
    *,
    k1_hat: float | None = None,
    starts: list[ArrayLike] | None = None,
    n_random_starts: int = 3,
    seed: int = 0,
    max_iterations: int = 500,
    tolerance: float = 1e-12,
) -> Problem1Solution:
    """The most robust policy within ``epsilon`` of ``k1_hat`` (Problem 1), by direct
    constrained optimisation (SLSQP, exact values and gradients, several starts).

    :param mdp: the DOMDP.
    :param epsilon: absolute tolerance, the constraint is ``J(pi) >= k1_hat - epsilon``.
    :param T_design: design kernel ``T~`` of ``K_T~``; defaults to ``mdp.T``.
    :param k1_hat: reference return; defaults to the exact ``J*``.
    :param starts: extra starting policies, tried after the standard ones.
    :param n_random_starts: number of random (Dirichlet) starting policies.
    :param seed: seed of the random starts.
    :param max_iterations: SLSQP iteration limit per start.
    :param tolerance: SLSQP ``ftol``.
    :raises ValueError: on a bad argument, or when an iterate's chain ``P_pi`` has several
        closed classes (``mu_pi`` is not defined).
    """
    epsilon = float(epsilon)
    if not np.isfinite(epsilon) or epsilon < 0:
        raise ValueError(f"epsilon = {epsilon}: expected a finite number >= 0")
    if n_random_starts < 0:
        raise ValueError(f"n_random_starts = {n_random_starts}: expected >= 0")
    kernel = mdp.T if T_design is None else check_kernel(T_design, mdp.n_states, "T_design")
    pi_star = optimal_policy(mdp)
    reference = optimal_value(mdp) if k1_hat is None else float(k1_hat)
    bound = reference - epsilon
    shape = (mdp.n_states, mdp.n_actions)
    projection = fixed_point_projection(pi_star, kernel)

    candidates: list[tuple[str, FloatArray]] = [("pi*", pi_star)]
    # the best feasible mixture of pi* with E pi* on a grid (the baseline)
    best_mix = 0.0
    for weight in np.linspace(0.0, 1.0, 101)[1:]:
        mixed = (1.0 - weight) * pi_star + weight * projection
        if _objectives(mdp, mixed, kernel)[0] >= bound:
            best_mix = float(weight)
    if best_mix > 0.0:
        candidates.append((f"mix {best_mix:.2f}", (1 - best_mix) * pi_star + best_mix * projection))
    for weight in MIX_STARTS:
        candidates.append((f"mix {weight:.2f}", (1 - weight) * pi_star + weight * projection))
    candidates.append(("E pi*", projection))
    candidates.append(("uniform", np.full(shape, 1.0 / mdp.n_actions)))
    rng = np.random.default_rng(seed)
    for index in range(n_random_starts):
        candidates.append((f"random {index}", rng.dirichlet(np.ones(mdp.n_actions), mdp.n_states)))
    for index, start in enumerate(starts or []):
        candidates.append((f"start {index}", check_policy(start, *shape, name="starts[i]")))

    def objective(z: FloatArray) -> tuple[float, FloatArray]:
        pi, sums = _normalised(z, shape)
        _, _, value, grad_k = _objectives(mdp, pi, kernel)
        return value, _through_normalisation(pi, sums, grad_k)

    def constraint(z: FloatArray) -> float:
        return _objectives(mdp, _normalised(z, shape)[0], kernel)[0] - bound

    def constraint_jacobian(z: FloatArray) -> FloatArray:
        pi, sums = _normalised(z, shape)
        return _through_normalisation(pi, sums, _objectives(mdp, pi, kernel)[1])

    rows = np.kron(np.eye(mdp.n_states), np.ones(mdp.n_actions))
    constraints = [
        {"type": "ineq", "fun": constraint, "jac": constraint_jacobian},
        {"type": "eq", "fun": lambda z: rows @ z - 1.0, "jac": lambda z: rows},
    ]
    best: tuple[float, str, FloatArray] | None = None
    converged = 0
    for label, start in candidates:
        result = minimize(
            objective,
            start.ravel(),
            jac=True,
            method="SLSQP",
            bounds=[(0.0, 1.0)] * start.size,
            constraints=constraints,
            options={"maxiter": max_iterations, "ftol": tolerance},
        )
        pi = _feasible_on_segment(mdp, _normalised(result.x, shape)[0], pi_star, kernel, bound)
        value = _objectives(mdp, pi, kernel)[2]
        converged += bool(result.success)
        if best is None or value < best[0]:
            best = (value, label, pi)
    assert best is not None
    value, label, policy = best
    J, grad_j, K, grad_k = _objectives(mdp, policy, kernel)
    binding = J - bound <= 1e-7 * max(1.0, abs(reference))
    return Problem1Solution(
        policy=policy,
        J=J,
        K_T=K,
        k1_hat=reference,
        epsilon=epsilon,
        multiplier=_kkt_multiplier(grad_j, grad_k, policy) if binding else 0.0,
        success=converged > 0,
        n_starts=len(candidates),
        n_converged=converged,
        start=label,
    )
