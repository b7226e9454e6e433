"""The report: the paper's tables (Markdown, LaTeX, CSV) and plots, from complete runs only.

Statistics per table entry (environment, method, condition), over the agents (seeds):

* ``median`` ± ``std``: the median over agents of each agent's mean return, and the standard
  deviation (``ddof=0``) of those means across agents -- the paper's entry (Section 6: "scores
  of the median agent"; DESIGN.md: ± is the std across agents);
* ``iqm`` with ``[iqm_low, iqm_high]``: rliable's interquartile mean of the agents' means with a
  95% stratified-bootstrap percentile interval;
* ``regret`` with ``[regret_low, regret_high]``: the robustness regret rho(pi, T) = J(pi) -
  J(<pi, T>) (Section 2), estimated per agent as its clean mean return minus its mean return
  under the condition (episodes share seeds, so the difference is paired), averaged over agents,
  with a 95% stratified-bootstrap interval over agents (rliable).

SA-PPO is trained with several kappas; as in Appendix C its column holds, per environment and
condition, the kappa with the best median (the chosen kappa is kept in the CSV). Runs of a
tolerance sweep (``lrpg sweep --tolerances``) are the variants ``<method>-tol<t>`` of their
method: the paper's tables keep, like SA-PPO's kappas, the best variant per entry, and the
trade-off table and plot (:func:`tradeoff_table`, :func:`plot_tradeoff`) show every tolerance
against the vanilla method of the family.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lrpg.experiments.methods import COLUMN_LABELS, get_method
from lrpg.experiments.paper import (  # noqa: F401  (LAYOUTS, TableLayout: re-exported)
    CONTINUOUS_ENV_IDS,
    ENV_SHORT,
    LAYOUTS,
    MINIGRID_ENV_IDS,
    TABLE_COLUMNS,
    TableLayout,
    attack_eps,
    condition_label,
)
from lrpg.experiments.rundir import PROGRESS_FILE, RunDir, atomic_save, atomic_write_text
from lrpg.experiments.tolerances import run_tolerance, variant_name

ENTRY_KEYS = ("env_id", "column", "condition")


#: the paper's tables and environment groups (re-exported from lrpg.experiments.paper)
MINIGRID = MINIGRID_ENV_IDS
CONTINUOUS = CONTINUOUS_ENV_IDS


def env_stem(env_id: str) -> str:
    """The short name of an environment in file names (``lrpg/SignMatch-v0`` -> ``SignMatch``;
    an unknown namespaced id keeps its name with ``/`` as ``-``)."""
    return ENV_SHORT.get(env_id, env_id).replace("/", "-")


# ----------------------------------------------------------------------------------------------
# loading
# ----------------------------------------------------------------------------------------------
def find_runs(sweep_dirs: Iterable[str | os.PathLike[str]]) -> list[RunDir]:
    """Complete runs (``DONE`` present) under the given sweep or run directories."""
    runs: list[RunDir] = []
    for root in map(Path, sweep_dirs):
        if not root.is_dir():
            raise ValueError(f"report input {str(root)!r} is not a directory")
        candidates = [root] if RunDir(root).config_path.exists() else sorted(root.iterdir())
        for path in candidates:
            if path.is_dir() and not path.name.startswith("_") and RunDir(path).is_complete:
                runs.append(RunDir(path))
    return runs


def load_episodes(runs: Sequence[RunDir]) -> pd.DataFrame:
    """One row per evaluation episode: env_id, method, column, algo, seed, condition,
    episode, return, length, tolerance.

    ``tolerance`` is the lexicographic tolerance the run's config sets explicitly (NaN when it
    sets none); such a run's ``method`` is its variant, ``<method>-tol<t>``."""
    rows: list[dict[str, Any]] = []
    for run in runs:
        evaluation = run.read_evaluation()
        info = evaluation["run"]
        column = get_method(info["method"]).column
        tolerance = run_tolerance(run.read_config()) if run.config_path.exists() else None
        for condition, data in evaluation["conditions"].items():
            for episode, (ret, length) in enumerate(
                zip(data["returns"], data["lengths"], strict=True)
            ):
                rows.append(
                    {
                        "env_id": info["env_id"],
                        "method": variant_name(info["method"], tolerance),
                        "column": column,
                        "algo": info["algo"],
                        "seed": info["seed"],
                        "condition": condition,
                        "episode": episode,
                        "return": float(ret),
                        "length": int(length),
                        "tolerance": float("nan") if tolerance is None else tolerance,
                    }
                )
    columns = [
        "env_id",
        "method",
        "column",
        "algo",
        "seed",
        "condition",
        "episode",
        "return",
        "length",
        "tolerance",
    ]
    return pd.DataFrame(rows, columns=columns)


def agent_scores(episodes: pd.DataFrame) -> pd.DataFrame:
    """Each agent's mean return per condition: env_id, method, column, algo, seed, condition,
    score."""
    keys = ["env_id", "method", "column", "algo", "seed", "condition"]
    return episodes.groupby(keys, sort=True)["return"].mean().rename("score").reset_index()


# ----------------------------------------------------------------------------------------------
# statistics
# ----------------------------------------------------------------------------------------------
def _interval(
    values: np.ndarray, aggregate: str, reps: int, seed: int
) -> tuple[float, float, float]:
    """rliable point estimate and 95% stratified-bootstrap percentile interval of ``values``
    (agents; one task) under ``aggregate`` (``iqm`` or ``mean``)."""
    from lrpg.experiments._rliable import library, metrics

    func = {"iqm": metrics.aggregate_iqm, "mean": metrics.aggregate_mean}[aggregate]
    scores = {"x": np.asarray(values, dtype=float).reshape(-1, 1)}
    with warnings.catch_warnings():
        # arch warns that rliable's random_state= will change meaning; the draws are the same
        warnings.filterwarnings("ignore", category=FutureWarning, module="arch")
        point, interval = library.get_interval_estimates(
            scores,
            lambda s: np.array([func(s)]),
            reps=reps,
            random_state=np.random.RandomState(seed),
        )
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def summarize(episodes: pd.DataFrame, reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """One row per (env_id, method, condition) with the module docstring's statistics, and
    the method's ``tolerance`` (NaN without one)."""
    scores = agent_scores(episodes)
    tolerances = (
        episodes.groupby(["env_id", "method"])["tolerance"].first()
        if "tolerance" in episodes
        else pd.Series(dtype=float)
    )
    clean = scores[scores["condition"] == "clean"].set_index(["env_id", "method", "seed"])["score"]
    rows: list[dict[str, Any]] = []
    for (env_id, method, condition), group in scores.groupby(
        ["env_id", "method", "condition"], sort=True
    ):
        values = group["score"].to_numpy()
        iqm, iqm_low, iqm_high = _interval(values, "iqm", reps, seed)
        row: dict[str, Any] = {
            "env_id": env_id,
            "method": method,
            "column": group["column"].iloc[0],
            "algo": group["algo"].iloc[0],
            "condition": condition,
            "n_agents": int(len(values)),
            "median": float(np.median(values)),
            "std": float(np.std(values)),
            "iqm": iqm,
            "iqm_low": iqm_low,
            "iqm_high": iqm_high,
        }
        keys = [(env_id, method, s) for s in group["seed"]]
        if all(key in clean.index for key in keys):
            regrets = clean.loc[keys].to_numpy() - values
            row["regret"], row["regret_low"], row["regret_high"] = _interval(
                regrets, "mean", reps, seed
            )
        else:
            row["regret"] = row["regret_low"] = row["regret_high"] = float("nan")
        row["tolerance"] = float(tolerances.get((env_id, method), float("nan")))
        rows.append(row)
    return pd.DataFrame(rows)


def table_entries(summary: pd.DataFrame) -> pd.DataFrame:
    """One row per table entry (env_id, column, condition): methods that share a column (SA-PPO's
    kappas) are reduced to the one with the best median; ``method`` says which."""
    if summary.empty:
        return summary.assign(best=pd.Series(dtype=bool))
    order = summary.sort_values(["median", "method"], ascending=[False, True])
    entries = order.groupby(list(ENTRY_KEYS), sort=True).head(1).copy()
    entries["best"] = False
    for (_, _, _), group in entries.groupby(["env_id", "condition", "algo"]):
        # the best as displayed: every entry whose 2-decimal median equals the top one (ties bold)
        shown = group["median"].round(2)
        entries.loc[group.index[shown == shown.max()], "best"] = True
    return _paper_order(entries)


def _condition_rank(name: str) -> float:
    ranks = {"clean": -3.0, "T1": -2.0, "T2": -1.0}
    if name in ranks:
        return ranks[name]
    try:
        return attack_eps(name)
    except ValueError:
        return float("inf")


def _paper_order(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows in the tables' order: environments as in the paper, then conditions (clean, T1, T2,
    attacks by radius), then table columns."""
    env_rank = {env: i for i, env in enumerate(MINIGRID + CONTINUOUS)}
    column_rank = {c: i for i, c in enumerate(c for cols in TABLE_COLUMNS.values() for c in cols)}
    keys = pd.DataFrame(
        {
            "env": frame["env_id"].map(lambda e: env_rank.get(e, len(env_rank))),
            "env_id": frame["env_id"],
            "condition": frame["condition"].map(_condition_rank),
            "column": frame["column"].map(lambda c: column_rank.get(c, len(column_rank))),
        },
        index=frame.index,
    )
    order = keys.sort_values(["env", "env_id", "condition", "column"], kind="stable").index
    return frame.loc[order].reset_index(drop=True)


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------
def _cell(entry: pd.Series | None, latex: bool) -> str:
    if entry is None:
        return "–" if not latex else "--"
    value = f"{entry['median']:.2f}"
    if entry["best"]:
        value = rf"\bf{{{value}}}" if latex else f"**{value}**"
    sep = r"$\pm$" if latex else " ± "
    return f"{value}{sep}{entry['std']:.3f}"


def _layout_grid(
    entries: pd.DataFrame, layout: TableLayout
) -> tuple[list[str], list[tuple[str, str, list[str]]]] | None:
    """Columns and rows (env, condition, cells) of a layout, or None when it has no data."""
    present = entries[
        entries["env_id"].isin(layout.envs) & entries["condition"].isin(layout.conditions)
    ]
    if present.empty:
        return None
    families = [f for f in layout.families if (present["algo"] == f).any()]
    columns = [c for f in families for c in TABLE_COLUMNS[f]]
    index = {(r.env_id, r.column, r.condition): r for r in present.itertuples(index=False)}
    rows = []
    for env_id in layout.envs:
        if not (present["env_id"] == env_id).any():
            continue
        for condition in layout.conditions:
            entries_row = [index.get((env_id, column, condition)) for column in columns]
            if any(entry is not None for entry in entries_row):
                rows.append((env_id, condition, entries_row))
    return columns, rows


def render_table(entries: pd.DataFrame, layout: TableLayout, fmt: str) -> str | None:
    """A layout as Markdown (``md``), LaTeX (``tex``) or CSV (``csv``); None without data."""
    grid = _layout_grid(entries, layout)
    if grid is None:
        return None
    columns, rows = grid
    latex = fmt == "tex"

    def cell(entry: Any) -> str:
        return _cell(None if entry is None else pd.Series(entry._asdict()), latex)

    if fmt == "csv":
        records = []
        for env_id, condition, row in rows:
            record = {"env": ENV_SHORT.get(env_id, env_id), "condition": condition}
            for column, entry in zip(columns, row, strict=True):
                record[COLUMN_LABELS[column][0]] = (
                    "" if entry is None else f"{entry.median:.6g}±{entry.std:.6g}"
                )
            records.append(record)
        return pd.DataFrame(records).to_csv(index=False)
    if fmt == "md":
        header = "| Noise | " + " | ".join(COLUMN_LABELS[c][0] for c in columns) + " |"
        lines = [f"**{layout.title}**", "", header, "|---|" + "---:|" * len(columns)]
        current = None
        for env_id, condition, row in rows:
            if env_id != current:
                lines.append(f"| *{ENV_SHORT.get(env_id, env_id)}* |" + " |" * len(columns))
                current = env_id
            cells = " | ".join(cell(e) for e in row)
            lines.append(f"| {condition_label(condition)} | {cells} |")
        return "\n".join(lines) + "\n"
    if fmt == "tex":
        spec = "@{}l" + "r" * len(columns) + "@{}"
        lines = [
            r"\begin{table*}\centering\tiny",
            rf"\begin{{tabular}}{{{spec}}}\toprule",
            "Noise & " + " & ".join(COLUMN_LABELS[c][1] for c in columns) + r"\\ \midrule",
        ]
        current = None
        for env_id, condition, row in rows:
            if env_id != current:
                if current is not None:
                    lines.append(r"\midrule")
                lines.append(
                    rf"\multicolumn{{2}}{{l}}{{\emph{{{ENV_SHORT.get(env_id, env_id)}}}}}\\"
                )
                current = env_id
            lines.append(
                condition_label(condition, latex=True)
                + " & "
                + " & ".join(cell(e) for e in row)
                + r"\\"
            )
        lines += [r"\bottomrule", r"\end{tabular}", rf"\caption{{{layout.title}}}", r"\end{table*}"]
        return "\n".join(lines) + "\n"
    raise ValueError(f"fmt={fmt!r} is unknown; expected 'md', 'tex' or 'csv'")


def render_details(entries: pd.DataFrame) -> str:
    """Markdown table of every entry: n, median ± std, IQM [95% CI], regret rho [95% CI]."""
    lines = [
        "| env | noise | method | n | median ± std | IQM [95% CI] | rho [95% CI] |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for e in entries.itertuples(index=False):
        rho = (
            "–"
            if np.isnan(e.regret)
            else f"{e.regret:.3f} [{e.regret_low:.3f}, {e.regret_high:.3f}]"
        )
        lines.append(
            f"| {ENV_SHORT.get(e.env_id, e.env_id)} | {condition_label(e.condition)} | {e.method} "
            f"| {e.n_agents} | {e.median:.3f} ± {e.std:.3f} "
            f"| {e.iqm:.3f} [{e.iqm_low:.3f}, {e.iqm_high:.3f}] | {rho} |"
        )
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# the utility-robustness trade-off of a tolerance sweep
# ----------------------------------------------------------------------------------------------
#: the trade-off table's per-method statistics of the clean condition (summary column names)
_CLEAN_STATS = ("n_agents", "median", "std", "iqm", "iqm_low", "iqm_high")


def tradeoff_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The trade-off of each environment whose runs hold two tolerances or more for one method.

    One row per method variant: first the family's vanilla method (``ppo``, ``a2c`` or ``sac``;
    tolerance NaN) when it was run, then each lexicographic variant by column and tolerance.
    Columns: ``env_id, method, column, algo, role`` (``vanilla`` or ``lexicographic``),
    ``tolerance``, the clean condition's ``n_agents, median, std, iqm, iqm_low, iqm_high``
    (utility) and, per perturbed condition ``c``, ``rho_<c>, rho_<c>_low, rho_<c>_high`` (the
    robustness regret and its interval, :func:`summarize`). Empty without such runs.
    """
    if summary.empty or "tolerance" not in summary:
        return pd.DataFrame()
    swept = summary[summary["tolerance"].notna()]
    counts = swept.groupby(["env_id", "column"])["tolerance"].nunique()
    groups = counts[counts >= 2].index
    rows: list[dict[str, Any]] = []
    for env_id in sorted({env for env, _ in groups}):
        env_rows = summary[summary["env_id"] == env_id]
        columns = sorted(column for env, column in groups if env == env_id)
        algos = sorted(swept[swept["column"].isin(columns)]["algo"].unique())
        vanilla = [TABLE_COLUMNS[algo][0] for algo in algos]
        chosen = env_rows[
            (env_rows["method"].isin(vanilla) & env_rows["tolerance"].isna())
            | (env_rows["column"].isin(columns) & env_rows["tolerance"].notna())
        ]
        conditions = sorted(
            (c for c in chosen["condition"].unique() if c != "clean"), key=_condition_rank
        )
        for method, group in chosen.groupby("method", sort=False):
            by_condition = group.set_index("condition")
            if "clean" not in by_condition.index:
                continue
            first = group.iloc[0]
            row: dict[str, Any] = {
                "env_id": env_id,
                "method": method,
                "column": first["column"],
                "algo": first["algo"],
                "role": "lexicographic" if pd.notna(first["tolerance"]) else "vanilla",
                "tolerance": float(first["tolerance"]),
            }
            row.update({key: by_condition.loc["clean", key] for key in _CLEAN_STATS})
            for condition in conditions:
                for suffix in ("", "_low", "_high"):
                    row[f"rho_{condition}{suffix}"] = (
                        float(by_condition.loc[condition, f"regret{suffix}"])
                        if condition in by_condition.index
                        else float("nan")
                    )
            rows.append(row)
    if not rows:
        return pd.DataFrame()
    table = pd.DataFrame(rows)
    table["n_agents"] = table["n_agents"].astype(int)
    order = table.assign(vanilla_first=table["role"] != "vanilla").sort_values(
        ["env_id", "vanilla_first", "column", "tolerance"], kind="stable"
    )
    return order.drop(columns="vanilla_first").reset_index(drop=True)


def tradeoff_conditions(table: pd.DataFrame) -> list[str]:
    """The perturbed conditions of a :func:`tradeoff_table`, in the tables' order."""
    names = [c[len("rho_") :] for c in table.columns if c.startswith("rho_")]
    return [c for c in names if not c.endswith(("_low", "_high"))]


def _interval_text(point: float, low: float, high: float) -> str:
    return "–" if np.isnan(point) else f"{point:.3f} [{low:.3f}, {high:.3f}]"


def render_tradeoff(table: pd.DataFrame, fmt: str) -> str | None:
    """A :func:`tradeoff_table` as Markdown (``md``, one section per environment) or CSV
    (``csv``, the table itself); None when it is empty."""
    if table.empty:
        return None
    if fmt == "csv":
        return table.to_csv(index=False)
    if fmt != "md":
        raise ValueError(f"fmt={fmt!r} is unknown; expected 'md' or 'csv'")
    lines = [
        "**The utility-robustness trade-off** (clean return: median ± std across agents and "
        "IQM [95% CI]; rho = clean return - return under the condition, mean [95% CI])",
        "",
    ]
    for env_id, env_table in table.groupby("env_id", sort=False):
        conditions = [
            c for c in tradeoff_conditions(env_table) if env_table[f"rho_{c}"].notna().any()
        ]
        rho_headers = "".join(f" rho {condition_label(c)} [95% CI] |" for c in conditions)
        lines += [
            f"*{ENV_SHORT.get(env_id, env_id)}*",
            "",
            "| method | tolerance | n | clean return (median ± std) | clean IQM [95% CI] |"
            + rho_headers,
            "|---|---:|---:|---:|---:|" + "---:|" * len(conditions),
        ]
        for r in env_table.to_dict("records"):
            tolerance = "–" if np.isnan(r["tolerance"]) else f"{r['tolerance']:g}"
            label = COLUMN_LABELS[r["column"]][0]
            rhos = "".join(
                " " + _interval_text(r[f"rho_{c}"], r[f"rho_{c}_low"], r[f"rho_{c}_high"]) + " |"
                for c in conditions
            )
            lines.append(
                f"| {label} | {tolerance} | {r['n_agents']} | {r['median']:.3f} ± {r['std']:.3f} "
                f"| {_interval_text(r['iqm'], r['iqm_low'], r['iqm_high'])} |{rhos}"
            )
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# plots
# ----------------------------------------------------------------------------------------------
def learning_curves(runs: Sequence[RunDir]) -> pd.DataFrame:
    """Training curves from each run's ``progress.csv``: env_id, method, seed, timesteps, return
    (SB3's ``rollout/ep_rew_mean``)."""
    frames = []
    for run in runs:
        path = run.file(PROGRESS_FILE)
        if not path.exists() or path.stat().st_size == 0:
            continue
        progress = pd.read_csv(path)
        if "rollout/ep_rew_mean" not in progress or "time/total_timesteps" not in progress:
            continue
        progress = progress[["time/total_timesteps", "rollout/ep_rew_mean"]].dropna()
        config = run.read_config()
        frames.append(
            pd.DataFrame(
                {
                    "env_id": config["env_id"],
                    "method": config["method"],
                    "seed": config["seed"],
                    "timesteps": progress["time/total_timesteps"].to_numpy(),
                    "return": progress["rollout/ep_rew_mean"].to_numpy(),
                }
            )
        )
    return (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=["env_id", "method", "seed", "timesteps", "return"])
    )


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
            per_seed = [g.sort_values("timesteps") for _, g in group.groupby("seed")]
            start = max(g["timesteps"].min() for g in per_seed)
            stop = min(g["timesteps"].max() for g in per_seed)
            grid = np.linspace(start, stop, points) if stop > start else np.array([start])
            values = np.stack([np.interp(grid, g["timesteps"], g["return"]) for g in per_seed])
            median, low, high = agents_band(values)
            color = colors[method]
            ax.plot(grid, median, color=color, label=f"{method_label(method)} (n={len(values)})")
            ax.fill_between(grid, low, high, color=color, alpha=0.2)
        ax.set_xlabel("timesteps")
        ax.set_ylabel("episode return (training)")
        ax.set_title(ENV_SHORT.get(env_id, env_id))
        ax.legend(fontsize="small")
        fig.tight_layout()
        path = out / f"learning_{env_stem(env_id)}.png"
        atomic_save(path, lambda p, fig=fig: fig.savefig(p, dpi=120))
        plt.close(fig)
        written.append(path)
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
        fig.tight_layout()
        path = out / f"utility_robustness_{env_stem(env_id)}.png"
        atomic_save(path, lambda p, fig=fig: fig.savefig(p, dpi=120))
        plt.close(fig)
        written.append(path)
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
        fig.tight_layout()
        path = out / f"tradeoff_{env_stem(env_id)}.png"
        atomic_save(path, lambda p, fig=fig: fig.savefig(p, dpi=120))
        plt.close(fig)
        written.append(path)
    return written


# ----------------------------------------------------------------------------------------------
# the whole report
# ----------------------------------------------------------------------------------------------
def build_report(
    sweep_dirs: Iterable[str | os.PathLike[str]],
    out: str | os.PathLike[str] | None = None,
    reps: int = 2000,
    seed: int = 0,
    plots: bool = True,
) -> dict[str, Any]:
    """Read the complete runs under ``sweep_dirs`` and write the report into ``out`` (default:
    ``<first sweep dir>/report``).

    Files: ``summary.csv`` (every statistic of every method), ``entries.csv`` (one row per table
    entry), ``<table>.md/.tex/.csv`` per layout with data, ``report.md`` (all tables and the
    details), ``learning_<env>.png``, ``curves_<env>.png`` (evaluation during training,
    :mod:`~lrpg.experiments.curves`), ``utility_robustness_<env>.png`` and, for a tolerance
    sweep, ``tradeoff.md/.csv`` and ``tradeoff_<env>.png`` (:func:`tradeoff_table`).

    :returns: ``{"markdown": report text, "files": [paths], "n_runs": int}``.
    """
    sweep_dirs = [Path(p) for p in sweep_dirs]
    if not sweep_dirs:
        raise ValueError("build_report needs at least one sweep directory")
    runs = find_runs(sweep_dirs)
    if not runs:
        raise ValueError(
            f"no complete runs (with a DONE marker) under {[str(p) for p in sweep_dirs]}"
        )
    out_dir = Path(out) if out is not None else sweep_dirs[0] / "report"
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarize(load_episodes(runs), reps=reps, seed=seed)
    entries = table_entries(summary)
    files: list[Path] = []

    def write(name: str, text: str) -> None:
        atomic_write_text(out_dir / name, text)
        files.append(out_dir / name)

    write("summary.csv", summary.to_csv(index=False))
    write("entries.csv", entries.to_csv(index=False))
    sections = [f"# lrpg report ({len(runs)} complete runs)\n"]
    for layout in LAYOUTS:
        for fmt in ("md", "tex", "csv"):
            text = render_table(entries, layout, fmt)
            if text is not None:
                write(f"{layout.name}.{fmt}", text)
                if fmt == "md":
                    sections.append(text)
    tradeoff = tradeoff_table(summary)
    for fmt in ("md", "csv"):
        text = render_tradeoff(tradeoff, fmt)
        if text is not None:
            write(f"tradeoff.{fmt}", text)
            if fmt == "md":
                sections.append(text)
    sections += [
        "**Details** (median ± std across agents; IQM and rho with 95% bootstrap CIs)\n",
        render_details(entries),
    ]
    markdown = "\n".join(sections)
    write("report.md", markdown)
    if plots:
        files += plot_learning_curves(learning_curves(runs), out_dir)
        from lrpg.experiments.curves import plot_robustness_curves, robustness_curves

        files += plot_robustness_curves(robustness_curves(runs), out_dir)
        files += plot_utility_robustness(entries, out_dir)
        if not tradeoff.empty:
            files += plot_tradeoff(tradeoff, out_dir)
    atomic_write_text(
        out_dir / "runs.json", json.dumps(sorted(str(r.path) for r in runs), indent=2)
    )
    return {"markdown": markdown, "files": [str(f) for f in files], "n_runs": len(runs)}
