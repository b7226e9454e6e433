"""The report's statistics: per-agent scores, medians, IQMs and regrets with bootstrap intervals,
the table entries (best kappa / tolerance per entry) and the tolerance trade-off table.

The statistics are described in :mod:`lrpg.experiments.report`.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np
import pandas as pd

from lrpg.experiments.paper import (
    ATTACK_PREFIX,
    CONTINUOUS_ENV_IDS,
    MINIGRID_ENV_IDS,
    PAPER_ROUNDING,
    TABLE_COLUMNS,
    attack_eps,
    paper_scores,
)

ENTRY_KEYS = ("env_id", "column", "condition")


def agent_scores(episodes: pd.DataFrame) -> pd.DataFrame:
    """Each agent's mean return per condition: env_id, method, column, algo, seed, condition,
    score."""
    keys = ["env_id", "method", "column", "algo", "seed", "condition"]
    return episodes.groupby(keys, sort=True)["return"].mean().rename("score").reset_index()


def median_agent(scores: pd.DataFrame) -> int:
    """The seed of the median agent of one method on one environment, as Zhang et al. choose it
    (SA_PPO's README: agents are ranked "with their average cumulative rewards over 50 episodes
    under the strongest attack (among 5 attacks used)" and "the median agents" are reported).

    ``scores``: :func:`agent_scores` rows of one (env_id, method). Each agent's rank key is its
    worst score over the attack conditions (``T_adv_*``; without attacks, over the disturbed
    conditions; with the clean condition only, the clean score); the agents are sorted by it
    (ties by seed) and the one at position ``(n - 1) // 2`` is the median agent (the lower
    median when n is even). Agents without a score in every ranking condition are not ranked.

    :raises ValueError: when no agent can be ranked.
    """
    conditions = sorted(set(scores["condition"]))
    ranking = [c for c in conditions if c.startswith(ATTACK_PREFIX)]
    ranking = ranking or [c for c in conditions if c != "clean"] or conditions
    table = scores[scores["condition"].isin(ranking)].pivot_table(
        index="seed", columns="condition", values="score", aggfunc="first"
    )
    table = table.reindex(columns=ranking).dropna()
    if table.empty:
        raise ValueError(f"no agent has a score under every one of {ranking}")
    worst = table.min(axis=1)
    order = sorted(worst.index, key=lambda seed: (worst[seed], seed))
    return int(order[(len(order) - 1) // 2])


def _interval(
    values: np.ndarray, aggregate: str, reps: int, seed: int
) -> tuple[float, float, float]:
    """rliable point estimate and 95% stratified-bootstrap percentile interval of ``values``
    (agents; one task) under ``aggregate`` (``iqm``, ``mean`` or ``median``)."""
    from lrpg.experiments._rliable import library, metrics

    func = {
        "iqm": metrics.aggregate_iqm,
        "mean": metrics.aggregate_mean,
        # over the agents: rliable's aggregate_median is the median over tasks of the mean
        # over runs, the mean here
        "median": lambda s: float(np.median(s)),
    }[aggregate]
    scores = {"x": np.asarray(values, dtype=float).reshape(-1, 1)}
    with warnings.catch_warnings(), _numpy_global_seed(seed):
        # arch warns that rliable's random_state= will change meaning; the draws are the same
        warnings.filterwarnings("ignore", category=FutureWarning, module="arch")
        point, interval = library.get_interval_estimates(
            scores,
            lambda s: np.array([func(s)]),
            reps=reps,
            random_state=np.random.RandomState(seed),
        )
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


@contextlib.contextmanager
def _numpy_global_seed(seed: int) -> Iterator[None]:
    """numpy's global generator seeded with ``seed`` inside, as it was outside.

    rliable 1.2's ``StratifiedBootstrap.update_indices`` draws its resamples from
    ``np.random.choice`` (the global generator), not from the ``random_state`` it is given, so
    without this the intervals depend on whatever drew from numpy before and a rebuilt report
    differs in the last digits of its intervals."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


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
    medians = {key: median_agent(group) for key, group in scores.groupby(["env_id", "method"])}
    by_seed = scores.set_index(["env_id", "method", "condition", "seed"])["score"]
    rows: list[dict[str, Any]] = []
    for (env_id, method, condition), group in scores.groupby(
        ["env_id", "method", "condition"], sort=True
    ):
        values = group["score"].to_numpy()
        iqm, iqm_low, iqm_high = _interval(values, "iqm", reps, seed)
        _, median_low, median_high = _interval(values, "median", reps, seed)
        row: dict[str, Any] = {
            "env_id": env_id,
            "method": method,
            "column": group["column"].iloc[0],
            "algo": group["algo"].iloc[0],
            "condition": condition,
            "n_agents": int(len(values)),
            "median": float(np.median(values)),
            "median_low": median_low,
            "median_high": median_high,
            "std": float(np.std(values)),
            "iqm": iqm,
            "iqm_low": iqm_low,
            "iqm_high": iqm_high,
            "median_agent_seed": medians[(env_id, method)],
            "median_agent": float(
                by_seed.get((env_id, method, condition, medians[(env_id, method)]), float("nan"))
            ),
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


def paper_comparison(entries: pd.DataFrame) -> pd.DataFrame:
    """The measured table entries that the paper reports too, beside the paper's numbers.

    One row per entry of ``entries`` (:func:`table_entries`) found in
    :func:`~lrpg.experiments.paper.paper_scores`, in the tables' order: ``env_id, condition,
    column, method, n_agents, median, std, median_low, median_high`` (ours: the median over
    agents, its 95% bootstrap interval), ``paper_median, paper_std``, ``difference`` (ours -
    paper) and ``verdict``: ``consistent`` when the paper's median, widened by its rounding
    (:data:`~lrpg.experiments.paper.PAPER_ROUNDING`), meets our interval, else ``ours higher``
    or ``ours lower``. The verdict is about our agents only: the paper prints no interval, so its
    own median's sampling error is not counted, and a difference just outside our interval may
    still be within the paper's noise.
    """
    reported = paper_scores()
    rows: list[dict[str, Any]] = []
    for e in entries.to_dict("records"):
        paper = reported.get((e["env_id"], e["condition"], e["column"]))
        if paper is None:
            continue
        if e["median_low"] > paper.median + PAPER_ROUNDING:
            verdict = "ours higher"
        elif e["median_high"] < paper.median - PAPER_ROUNDING:
            verdict = "ours lower"
        else:
            verdict = "consistent"
        rows.append(
            {
                **{k: e[k] for k in ("env_id", "condition", "column", "method", "n_agents")},
                **{k: e[k] for k in ("median", "std", "median_low", "median_high")},
                "paper_median": paper.median,
                "paper_std": paper.std,
                "difference": e["median"] - paper.median,
                "verdict": verdict,
            }
        )
    columns = [
        "env_id", "condition", "column", "method", "n_agents", "median", "std", "median_low",
        "median_high", "paper_median", "paper_std", "difference", "verdict",
    ]  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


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
    env_rank = {env: i for i, env in enumerate(MINIGRID_ENV_IDS + CONTINUOUS_ENV_IDS)}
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
