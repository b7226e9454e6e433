"""Exact planning on the undisturbed MDP: an optimal policy ``pi*`` and ``J* = max_pi J(pi)``.

Policy iteration (Howard): evaluate exactly, improve greedily, stop when no action improves
``Q`` by more than a tolerance. It terminates in finitely many steps and its result is optimal
from every state, so ``J* = <mu0, V*>`` for any ``mu0``.
"""

from __future__ import annotations

import numpy as np

from lrpg.theory.domdp import DOMDP, FloatArray
from lrpg.theory.values import _evaluate

#: Relative improvement below which policy iteration keeps the current action (avoids cycling
#: between actions whose Q values tie up to rounding).
IMPROVEMENT_RTOL: float = 1e-12


def optimal_policy(mdp: DOMDP, max_iterations: int = 10_000) -> FloatArray:
    """A deterministic optimal policy ``pi*`` (one-hot rows of shape ``(X, U)``).

    Ties are broken towards the lowest action index.

    :raises RuntimeError: if policy iteration has not converged after ``max_iterations``
        (it converges in at most ``U^X`` steps, far fewer in practice).
    """
    n_states, n_actions = mdp.n_states, mdp.n_actions
    actions = np.argmax(mdp.r, axis=1)
    rows = np.arange(n_states)
    for _ in range(max_iterations):
        pi = np.zeros((n_states, n_actions))
        pi[rows, actions] = 1.0
        Q = _evaluate(mdp, pi).Q
        current = Q[rows, actions]
        best = np.argmax(Q, axis=1)
        threshold = IMPROVEMENT_RTOL * max(1.0, float(np.max(np.abs(Q))))
        improve = Q[rows, best] > current + threshold
        if not improve.any():
            return pi
        actions = np.where(improve, best, actions)
    raise RuntimeError(f"policy iteration did not converge in max_iterations={max_iterations}")


def optimal_value(mdp: DOMDP) -> float:
    """``J* = max_pi J(pi) = <mu0, V*>`` (Section 2)."""
    return _evaluate(mdp, optimal_policy(mdp)).J
