"""Each agent's score at each scored checkpoint of a cell, as a markdown table (a row per agent,
a column per checkpoint, the median over the agents last), from the ``scores.csv`` that
``benchmarks/robustness_over_training.py`` wrote; for the per-agent tables in results/README.md::

    .venv/bin/python benchmarks/scores_by_checkpoint.py \\
        results/table1-lavagap-ppo-paper-6m-over-training/sa_ppo_k0.1 --condition clean

A checkpoint's column is headed by its update (``updates_done``; a finished run's, which has
none, by its step count). With ``--medians`` it prints instead the cell's medians over the agents
with their 95% intervals, a row per checkpoint and a column per condition, from ``summary.csv``
(the tables of medians along training in results/README.md). Nothing is scored here: the tables
are of committed data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

# a sibling script: benchmarks/ is on sys.path when this file is run as a script
from robustness_over_training import SCORE_DTYPES

from lrpg.experiments.paper import condition_label


def scores_by_checkpoint(scores: pd.DataFrame, condition: str) -> pd.DataFrame:
    """Agents (``s<seed>``) by checkpoints (in step order) under ``condition``, and a last row,
    ``median``, of the median over the agents at each.

    :raises ValueError: naming the conditions ``scores`` has, when ``condition`` is not one;
        naming the commits, when one checkpoint was scored at two.
    """
    if condition not in set(scores["condition"]):
        raise ValueError(
            f"no scores under {condition!r}; there are {list(dict.fromkeys(scores['condition']))}"
        )
    chosen = scores[scores["condition"] == condition].sort_values(["num_timesteps", "seed"])
    heading = (
        chosen["updates_done"]
        .astype("string")
        .fillna("step " + chosen["num_timesteps"].astype(str))
    )
    chosen = chosen.assign(checkpoint=heading)
    refuse_checkpoints_scored_twice(chosen["checkpoint"], chosen["commit"])
    table = chosen.pivot(index="seed", columns="checkpoint", values="score")
    table = table[list(dict.fromkeys(heading))]  # step order, not the headings' text order
    table.index = [f"s{seed}" for seed in table.index]
    table.loc["median"] = table.median()
    return table


def steps_label(num_timesteps: int) -> str:
    """A step count as the tables write it: ``573k`` below a million, ``2.11M`` from it."""
    if num_timesteps < 1_000_000:
        return f"{num_timesteps / 1000:.0f}k"
    return f"{num_timesteps / 1_000_000:.2f}M"


def medians_by_checkpoint(summary: pd.DataFrame, scores: pd.DataFrame) -> pd.DataFrame:
    """Checkpoints (in step order) by conditions (in ``summary``'s order), each entry the median
    over the agents and its 95% interval as text, ``0.84 [0.78, 0.95]``.

    A row is headed by its steps and update, ``2.11M (1030)``, or ``6.00M (end)`` for the
    finished runs (no ``updates_done`` in ``scores``).

    :raises ValueError: when ``summary`` names a commit that ``scores`` lacks (the two files are
        not one folder's); naming the commits, when one checkpoint was scored at two.
    """
    updates = scores.groupby("commit")["updates_done"].first()
    missing = sorted(set(summary["commit"]) - set(updates.index))
    if missing:
        raise ValueError(f"summary.csv names commits that scores.csv lacks: {missing}")

    def row_heading(step: int, commit: str) -> str:
        update = updates[commit]
        return f"{steps_label(int(step))} ({'end' if pd.isna(update) else int(update)})"

    ordered = summary.sort_values("num_timesteps", kind="stable")
    headings = pd.Series(
        [
            row_heading(*row)
            for row in zip(ordered["num_timesteps"], ordered["commit"], strict=True)
        ],
        index=ordered.index,
    )
    # a watcher's commit and a stop's of one update would be one row written twice
    refuse_checkpoints_scored_twice(headings, ordered["commit"])
    rows = {
        heading: {
            condition_label(row.condition): (
                f"{row.median:.2f} [{row.median_low:.2f}, {row.median_high:.2f}]"
            )
            for row in group.itertuples()
        }
        for heading, group in ordered.groupby(headings, sort=False)
    }
    return pd.DataFrame.from_dict(rows, orient="index")


def refuse_checkpoints_scored_twice(checkpoints: pd.Series, commits: pd.Series) -> None:
    """Refuse rows where one checkpoint (``checkpoints``, its heading per row) comes from more
    than one commit (``commits``, per row): a watcher's commit and a stop's of the same update,
    both scored, which a table would show twice or merge silently.

    :raises ValueError: naming the first such checkpoint and its commits.
    """
    twice = commits.groupby(checkpoints, sort=False).unique()
    twice = twice[twice.map(len) > 1]
    if len(twice):
        raise ValueError(
            f"checkpoint {twice.index[0]} was scored at more than one commit "
            f"({', '.join(twice.iloc[0])}): keep one in scores.csv"
        )


def markdown(table: pd.DataFrame, label: str) -> str:
    """``table`` as a markdown table, numbers with two decimals (text as it is), ``label``
    heading its first column."""
    lines = [
        "| " + " | ".join([label, *map(str, table.columns)]) + " |",
        "|" + "---|" * (len(table.columns) + 1),
    ]
    for name, row in table.iterrows():
        cells = (v if isinstance(v, str) else f"{v:.2f}" for v in row)
        lines.append("| " + " | ".join([str(name), *cells]) + " |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", type=Path, help="a folder robustness_over_training.py wrote")
    parser.add_argument("--condition", default="clean", help="e.g. clean, T1, T_adv_2")
    parser.add_argument(
        "--medians",
        action="store_true",
        help="print the medians over the agents [95%% interval] per checkpoint and condition",
    )
    args = parser.parse_args()
    names = ("scores.csv", "summary.csv") if args.medians else ("scores.csv",)
    for name in names:
        if not (args.folder / name).exists():
            raise SystemExit(f"{args.folder} holds no {name} (run robustness_over_training.py)")
    scores = pd.read_csv(
        args.folder / "scores.csv", dtype=SCORE_DTYPES, float_precision="round_trip"
    )
    try:
        if args.medians:
            summary = pd.read_csv(args.folder / "summary.csv", dtype={"commit": str})
            print(markdown(medians_by_checkpoint(summary, scores), "steps (update)"))
        else:
            table = scores_by_checkpoint(scores, args.condition)
            print(markdown(table, f"agent ({args.condition}) / update"))
    except ValueError as error:
        raise SystemExit(str(error)) from error
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
