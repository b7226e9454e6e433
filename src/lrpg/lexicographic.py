"""The PB-LRL state of LRPG: the Lagrange multiplier, the K1 reference and the loss weights.

Prioritised lexicographic RL (Skalse et al. 2022; the paper's eq. 1) optimises a second
objective K2 (here: minus a robustness loss K_T or K_D) subject to keeping the first, K1 (the
reinforcement-learning objective), near its best value:

.. math::

    \\hat K(\\theta) = (\\beta_1 + \\lambda\\beta_2) K_1(\\theta) + \\beta_2 K_2(\\theta),\\qquad
    \\lambda \\leftarrow \\max\\big(0,\\ \\lambda + \\eta(\\hat k_1 - \\epsilon - K_1(\\theta))\\big).

This module is the bookkeeping of that scheme and nothing else: pure python, no torch, no
policy. The algorithms (:mod:`lrpg.algorithms`) feed it one K1 estimate per update and read back
the weights of the two terms of their loss (eq. 8).

Choices (see ``DESIGN.md``):

* ``k1_hat`` is the mean of the last ``window`` K1 estimates (the authors' code; the paper's
  "estimate of K1(theta')").
* The tolerance is ``epsilon = tolerance * |k1_hat|``, i.e. the constraint
  ``K1 >= k1_hat - tolerance * |k1_hat|``. With ``tolerance = 0.01`` this is the paper's
  "epsilon_t = 0.99 k1_hat" read as the authors' code reads it, and it stays a *relaxation*
  when ``k1_hat`` is negative.
* Robustness is switched off for the first ``warmup_fraction`` of the training steps
  (Appendix C: sparse rewards would otherwise let the robust term win before the task is
  solved once).

Example (exact arithmetic; the constraint is violated by 0.5 at the second step)::

    >>> state = LexicographicState(LexicographicConfig(eta=0.1, tolerance=0.0, window=2))
    >>> state.step(1.0)  # no reference yet: lambda stays 0
    0.0
    >>> state.step(0.5)  # k1_hat = 1.0, K1 = 0.5: lambda += 0.1 * 0.5
    0.05
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

K1Estimate = Literal["surrogate", "return"]
Weighting = Literal["normalised", "paper"]


@dataclass
class LexicographicConfig:
    """Settings of the PB-LRL scheme (eq. 1, Appendix C). Every field is validated."""

    beta1: float = 2.0
    """Learning-rate weight of K1, beta_t^1 (Appendix C: 2)."""

    beta2: float = 1.0
    """Learning-rate weight of the robustness objective, beta_t^2 (Appendix C: 1)."""

    eta: float = 0.001
    """Step size of the Lagrange multiplier update, eta (Appendix C: 0.001)."""

    tolerance: float = 0.01
    """Relative tolerance tau: the constraint is K1 >= k1_hat - tau * |k1_hat| (paper: 0.99 k1_hat)."""

    window: int = 25
    """Number of recent K1 estimates averaged into k1_hat (authors' code: 25)."""

    warmup_fraction: float = 1.0 / 3.0
    """Fraction of the total training steps run without the robust term (Appendix C: 1/3)."""

    k1_estimate: K1Estimate = "surrogate"
    """What K1 is: ``"surrogate"``, the policy-gradient surrogate objective of each gradient step
    (minus the policy loss, as in the authors' code), or ``"return"``, the mean episodic return of
    the recent episodes (SB3's ``ep_info_buffer``), estimated once per rollout."""

    weighting: Weighting = "normalised"
    """How eq. 8's weights enter the loss. ``"paper"``: the actor loss is multiplied by
    ``beta1 + lambda * beta2`` and the robust loss by ``beta2``, as written. ``"normalised"``
    (default): both are divided by ``beta1 + lambda * beta2``, so the actor loss keeps weight 1
    (the learning rate and gradient clipping tuned for the vanilla algorithm keep their meaning)
    and the robust loss gets ``beta2 / (beta1 + lambda * beta2)``: the same direction as the
    paper's update, a different step length."""

    def __post_init__(self) -> None:
        for name in ("beta1", "beta2", "eta", "tolerance"):
            value = getattr(self, name)
            if (
                not isinstance(value, (int, float))
                or isinstance(value, bool)
                or not math.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if value < 0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        if self.beta1 + self.beta2 <= 0:
            raise ValueError(
                f"beta1 + beta2 must be > 0, got beta1={self.beta1!r}, beta2={self.beta2!r}"
            )
        if not isinstance(self.window, int) or isinstance(self.window, bool) or self.window < 1:
            raise ValueError(f"window must be an integer >= 1, got {self.window!r}")
        if (
            not isinstance(self.warmup_fraction, (int, float))
            or isinstance(self.warmup_fraction, bool)
            or not 0.0 <= self.warmup_fraction <= 1.0
        ):
            raise ValueError(
                f"warmup_fraction must be a number in [0, 1], got {self.warmup_fraction!r}"
            )
        if self.k1_estimate not in ("surrogate", "return"):
            raise ValueError(
                f"k1_estimate must be 'surrogate' or 'return', got {self.k1_estimate!r}"
            )
        if self.weighting not in ("normalised", "paper"):
            raise ValueError(f"weighting must be 'normalised' or 'paper', got {self.weighting!r}")

    @classmethod
    def from_value(cls, value: LexicographicConfig | dict[str, Any] | None) -> LexicographicConfig:
        """Build a config from ``None`` (defaults), a dict of fields, or a config (returned as is)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = set(value) - {f for f in cls.__dataclass_fields__}
            if unknown:
                raise ValueError(
                    f"lexicographic has unknown keys {sorted(unknown)}; expected a subset of "
                    f"{sorted(cls.__dataclass_fields__)}"
                )
            return cls(**value)
        raise ValueError(
            f"lexicographic must be a LexicographicConfig, a dict or None, got {type(value).__name__}"
        )


@dataclass
class LexicographicState:
    """Mutable PB-LRL state: the multiplier ``lam`` and the recent K1 estimates.

    Use :meth:`step` once per update of the learner (it is :meth:`update_multiplier` followed by
    :meth:`observe_k1`); read :meth:`weights` to combine the losses and :meth:`robust_active` for
    the warm-up. :meth:`state_dict` / :meth:`load_state_dict` round-trip everything but the config.
    """

    config: LexicographicConfig = field(default_factory=LexicographicConfig)
    lam: float = 0.0
    """The Lagrange multiplier lambda >= 0 (starts at 0, Appendix C)."""
    n_updates: int = 0
    """Number of multiplier updates performed (steps taken with ``active=True``)."""
    history: deque[float] = field(init=False)
    """The last ``config.window`` K1 estimates, oldest first."""

    def __post_init__(self) -> None:
        self.config = LexicographicConfig.from_value(self.config)
        self.history = deque(maxlen=self.config.window)

    @property
    def k1_hat(self) -> float | None:
        """Mean of the recent K1 estimates, or ``None`` before the first one."""
        if not self.history:
            return None
        return math.fsum(self.history) / len(self.history)

    @property
    def threshold(self) -> float | None:
        """The constraint's right-hand side ``k1_hat - tolerance * |k1_hat|`` (``None`` without k1_hat)."""
        k1_hat = self.k1_hat
        if k1_hat is None:
            return None
        return k1_hat - self.config.tolerance * abs(k1_hat)

    def observe_k1(self, k1: float) -> None:
        """Append one K1 estimate to the window that defines ``k1_hat``."""
        self.history.append(_finite("k1", k1))

    def update_multiplier(self, k1: float) -> float:
        """One projected ascent step of eq. 1 on lambda, against the *current* ``k1_hat``.

        ``lam <- max(0, lam + eta * (threshold - k1))``: lambda grows while K1 is below the
        tolerated level and shrinks back to 0 once it is above. The reference ``k1_hat`` is the
        mean of the estimates observed *before* ``k1``; with no reference yet, nothing changes.
        Returns the new lambda.
        """
        k1 = _finite("k1", k1)
        threshold = self.threshold
        if threshold is not None:
            self.lam = max(0.0, self.lam + self.config.eta * (threshold - k1))
            self.n_updates += 1
        return self.lam

    def step(self, k1: float, active: bool = True) -> float:
        """Record one K1 estimate; when ``active``, first update lambda against the old ``k1_hat``.

        During the warm-up the learner calls ``step(k1, active=False)``: the window fills so that
        ``k1_hat`` is ready when robustness starts, and lambda stays where it is (0). Returns lambda.
        """
        if active:
            self.update_multiplier(k1)
        self.observe_k1(k1)
        return self.lam

    def weights(self) -> tuple[float, float]:
        """``(w_k1, w_robust)``: the weights of the actor loss and of the robust loss (eq. 8).

        ``"paper"``: ``(beta1 + lam * beta2, beta2)``. ``"normalised"``: the same pair divided by
        ``beta1 + lam * beta2``, i.e. ``(1, beta2 / (beta1 + lam * beta2))``.
        """
        c = self.config
        w_k1 = c.beta1 + self.lam * c.beta2
        if c.weighting == "paper":
            return w_k1, c.beta2
        if w_k1 == 0.0:  # beta1 = 0 and lambda = 0: the robust term alone
            return 0.0, 1.0
        return 1.0, c.beta2 / w_k1

    def robust_active(self, num_timesteps: int, total_timesteps: int) -> bool:
        """Whether the warm-up is over: ``num_timesteps > warmup_fraction * total_timesteps``.

        Strict, so that ``warmup_fraction=1`` means "never" (the last update of a ``learn`` call
        happens at ``num_timesteps == total_timesteps``) and ``warmup_fraction=0`` means "from the
        first update".
        """
        if total_timesteps < 0 or num_timesteps < 0:
            raise ValueError(
                f"num_timesteps and total_timesteps must be >= 0, got {num_timesteps!r} and {total_timesteps!r}"
            )
        return num_timesteps > self.config.warmup_fraction * total_timesteps

    def state_dict(self) -> dict[str, Any]:
        """Plain-python snapshot: lambda, the K1 window, the update count and the config."""
        return {
            "lam": self.lam,
            "n_updates": self.n_updates,
            "history": list(self.history),
            "config": asdict(self.config),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` snapshot (the config too, when present)."""
        missing = {"lam", "history"} - set(state)
        if missing:
            raise ValueError(
                f"state is missing keys {sorted(missing)}; expected a LexicographicState.state_dict()"
            )
        if "config" in state:
            self.config = LexicographicConfig.from_value(dict(state["config"]))
        lam = _finite("lam", state["lam"])
        if lam < 0:
            raise ValueError(f"lam must be >= 0, got {lam!r}")
        self.lam = lam
        self.n_updates = int(state.get("n_updates", 0))
        self.history = deque(
            (_finite("history", v) for v in state["history"]), maxlen=self.config.window
        )


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value
