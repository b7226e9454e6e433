"""When has a learning curve plateaued? The measurement behind the ``converged`` preset's budgets.

The paper trains for fixed step counts (Tables 3 and 6), up to 8M steps per agent, about a day of
a 2-core machine for Table 1. The ``converged`` preset (``configs/presets.yaml``) trains instead
for a budget at which every method's learning curve has measurably stopped rising; this module
measures that from committed runs, so the budget is chosen from data and can be rechecked.

The curve of a method on an environment is the median over its agents (seeds) of the training
return (SB3's ``rollout/ep_rew_mean``, the mean of the last 100 episodes) on the grid of
timesteps every agent covers (:func:`seeds_on_grid`), smoothed by a centred moving average over
``smooth`` grid points. Its **final level** is the mean of the smoothed curve over the last
``final_fraction`` of the grid, and its **rise** the smoothed curve's range (max - min). The
**plateau step** is the first grid step from which the smoothed curve stays within
``tolerance * rise`` of the final level until the end of the run. A curve **has plateaued** when
its plateau step is at most ``(1 - flat_fraction)`` of the run, i.e. it was flat over at least the
last ``flat_fraction`` of the steps; otherwise the run may have stopped while still learning, and
it says nothing about a longer budget.

A curve that never rose (an agent family that did not learn) also "plateaus"; its final level
says so, and :func:`plateau_table` reports both, so a reader never mistakes failure for
convergence. The training return is the stochastic policy's: the protocol's deterministic clean
score can still change after it is flat (docs/results.md compares the two).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: defaults of :func:`plateau_table`: the band around the final level, as a fraction of the rise,
#: and the part of the run a curve must stay in it to count as plateaued
TOLERANCE = 0.05
FLAT_FRACTION = 0.5

PLATEAU_COLUMNS = [
    "env_id",
    "method",
    "agents",
    "steps",
    "final",
    "rise",
    "plateau_step",
    "plateaued",
]


def seeds_on_grid(
    group: pd.DataFrame, columns: list[str], points: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``columns`` of each seed of ``group`` interpolated on a common grid of ``points``
    timesteps (the span every seed covers): the grid, and per column a (seeds, points) array."""
    per_seed = [g.sort_values("timesteps") for _, g in group.groupby("seed")]
    start = max(g["timesteps"].min() for g in per_seed)
    stop = min(g["timesteps"].max() for g in per_seed)
    grid = np.linspace(start, stop, points) if stop > start else np.array([start])
    return grid, [
        np.stack([np.interp(grid, g["timesteps"], g[column]) for g in per_seed])
        for column in columns
    ]


def _smoothed(curve: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of ``curve`` over ``window`` points (shrinking at the ends, so the
    result has the curve's length and its first and last points stay unbiased by padding)."""
    half = window // 2
    sums = np.concatenate([[0.0], np.cumsum(curve)])
    lo = np.clip(np.arange(len(curve)) - half, 0, len(curve))
    hi = np.clip(np.arange(len(curve)) + half + 1, 0, len(curve))
    return (sums[hi] - sums[lo]) / (hi - lo)


def plateau_step(
    grid: np.ndarray,
    curve: np.ndarray,
    tolerance: float = TOLERANCE,
    smooth: int = 5,
    final_fraction: float = 0.1,
) -> tuple[float, float, float]:
    """The plateau of one curve sampled at the timesteps ``grid`` (see the module docstring).

    :returns: ``(plateau step, final level, rise)``.
    :raises ValueError: on empty or mismatched input, or parameters out of range.
    """
    grid = np.asarray(grid, dtype=float)
    curve = np.asarray(curve, dtype=float)
    if grid.ndim != 1 or grid.shape != curve.shape or len(grid) == 0:
        raise ValueError(
            f"grid and curve must be 1-D of one non-zero length, got {grid.shape} and {curve.shape}"
        )
    if not np.all(np.isfinite(curve)):
        raise ValueError("the curve has non-finite values")
    if not 0 < tolerance < 1:
        raise ValueError(f"tolerance must be in (0, 1), got {tolerance}")
    if not 0 < final_fraction <= 1:
        raise ValueError(f"final_fraction must be in (0, 1], got {final_fraction}")
    if smooth < 1:
        raise ValueError(f"smooth must be >= 1, got {smooth}")
    smoothed = _smoothed(curve, smooth)
    tail = max(1, int(round(final_fraction * len(smoothed))))
    final = float(smoothed[-tail:].mean())
    rise = float(smoothed.max() - smoothed.min())
    outside = np.nonzero(np.abs(smoothed - final) > tolerance * rise)[0]
    first_inside = int(outside[-1]) + 1 if len(outside) else 0
    return float(grid[min(first_inside, len(grid) - 1)]), final, rise


def plateau_table(
    curves: pd.DataFrame,
    tolerance: float = TOLERANCE,
    flat_fraction: float = FLAT_FRACTION,
    points: int = 100,
    smooth: int = 5,
) -> pd.DataFrame:
    """Per environment and method, the plateau of the median training curve over its agents.

    ``curves``: :func:`~lrpg.experiments.report.loading.learning_curves` rows (env_id, method,
    seed, timesteps, return). Columns: :data:`PLATEAU_COLUMNS` -- ``agents``, ``steps`` (the
    last grid step: the span every agent covers), ``final``, ``rise``, ``plateau_step`` and
    ``plateaued`` (``plateau_step <= (1 - flat_fraction) * steps``).
    """
    if not 0 < flat_fraction < 1:
        raise ValueError(f"flat_fraction must be in (0, 1), got {flat_fraction}")
    rows = []
    for (env_id, method), group in curves.groupby(["env_id", "method"], sort=True):
        grid, (values,) = seeds_on_grid(group, ["return"], points)
        step, final, rise = plateau_step(
            grid, np.median(values, axis=0), tolerance=tolerance, smooth=smooth
        )
        rows.append(
            {
                "env_id": env_id,
                "method": method,
                "agents": len(values),
                "steps": float(grid[-1]),
                "final": final,
                "rise": rise,
                "plateau_step": step,
                "plateaued": bool(step <= (1 - flat_fraction) * grid[-1]),
            }
        )
    return pd.DataFrame(rows, columns=PLATEAU_COLUMNS)


def render_plateaus(
    table: pd.DataFrame, tolerance: float = TOLERANCE, flat_fraction: float = FLAT_FRACTION
) -> str | None:
    """The plateau table (made with ``tolerance`` and ``flat_fraction``) as Markdown; None when
    there are no training curves."""
    if table.empty:
        return None
    from lrpg.experiments.curves import method_label
    from lrpg.experiments.paper import ENV_SHORT

    lines = [
        "**Learning-curve plateaus** (median training return over agents; the plateau step is "
        f"where it comes within {tolerance:.0%} of its rise of the final level and stays; "
        f"plateaued: flat over at least the last {flat_fraction:.0%} of the run)\n",
        "| environment | method | agents | steps | final return | plateau step | plateaued |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {ENV_SHORT.get(row.env_id, row.env_id)} | {method_label(row.method)} | "
            f"{row.agents} | {row.steps:,.0f} | {row.final:.2f} | {row.plateau_step:,.0f} | "
            f"{'yes' if row.plateaued else 'no'} |"
        )
    return "\n".join(lines) + "\n"
