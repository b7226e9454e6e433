"""Paired estimates of the robustness regret rho(pi, T) = J(pi) - J(<pi, T>) (Section 3).

For a deep policy the paper's rho is estimated by roll-outs: the clean and the disturbed policy
are run on the *same* episode seeds (common random numbers), and the per-episode differences
``d_i = G_i(clean) - G_i(disturbed)`` are averaged. Pairing removes the episode-to-episode
variance that both conditions share, so the interval is much tighter than one from two
independent samples. The interval is Student's t on the paired differences,
``mean(d) +- t_{n-1, (1+c)/2} * sd(d) / sqrt(n)`` (``sd`` with ``ddof=1``), exact for normal
differences and asymptotically valid otherwise (central limit theorem).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from lrpg.disturbances.base import Perturbation
from lrpg.evaluation.rollout import EnvLike, EvaluationResult, evaluate


@dataclass(frozen=True)
class RegretEstimate:
    """A paired estimate of rho with its confidence interval.

    :param rho: ``mean(clean - perturbed)`` over episodes.
    :param low: lower end of the confidence interval.
    :param high: upper end.
    :param confidence: coverage level of the interval (0.95 by default).
    :param clean: the clean evaluation.
    :param perturbed: the disturbed evaluation, on the same episode seeds.
    """

    rho: float
    low: float
    high: float
    confidence: float
    clean: EvaluationResult
    perturbed: EvaluationResult
    method: str = "paired t-interval"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the per-episode returns under ``clean`` and ``perturbed``)."""
        return {
            "rho": self.rho,
            "low": self.low,
            "high": self.high,
            "confidence": self.confidence,
            "method": self.method,
            "clean": self.clean.to_dict(),
            "perturbed": self.perturbed.to_dict(),
        }


def paired_t_interval(
    a: np.ndarray, b: np.ndarray, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``(mean, low, high)`` of ``a - b``: Student's t interval on paired samples.

    :param a: first sample (e.g. clean returns), shape ``(n,)`` with ``n >= 2``.
    :param b: paired second sample, same shape.
    :param confidence: coverage level in (0, 1).
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be 1-D of equal length, got shapes {a.shape} and {b.shape}")
    if a.shape[0] < 2:
        raise ValueError(f"a paired interval needs at least 2 pairs, got {a.shape[0]}")
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("a and b must be finite (got NaN or inf)")
    diff = a - b
    n = diff.shape[0]
    mean = float(diff.mean())
    half = (
        float(stats.t.ppf(0.5 + confidence / 2.0, df=n - 1))
        * float(diff.std(ddof=1))
        / math.sqrt(n)
    )
    return mean, mean - half, mean + half


def robustness_regret_estimate(
    model: Any,
    env: EnvLike,
    perturbation: Perturbation,
    n_episodes: int = 50,
    seed: int = 0,
    confidence: float = 0.95,
    **evaluate_kwargs: Any,
) -> RegretEstimate:
    """Estimate rho(pi, T) = J(pi) - J(<pi, T>) for ``T = perturbation`` (paired, t-interval).

    Both conditions run through :func:`~lrpg.evaluation.evaluate` with the same ``seed``, so
    episode ``i`` starts from the same state in both. ``J`` here is the undiscounted episode
    return, as in the paper's tables; for the discounted J of Section 2 use an environment that
    ends each step with probability ``1 - gamma`` (the undiscounted return of such an episode is
    an unbiased estimate of the discounted value).

    :param evaluate_kwargs: passed to :func:`~lrpg.evaluation.evaluate` (``deterministic``,
        ``n_envs``, ``progress_bar``, ``perturbation_seed``).
    """
    if perturbation is None:
        raise ValueError("perturbation must be a Perturbation, got None (rho of no noise is 0)")
    clean = evaluate(model, env, None, n_episodes=n_episodes, seed=seed, **evaluate_kwargs)
    noisy = evaluate(model, env, perturbation, n_episodes=n_episodes, seed=seed, **evaluate_kwargs)
    rho, low, high = paired_t_interval(clean.returns, noisy.returns, confidence)
    return RegretEstimate(rho, low, high, float(confidence), clean, noisy)
