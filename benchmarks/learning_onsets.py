"""When each agent of committed sweeps learned: the first step at which its training return
(``rollout/ep_rew_mean`` in ``progress.csv``, as the report's learning curves read it) exceeded
a threshold, its peak and its final training return; for the statements on slow learners and
collapsed agents beside the report's median plateaus::

    .venv/bin/python benchmarks/learning_onsets.py results/table1-lavacrossing-ppo-2m --above 0.5
"""

from __future__ import annotations

import argparse

import pandas as pd

from lrpg.experiments.report.loading import find_runs, learning_curves


def onsets(curves: pd.DataFrame, above: float) -> pd.DataFrame:
    """Per (env_id, method, seed), from :func:`~lrpg.experiments.report.loading.learning_curves`:
    the first timestep with a return above ``above`` (NaN if never), the peak return and its
    timestep, and the final return."""
    keys = ["env_id", "method", "seed"]
    curves = curves.sort_values([*keys, "timesteps"])
    per_agent = curves.groupby(keys)
    peaks = curves.loc[per_agent["return"].idxmax()].set_index(keys)
    return pd.DataFrame(
        {
            f"first step above {above}": curves[curves["return"] > above]
            .groupby(keys)["timesteps"]
            .min(),
            "peak training return": peaks["return"],
            "peak step": peaks["timesteps"],
            "final training return": per_agent["return"].last(),
        }
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    parser.add_argument("--above", type=float, default=0.5, help="training-return threshold")
    args = parser.parse_args()
    table = onsets(learning_curves(find_runs(args.sweeps)), args.above)
    print(table.round(2).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
