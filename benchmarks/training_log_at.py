"""Columns of committed runs' training logs (``progress.csv``) at chosen steps, per agent: for
statements such as "the training return fell from 0.90 at 266k steps to -0.63 at 299k once
SA-PPO's term turned on" in results/README.md::

    .venv/bin/python benchmarks/training_log_at.py results/table1-dynobs-ppo-800k \\
        --method sa_ppo_k1 --steps 266240 268288 270336 299008 \\
        --columns rollout/ep_rew_mean train/sa_kl

Each value is the one logged at the last row whose ``time/total_timesteps`` is at or before the
step (NaN when no row is, or the column is empty there, as ``rollout/ep_rew_mean`` is before
an episode ends). SB3 logs one row per rollout, so a step between rows reads the earlier row.

``--in-training`` reads the runs of a JAX cell still in training instead (no ``DONE`` yet):
the log so far that each run's committed ``checkpoint/`` holds
(:func:`lrpg.experiments.jax_trainer.checkpoint_progress_csv`, the rows the finished run's
``progress.csv`` will start with); a step past the checkpoint reads its last row, so give steps
up to the checkpoint's (``state.json``'s ``num_timesteps``).
"""

from __future__ import annotations

import argparse
import io
from collections.abc import Iterator, Sequence
from typing import Any

import pandas as pd

from lrpg.experiments.jax_trainer import training_log_csv
from lrpg.experiments.rundir import RunDir, runs_under

STEP_COLUMN = "time/total_timesteps"


def method_runs(
    sweeps: Sequence[str], method: str, states: Sequence[str]
) -> Iterator[tuple[RunDir, dict[str, Any]]]:
    """Each run of ``method`` under ``sweeps`` in one of ``states``
    (:func:`~lrpg.experiments.rundir.runs_under`), with its config. Also used by
    ``benchmarks/first_difference.py``."""
    for run in runs_under(sweeps, states):
        # "partial" is any other non-empty folder too, such as report/: keep those with a config
        if not run.config_path.exists():
            continue
        config = run.read_config()
        if config["method"] == method:
            yield run, config


FINISHED = ("done",)
"""The run states (:attr:`~lrpg.experiments.rundir.RunDir.state`) of finished runs."""
IN_TRAINING = ("partial",)
"""The run states of runs still in training (a JAX run's log is in its checkpoint)."""


def method_logs(
    sweeps: Sequence[str], method: str, states: Sequence[str]
) -> list[tuple[dict[str, Any], pd.DataFrame]]:
    """Each run of ``method`` under ``sweeps`` in one of ``states`` with a training log, as its
    config and the log: a trained run's ``progress.csv``, a JAX run in training its
    checkpoint's log (:func:`~lrpg.experiments.jax_trainer.training_log_csv`). Also used by
    ``benchmarks/plot_agent_returns.py``."""
    logs = []
    for run, config in method_runs(sweeps, method, states):
        text = training_log_csv(run)
        if text is not None:
            logs.append((config, pd.read_csv(io.StringIO(text))))
    return logs


def values_at(log: pd.DataFrame, steps: list[int], column: str) -> list[float]:
    """``column`` of ``log`` at the last row at or before each of ``steps`` (NaN if none).

    :raises ValueError: naming the column when the log has no such column.
    """
    if column not in log.columns:
        raise ValueError(f"no column {column!r} in the training log; it has {list(log.columns)}")
    log = log.sort_values(STEP_COLUMN)
    out = []
    for step in steps:
        rows = log[log[STEP_COLUMN] <= step]
        out.append(float(rows[column].iloc[-1]) if len(rows) else float("nan"))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    parser.add_argument("--method", required=True, help="the runs' method, e.g. sa_ppo_k1")
    parser.add_argument("--steps", type=int, nargs="+", required=True)
    parser.add_argument("--columns", nargs="+", default=["rollout/ep_rew_mean"])
    parser.add_argument(
        "--in-training",
        action="store_true",
        help="read unfinished JAX runs' checkpoints instead of finished runs' progress.csv",
    )
    args = parser.parse_args()
    rows = []
    for config, log in method_logs(
        args.sweeps, args.method, IN_TRAINING if args.in_training else FINISHED
    ):
        for column in args.columns:
            values = values_at(log, args.steps, column)
            rows.append([config["env_id"], config["seed"], column, *values])
    if not rows:
        which = "JAX run in training" if args.in_training else "complete run"
        raise SystemExit(f"no {which} of method {args.method!r} under {args.sweeps}")
    table = pd.DataFrame(rows, columns=["env_id", "seed", "column", *args.steps])
    print(table.sort_values(["env_id", "column", "seed"]).round(4).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
