"""The per-episode outcome of an evaluation, and the label of a condition."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lrpg.disturbances.base import Perturbation


@dataclass(frozen=True)
class EvaluationResult:
    """Per-episode outcome of :func:`evaluate`.

    :param returns: undiscounted return of episode ``i`` (float64, shape ``(n_episodes,)``).
    :param lengths: number of steps of episode ``i`` (int64).
    :param seeds: reset seed of episode ``i`` (``seed + i``).
    :param perturbation: ``repr`` of the disturbance, ``"clean"`` without one.
    :param deterministic: whether actions were the policy's mode.
    """

    returns: np.ndarray
    lengths: np.ndarray
    seeds: np.ndarray
    perturbation: str = "clean"
    deterministic: bool = True
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return int(self.returns.shape[0])

    @property
    def mean(self) -> float:
        """Mean return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of the returns (``ddof=0``, as SB3's ``evaluate_policy``)."""
        return float(np.std(self.returns))

    @property
    def mean_length(self) -> float:
        """Mean episode length."""
        return float(np.mean(self.lengths))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary with the per-episode lists."""
        return {
            "perturbation": self.perturbation,
            "deterministic": self.deterministic,
            "n_episodes": self.n_episodes,
            "mean": self.mean,
            "std": self.std,
            "mean_length": self.mean_length,
            "returns": self.returns.tolist(),
            "lengths": self.lengths.tolist(),
            "seeds": self.seeds.tolist(),
            **self.info,
        }


def condition_label(perturbation: Perturbation | None) -> str:
    """The label of a condition in results: the perturbation's repr, ``"clean"`` for None."""
    return "clean" if perturbation is None else repr(perturbation)
