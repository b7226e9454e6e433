"""Each agent's score at each scored checkpoint of a cell, as a markdown table (a row per agent,
a column per checkpoint, the median over the agents last), from the ``scores.csv`` that
``benchmarks/robustness_over_training.py`` wrote; for the per-agent tables in results/README.md::

    .venv/bin/python benchmarks/scores_by_checkpoint.py \\
        results/table1-lavagap-ppo-paper-6m-over-training/sa_ppo_k0.1 --condition clean

A checkpoint's column is headed by its update (``updates_done``; a finished run's, which has
none, by its step count). Nothing is scored here: the table is of committed data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

# a sibling script: benchmarks/ is on sys.path when this file is run as a script
from robustness_over_training import SCORE_DTYPES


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
    twice = chosen.groupby("checkpoint")["commit"].unique()
    twice = twice[twice.map(len) > 1]
    if len(twice):
        raise ValueError(
            f"checkpoint {twice.index[0]} was scored at more than one commit "
            f"({', '.join(twice.iloc[0])}): keep one in scores.csv"
        )
    table = chosen.pivot(index="seed", columns="checkpoint", values="score")
    table = table[list(dict.fromkeys(heading))]  # step order, not the headings' text order
    table.index = [f"s{seed}" for seed in table.index]
    table.loc["median"] = table.median()
    return table


def markdown(table: pd.DataFrame, label: str) -> str:
    """``table`` as a markdown table with two decimals, ``label`` heading its first column."""
    lines = [
        "| " + " | ".join([label, *map(str, table.columns)]) + " |",
        "|" + "---|" * (len(table.columns) + 1),
    ]
    for name, row in table.iterrows():
        lines.append("| " + " | ".join([str(name), *(f"{v:.2f}" for v in row)]) + " |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", type=Path, help="a folder robustness_over_training.py wrote")
    parser.add_argument("--condition", default="clean", help="e.g. clean, T1, T_adv_2")
    args = parser.parse_args()
    path = args.folder / "scores.csv"
    if not path.exists():
        raise SystemExit(f"{args.folder} holds no scores.csv (run robustness_over_training.py)")
    scores = pd.read_csv(path, dtype=SCORE_DTYPES, float_precision="round_trip")
    try:
        table = scores_by_checkpoint(scores, args.condition)
    except ValueError as error:
        raise SystemExit(str(error)) from error
    print(markdown(table, f"agent ({args.condition}) / update"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
