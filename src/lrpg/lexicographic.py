"""The PB-LRL state of LRPG: the Lagrange multiplier, the K1 reference and the loss weights.

Prioritised lexicographic RL (Skalse et al. 2022; the paper's eq. 1) optimises a second
objective K2 (here: minus a robustness loss K_T or K_D) subject to keeping the first, K1 (the
return), near its best value:

.. math::

    \\hat K(\\theta) = (\\beta_1 + \\lambda\\beta_2) K_1(\\theta) + \\beta_2 K_2(\\theta),\\qquad
    \\lambda \\leftarrow \\max\\big(0,\\ \\lambda + \\eta\\, v\\big),\\quad
    v = \\frac{\\hat k_1 - \\epsilon - K_1(\\theta)}{|\\hat k_1|}.

This module is the bookkeeping of that scheme and nothing else: pure python, no torch, no
policy. The algorithms (:mod:`lrpg.algorithms`) feed it K1 estimates and read back the weights
of the two terms of their loss (eq. 8); the exact solver :func:`lrpg.theory.tabular_lrpg` uses the
same multiplier rule (:func:`multiplier_step`, defined there) with exact values.

What each quantity is, by default (``docs/algorithms.md`` has the measurements behind it):

* **K1** is an estimate of the return of the current policy, fed by the algorithm (the mean
  episodic return of the recent episodes, ``k1_estimate="return"``). The authors' code used minus
  the minibatch surrogate loss, which for PPO with normalised advantages sits near 0 whatever
  the policy is worth; it stays available as ``k1_estimate="surrogate"``.
* **k1_hat** is the reference level of the first objective (Algorithm 1: "if K1 not
  converged, k1_hat <- K1"): the best smoothed K1 seen so far, where "smoothed" is the mean of
  the last ``window`` estimates (``reference="best"``). It follows K1 up while the first
  objective improves, during the warm-up and after it, and never drifts down with the
  constrained policy. ``reference="mean"`` is the authors' code (the moving mean, which follows
  K1 down).
* **The tolerance** is relative: the constraint is ``K1 >= k1_hat - tolerance * |k1_hat|``
  (the paper's "epsilon_t = 0.99 k1_hat", read so that it stays a relaxation when ``k1_hat`` is
  negative).
* **The violation** is measured in units of the reference, ``v = (threshold - K1) / |k1_hat|``,
  clipped to ``[-1, 1]`` (``violation_scale="reference"``), so that ``eta`` means the same whatever
  the return's units: with ``eta = 1`` a sustained 10% shortfall raises lambda by 0.1 per
  estimate, to O(1) in ten, and a slack constraint lowers it back to 0 the same way.
  ``violation_scale="none"`` is eq. 1 as printed (the return's own units).

:meth:`LexicographicConfig.authors_code` gives the settings of the authors' released code.

Example (exact arithmetic; relative tolerance 0, the reference is 2, K1 falls to 1.5)::

    >>> state = LexicographicState(LexicographicConfig(eta=0.5, tolerance=0.0, window=1))
    >>> state.step(2.0)  # no reference yet: lambda stays 0, k1_hat becomes 2
    0.0
    >>> state.step(1.5)  # v = (2 - 1.5) / 2 = 0.25: lambda += 0.5 * 0.25
    0.125
    >>> state.k1_hat  # the reference does not follow K1 down
    2.0
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

# eq. 1's projected step ``max(0, lam + eta * violation)``: one definition, in the exact tabular
# solver (the lowest layer), used here too
from lrpg._checks import NONNEGATIVE, UNIT_INTERVAL, Bounds, check_number
from lrpg.theory.tabular_lrpg import multiplier_step

__all__ = ["LexicographicConfig", "LexicographicState", "multiplier_step"]

K1Estimate = Literal["return", "surrogate"]
Reference = Literal["best", "mean"]
ViolationScale = Literal["reference", "none"]
Weighting = Literal["normalised", "paper"]

_CHOICES: dict[str, tuple[str, ...]] = {
    "k1_estimate": ("return", "surrogate"),
    "reference": ("best", "mean"),
    "violation_scale": ("reference", "none"),
    "weighting": ("normalised", "paper"),
}


@dataclass
class LexicographicConfig:
    """Settings of the PB-LRL scheme (eq. 1, Appendix C). Every field is validated."""

    beta1: float = 2.0
    """Learning-rate weight of K1, beta_t^1 (Appendix C: 2)."""

    beta2: float = 1.0
    """Learning-rate weight of the robustness objective, beta_t^2 (Appendix C: 1)."""

    eta: float = 1.0
    """Step size of the Lagrange multiplier: lambda moves by ``eta * v`` per K1 estimate, ``v``
    the violation (relative to the reference by default, see ``violation_scale``). The paper's
    0.001 is in the return's own units, on a surrogate that sits near 0: it never moved lambda
    (``docs/algorithms.md``)."""

    tolerance: float = 0.01
    """Relative tolerance tau: the constraint is K1 >= k1_hat - tau * |k1_hat| (paper: 0.99 k1_hat)."""

    window: int = 5
    """Number of recent K1 estimates averaged into the smoothed K1 that defines ``k1_hat``."""

    warmup_fraction: float = 1.0 / 3.0
    """Fraction of the total training steps run without the robust term (Appendix C: 1/3)."""

    k1_estimate: K1Estimate = "return"
    """What K1 is: ``"return"`` (default), the mean undiscounted return of the recent episodes
    (SB3's ``ep_info_buffer``: the last ``stats_window_size`` episodes), one estimate per update
    in which new episodes ended; or ``"surrogate"``, the authors' code: minus the policy loss of
    each applied minibatch step (PPO's clipped surrogate, A2C's ``mean(A log pi)``, SAC's actor
    loss), which is not a measure of return."""

    reference: Reference = "best"
    """How ``k1_hat`` follows K1: ``"best"`` (default), the highest mean of ``window``
    consecutive K1 estimates seen so far (it rises while K1 improves and never falls);
    ``"mean"``, the authors' code, the mean of the last ``window`` estimates (it falls with K1,
    so the constraint drifts down with the constrained policy)."""

    violation_scale: ViolationScale = "reference"
    """``"reference"`` (default): the violation is ``(threshold - K1) / |k1_hat|`` clipped to
    ``[-1, 1]`` (``|k1_hat| = 0`` counts as 1), a fraction of the reference whatever the
    return's units. ``"none"``: ``threshold - K1`` as eq. 1 prints it."""

    weighting: Weighting = "normalised"
    """How eq. 8's weights enter the loss. ``"paper"``: the actor loss is multiplied by
    ``beta1 + lambda * beta2`` and the robust loss by ``beta2``, as written. ``"normalised"``
    (default): both are divided by ``beta1 + lambda * beta2``, so the actor loss keeps weight 1
    (the learning rate and gradient clipping tuned for the vanilla algorithm keep their meaning)
    and the robust loss gets ``beta2 / (beta1 + lambda * beta2)``: the same direction as the
    paper's update, a different step length."""

    def __post_init__(self) -> None:
        for name in ("beta1", "beta2", "eta", "tolerance"):
            check_number(name, getattr(self, name), NONNEGATIVE)
        if self.beta1 + self.beta2 <= 0:
            raise ValueError(
                f"beta1 + beta2 must be > 0, got beta1={self.beta1!r}, beta2={self.beta2!r}"
            )
        check_number("window", self.window, Bounds(low=1, integer=True))
        check_number("warmup_fraction", self.warmup_fraction, UNIT_INTERVAL)
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                expected = " or ".join(repr(a) for a in allowed)
                raise ValueError(f"{name} must be {expected}, got {getattr(self, name)!r}")

    @classmethod
    def authors_code(cls, **overrides: Any) -> LexicographicConfig:
        """The settings of the authors' released code (DESIGN.md), for comparison runs.

        K1 is minus the minibatch surrogate, ``k1_hat`` the mean of its last 25 values, lambda
        moves by ``0.002 * (threshold - K1)`` in the surrogate's units. ``overrides`` replace
        single fields (e.g. ``tolerance``).
        """
        base = cls(
            eta=0.002, window=25, k1_estimate="surrogate", reference="mean", violation_scale="none"
        )
        return replace(base, **overrides)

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
    """Mutable PB-LRL state: the multiplier ``lam``, the reference ``k1_hat`` and recent K1s.

    Call :meth:`step` once per K1 estimate (the algorithms do: once per rollout with
    ``k1_estimate="return"``, once per applied optimiser step with ``"surrogate"``); read
    :meth:`weights` to combine the losses and :meth:`robust_active` for the warm-up.
    :meth:`state_dict` / :meth:`load_state_dict` round-trip everything as plain python.
    """

    config: LexicographicConfig = field(default_factory=LexicographicConfig)
    lam: float = 0.0
    """The Lagrange multiplier lambda >= 0 (starts at 0, Appendix C)."""
    n_updates: int = 0
    """Number of multiplier updates performed (steps taken with ``active=True`` and a reference)."""
    k1_hat: float | None = None
    """The reference level of K1 (``None`` before the first estimate); see ``config.reference``."""
    history: deque[float] = field(init=False)
    """The last ``config.window`` K1 estimates, oldest first."""

    def __post_init__(self) -> None:
        self.config = LexicographicConfig.from_value(self.config)
        self.history = deque(maxlen=self.config.window)

    @property
    def threshold(self) -> float | None:
        """The constraint's right-hand side ``k1_hat - tolerance * |k1_hat|`` (``None`` without k1_hat)."""
        if self.k1_hat is None:
            return None
        return self.k1_hat - self.config.tolerance * abs(self.k1_hat)

    def violation(self, k1: float) -> float | None:
        """How far ``k1`` is below the threshold (negative: slack), scaled as configured.

        ``None`` before there is a reference.
        """
        threshold = self.threshold
        if threshold is None or self.k1_hat is None:
            return None
        shortfall = threshold - _finite("k1", k1)
        if self.config.violation_scale == "none":
            return shortfall
        scale = abs(self.k1_hat) if self.k1_hat != 0.0 else 1.0
        return min(1.0, max(-1.0, shortfall / scale))

    def observe_k1(self, k1: float) -> None:
        """Add one K1 estimate to the window and update the reference ``k1_hat`` from it."""
        self.history.append(_finite("k1", k1))
        # the mean, kept within the window's range (the division may round past it)
        smoothed = math.fsum(self.history) / len(self.history)
        smoothed = min(max(smoothed, min(self.history)), max(self.history))
        if self.config.reference == "mean" or self.k1_hat is None:
            self.k1_hat = smoothed
        else:
            self.k1_hat = max(self.k1_hat, smoothed)

    def update_multiplier(self, k1: float) -> float:
        """One step of eq. 1 on lambda against the *current* reference (``multiplier_step``).

        Lambda grows while K1 is below the tolerated level and shrinks back to 0 once it is
        above. With no reference yet, nothing changes. Returns the new lambda.
        """
        violation = self.violation(k1)
        if violation is not None:
            self.lam = multiplier_step(self.lam, violation, self.config.eta)
            self.n_updates += 1
        return self.lam

    def step(self, k1: float, active: bool = True) -> float:
        """Record one K1 estimate; when ``active``, first update lambda against the old ``k1_hat``.

        During the warm-up the learner calls ``step(k1, active=False)``: the reference follows
        K1 and lambda stays where it is (0). Returns lambda.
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
        """Plain-python snapshot: lambda, the reference, the K1 window, the update count, the config."""
        return {
            "lam": self.lam,
            "k1_hat": self.k1_hat,
            "n_updates": self.n_updates,
            "history": list(self.history),
            "config": asdict(self.config),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` snapshot (the config too, when present).

        Snapshots written before ``k1_hat`` was stored take it from the window, as then defined.
        """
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
        k1_hat = state.get("k1_hat")
        if k1_hat is None and self.history:
            k1_hat = math.fsum(self.history) / len(self.history)
        self.k1_hat = None if k1_hat is None else _finite("k1_hat", k1_hat)


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value
