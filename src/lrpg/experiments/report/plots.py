"""The report's plots: learning curves, utility against robustness, the tolerance trade-off."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from lrpg.experiments.methods import COLUMN_LABELS
from lrpg.experiments.paper import (
    ENV_SHORT,
    condition_label,
    env_stem,
)
from lrpg.experiments.report.plateau import seeds_on_grid
from lrpg.experiments.report.statistics import (
    tradeoff_conditions,
)
from lrpg.experiments.rundir import atomic_save


def save_figure(fig: object, out: Path, stem: str) -> Path:
    """Lay out ``fig``, write it atomically to ``out/<stem>.png`` (120 dpi) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()  # type: ignore[attr-defined]
    path = out / f"{stem}.png"
    atomic_save(path, lambda p: fig.savefig(p, dpi=120))  # type: ignore[attr-defined]
    plt.close(fig)
    return path


def plot_learning_curves(curves: pd.DataFrame, out: Path, points: int = 100) -> list[Path]:
    """One PNG per environment: per method (the paper's name), the median over seeds of
    ``rollout/ep_rew_mean`` on a common grid, shaded with the agents' range (min to max). With
    two agents a normal interval of the mean ran outside the returns' own range."""
    import matplotlib

    from lrpg.experiments.curves import agents_band, method_label

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    colors = {m: f"C{i % 10}" for i, m in enumerate(sorted(curves["method"].unique()))}
    for env_id, env_curves in curves.groupby("env_id"):
        fig, ax = plt.subplots(figsize=(6, 4))
        for method, group in env_curves.groupby("method"):
            grid, (values,) = seeds_on_grid(group, ["return"], points)
            median, low, high = agents_band(values)
            color = colors[method]
            ax.plot(grid, median, color=color, label=f"{method_label(method)} (n={len(values)})")
            ax.fill_between(grid, low, high, color=color, alpha=0.2)
        ax.set_xlabel("timesteps")
        ax.set_ylabel("episode return (training)")
        ax.set_title(ENV_SHORT.get(env_id, env_id))
        ax.legend(fontsize="small")
        written.append(save_figure(fig, out, f"learning_{env_stem(env_id)}"))
    return written


def plot_constraint_traces(traces: pd.DataFrame, out: Path, points: int = 100) -> list[Path]:
    """One PNG per environment with LRPG runs (``constraint_<env>.png``): above, per method, the
    median over seeds of the training return (solid) and of the bound
    ``k1_hat - tolerance * |k1_hat|`` (dashed); below, the median multiplier lambda, shaded with
    the agents' range. Where lambda is 0 the constraint is slack; it rises while the return is
    under the bound. :func:`~lrpg.experiments.report.loading.constraint_traces` gives ``traces``."""
    import matplotlib

    from lrpg.experiments.curves import agents_band, method_label

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    colors = {m: f"C{i % 10}" for i, m in enumerate(sorted(traces["method"].unique()))}
    for env_id, env_traces in traces.groupby("env_id"):
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
        for method, group in env_traces.groupby("method"):
            grid, (returns, bounds, lams) = seeds_on_grid(
                group, ["return", "threshold", "lam"], points
            )
            color, label = colors[method], f"{method_label(method)} (n={len(returns)})"
            top.plot(grid, np.median(returns, axis=0), color=color, label=label)
            top.plot(grid, np.median(bounds, axis=0), color=color, ls="--")
            median, low, high = agents_band(lams)
            bottom.plot(grid, median, color=color)
            bottom.fill_between(grid, low, high, color=color, alpha=0.2)
        top.set_ylabel("return (solid), bound (dashed)")
        top.set_title(f"{ENV_SHORT.get(env_id, env_id)}: the lexicographic constraint")
        top.legend(fontsize="small")
        bottom.set_ylabel("lambda")
        bottom.set_xlabel("timesteps")
        written.append(save_figure(fig, out, f"constraint_{env_stem(env_id)}"))
    return written


def plot_utility_robustness(entries: pd.DataFrame, out: Path) -> list[Path]:
    """One PNG per environment: utility (clean median return, x) against robustness regret rho
    (y, with its 95% interval), one panel per perturbed condition, one point per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    methods = sorted(entries["method"].unique())
    colors = {m: f"C{i % 10}" for i, m in enumerate(methods)}  # one colour per method, all panels
    for env_id, env_entries in entries.groupby("env_id"):
        clean = env_entries[env_entries["condition"] == "clean"].set_index("method")["median"]
        perturbed = [c for c in env_entries["condition"].unique() if c != "clean"]
        if clean.empty or not perturbed:
            continue
        fig, axes = plt.subplots(
            1, len(perturbed), figsize=(3.2 * len(perturbed), 3.2), squeeze=False
        )
        for ax, condition in zip(axes[0], perturbed, strict=True):
            rows = env_entries[env_entries["condition"] == condition]
            for row in rows.itertuples(index=False):
                if row.method not in clean.index or np.isnan(row.regret):
                    continue
                err = [[row.regret - row.regret_low], [row.regret_high - row.regret]]
                ax.errorbar(
                    clean[row.method],
                    row.regret,
                    yerr=err,
                    fmt="o",
                    capsize=3,
                    color=colors[row.method],
                    label=row.method,
                )
            ax.set_title(condition_label(condition))
            ax.set_xlabel("utility: clean return")
        axes[0][0].set_ylabel("robustness regret rho")
        axes[0][-1].legend(fontsize="x-small")
        fig.suptitle(ENV_SHORT.get(env_id, env_id))
        written.append(save_figure(fig, out, f"utility_robustness_{env_stem(env_id)}"))
    return written


def plot_tradeoff(table: pd.DataFrame, out: Path) -> list[Path]:
    """One PNG per environment of a :func:`tradeoff_table`: against the tolerance (x), the clean
    return (IQM with its 95% interval; the first panel) and the regret rho under each perturbed
    condition (one panel each, mean with its 95% interval), one line per lexicographic method;
    the vanilla method is a dashed horizontal line with its interval as a band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for env_id, env_table in table.groupby("env_id", sort=False):
        conditions = [
            c for c in tradeoff_conditions(env_table) if env_table[f"rho_{c}"].notna().any()
        ]
        panels = [("iqm", "clean return (IQM)")] + [
            (f"rho_{c}", f"rho under {condition_label(c)}") for c in conditions
        ]
        fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 3.2), squeeze=False)
        swept = env_table[env_table["role"] == "lexicographic"]
        tolerances = sorted(swept["tolerance"].unique())
        for ax, (key, title) in zip(axes[0], panels, strict=True):
            low, high = f"{key}_low", f"{key}_high"  # iqm_low, rho_T1_low, ...
            for row in env_table[env_table["role"] == "vanilla"].to_dict("records"):
                label = f"{COLUMN_LABELS[row['column']][0]} (vanilla)"
                ax.axhline(row[key], color="0.3", linestyle="--", label=label)
                ax.axhspan(row[low], row[high], color="0.5", alpha=0.2)
            for i, (method, group) in enumerate(swept.groupby("column", sort=True)):
                group = group.sort_values("tolerance")
                x = group["tolerance"].to_numpy()
                y = group[key].to_numpy()
                err = np.stack([y - group[low].to_numpy(), group[high].to_numpy() - y])
                ax.errorbar(
                    x,
                    y,
                    yerr=err,
                    fmt="o-",
                    capsize=3,
                    color=f"C{i % 10}",
                    label=COLUMN_LABELS[method][0],
                )
            if tolerances and min(tolerances) > 0:
                ax.set_xscale("log")
            ax.set_xticks(tolerances)
            ax.set_xticklabels([f"{t:g}" for t in tolerances])
            ax.minorticks_off()
            ax.set_xlabel("tolerance")
            ax.set_title(title)
        axes[0][0].legend(fontsize="x-small")
        fig.suptitle(f"{ENV_SHORT.get(env_id, env_id)}: utility-robustness trade-off")
        written.append(save_figure(fig, out, f"tradeoff_{env_stem(env_id)}"))
    return written
