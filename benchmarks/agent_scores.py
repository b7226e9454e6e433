"""Each agent's mean return per condition in committed sweeps (one line per method and seed),
read by the report's own loader; for statements about single agents in results/README.md::

    .venv/bin/python benchmarks/agent_scores.py results/table1-dynobs-ppo-800k
"""

from __future__ import annotations

import argparse

import pandas as pd

from lrpg.experiments.report.loading import find_runs, load_episodes


def agent_scores(sweeps: list[str]) -> pd.DataFrame:
    """Each agent's mean episode return, a row per (env_id, method, seed), a column per
    condition."""
    episodes = load_episodes(find_runs(sweeps))
    means = episodes.groupby(["env_id", "method", "seed", "condition"])["return"].mean()
    return means.unstack("condition")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    args = parser.parse_args()
    print(agent_scores(args.sweeps).round(2).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
