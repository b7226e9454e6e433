"""The multiplier lambda of committed LRPG runs: per method, the median over agents of each
agent's largest and last ``train/lambda`` (from its ``progress.csv``).

Used for the lambda figures in results/README.md (authors' settings against the defaults)::

    .venv/bin/python benchmarks/lambda_summary.py results/table1-lavagap-a2c-2m \
        results/table1-lavagap-a2c-2m-authors-settings
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+", type=Path)
    args = parser.parse_args()
    for sweep in args.sweeps:
        largest: dict[str, list[float]] = defaultdict(list)
        last: dict[str, list[float]] = defaultdict(list)
        for progress in sorted(sweep.glob("*__*__s*/progress.csv")):
            method = progress.parent.name.split("__")[1]
            frame = pd.read_csv(progress)
            if "train/lambda" not in frame:
                continue  # not a lexicographic run
            lam = frame["train/lambda"].dropna().to_numpy()
            largest[method].append(float(lam.max()))
            last[method].append(float(lam[-1]))
        for method in sorted(largest):
            print(
                f"{sweep} {method}: {len(largest[method])} agents, median largest lambda "
                f"{np.median(largest[method]):.4g}, median last {np.median(last[method]):.4g}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
