"""When each agent of committed sweeps learned: the first step at which its training return
(``rollout/ep_rew_mean`` in ``progress.csv``) exceeded a threshold, and its final training
return; for the statements on slow learners beside the report's median plateaus::

    .venv/bin/python benchmarks/learning_onsets.py results/table1-lavacrossing-ppo-2m --above 0.5
"""

from __future__ import annotations

import argparse

import pandas as pd

from lrpg.experiments.report.loading import find_runs
from lrpg.experiments.rundir import PROGRESS_FILE

RETURN = "rollout/ep_rew_mean"
STEPS = "time/total_timesteps"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    parser.add_argument("--above", type=float, default=0.5, help="training-return threshold")
    args = parser.parse_args()
    rows = []
    for run in find_runs(args.sweeps):
        info = run.read_evaluation()["run"]
        progress = pd.read_csv(run.path / PROGRESS_FILE)
        crossed = progress[progress[RETURN] > args.above]
        rows.append(
            {
                "env_id": info["env_id"],
                "method": info["method"],
                "seed": info["seed"],
                f"first step above {args.above}": int(crossed[STEPS].iloc[0])
                if len(crossed)
                else None,
                "final training return": round(float(progress[RETURN].iloc[-1]), 2),
            }
        )
    print(pd.DataFrame(rows).sort_values(["env_id", "method", "seed"]).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
