"""The tolerance axis of a sweep (``lrpg sweep --tolerances 0.01,0.05,0.3``).

A lexicographic method (one whose method options hold ``lexicographic``: LR-PPO, LR-A2C,
LR-SAC) runs once per tolerance, with ``method_options.lexicographic.tolerance`` set in its run
config; the other methods (PPO, A2C, SA-PPO, SAC) run once, as without the axis. Such a run is
named after its *variant*, ``<method>-tol<tolerance>`` (``lr_ppo_ku-tol0.05``), in its run
directory and in the report, so that runs with different tolerances are never pooled.

>>> validate_tolerances([0.01, 0.3])
[0.01, 0.3]
>>> variant_name("lr_ppo_ku", 0.05)
'lr_ppo_ku-tol0.05'
>>> takes_tolerance("lr_a2c_kd"), takes_tolerance("sa_ppo_k1")
(True, False)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from lrpg.experiments.methods import get_method
from lrpg.experiments.run_config import RunConfig

#: where a run config holds the tolerance of the lexicographic constraint
TOLERANCE_PATH: tuple[str, ...] = ("method_options", "lexicographic", "tolerance")

#: the separator between a method's name and its tolerance in a variant name
VARIANT_INFIX = "-tol"


def validate_tolerances(values: Sequence[Any]) -> list[float]:
    """The tolerances of the axis as floats; refuse (``ValueError`` naming ``--tolerances``)
    anything that is not a finite number >= 0, and duplicates (``0.1`` and ``0.10`` are one)."""
    tolerances: list[float] = []
    for value in values:
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or value < 0
        ):
            raise ValueError(
                f"--tolerances: {value!r} is not a finite number >= 0 (the relative loss of "
                f"return the lexicographic constraint allows, e.g. 0.05); got {list(values)}"
            )
        tolerances.append(float(value))
    repeated = sorted({t for t in tolerances if tolerances.count(t) > 1})
    if repeated:
        raise ValueError(f"--tolerances lists {repeated} more than once: {list(values)}")
    return tolerances


def parse_tolerances(text: str) -> list[float]:
    """``"0.01,0.05,0.3"`` -> ``[0.01, 0.05, 0.3]`` (validated by :func:`validate_tolerances`)."""
    values: list[float] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            values.append(float(part))
        except ValueError:
            raise ValueError(
                f"--tolerances {text!r}: {part!r} is not a number; expected comma-separated "
                "numbers >= 0 (e.g. 0.01,0.05,0.3)"
            ) from None
    if not values:
        raise ValueError(f"--tolerances {text!r} names no tolerance (e.g. 0.01,0.05,0.3)")
    return validate_tolerances(values)


def takes_tolerance(method: str) -> bool:
    """Whether ``method`` has a lexicographic constraint (and so a tolerance)."""
    return "lexicographic" in get_method(method).default_options()


def variant_name(method: str, tolerance: float | None) -> str:
    """``<method>-tol<tolerance>`` (the shortest text that reads back as the same float), or
    ``method`` itself for ``None``."""
    if tolerance is None:
        return method
    return f"{method}{VARIANT_INFIX}{float(tolerance)!r}"


def run_variants(method: str, tolerances: Sequence[float]) -> list[tuple[str, float | None]]:
    """``(variant name, tolerance or None)`` of each run a method gets per environment and seed:
    one per tolerance for a lexicographic method, one (``None``) otherwise or without the axis."""
    if not tolerances or not takes_tolerance(method):
        return [(method, None)]
    return [(variant_name(method, t), float(t)) for t in tolerances]


def with_tolerance(config: RunConfig, tolerance: float) -> RunConfig:
    """A copy of a resolved run config with ``method_options.lexicographic.tolerance`` set,
    validated again."""
    if not takes_tolerance(config.method):
        raise ValueError(f"method {config.method!r} has no lexicographic tolerance")
    updated = config.copy()
    updated.method_options.setdefault("lexicographic", {})["tolerance"] = float(tolerance)
    updated.validate()
    return updated


def run_tolerance(config: RunConfig | Mapping[str, Any]) -> float | None:
    """The tolerance a run config (typed, or a ``config.yaml`` as read) sets explicitly
    (``method_options.lexicographic.tolerance``), or ``None`` (no lexicographic constraint, or
    the algorithm's default tolerance)."""
    node: Any = config.as_dict() if isinstance(config, RunConfig) else config
    for key in TOLERANCE_PATH:
        if not isinstance(node, Mapping) or key not in node:
            return None
        node = node[key]
    return float(node)


def check_no_tolerance_override(overrides: Iterable[str]) -> None:
    """Refuse a ``--set method_options.lexicographic.tolerance=...`` beside ``--tolerances``
    (which of the two would hold is not obvious)."""
    from lrpg.experiments.config import parse_override

    for text in overrides:
        _, path, _ = parse_override(text)
        if tuple(path) == TOLERANCE_PATH:
            raise ValueError(
                f"--tolerances and --set {text!r} both set the tolerance; use one of them"
            )
