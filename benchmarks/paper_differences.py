"""How far the measured entries are from the paper's, counted from reports'
``paper_comparison.csv`` (written by ``lrpg report``), for the summary in docs/results.md::

    .venv/bin/python benchmarks/paper_differences.py results/table1/report/paper_comparison.csv

Per environment and verdict (consistent / ours higher / ours lower: whether the paper's median
lies in our median's 95% interval), the number of entries whose difference from the paper's
median is at most 0.05, between 0.05 and 0.1, and above 0.1 (absolute, in return units), then
the entries above 0.1 one by one.
"""

from __future__ import annotations

import argparse

import pandas as pd

from lrpg.experiments.paper import ENV_SHORT

SIZES = ("<= 0.05", "0.05-0.1", "> 0.1")


def size_of(difference: float) -> str:
    """The bin of an absolute difference from the paper's median."""
    gap = abs(difference)
    return SIZES[0] if gap <= 0.05 else SIZES[1] if gap <= 0.1 else SIZES[2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("comparisons", nargs="+", help="paper_comparison.csv files")
    args = parser.parse_args()
    table = pd.concat([pd.read_csv(path) for path in args.comparisons], ignore_index=True)
    table["env"] = table["env_id"].map(lambda e: ENV_SHORT.get(e, e))
    table["size"] = pd.Categorical(table["difference"].map(size_of), categories=SIZES)
    counts = pd.crosstab([table["env"], table["verdict"]], table["size"], margins=True)
    print(counts.to_string())
    large = table[table["size"] == SIZES[2]]
    columns = ["env", "condition", "method", "median", "paper_median", "difference", "verdict"]
    print(f"\n{len(large)} entries more than 0.1 from the paper's median:")
    print(large[columns].round(2).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
