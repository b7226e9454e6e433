"""Where two cells' training logs first differ, seed by seed: for statements such as
"LR-A2C(K_T^g)'s warm-up equals LR-A2C(K_T^u)'s to the bit over all 651 warm-up updates and
first differs at update 652" in results/README.md::

    .venv/bin/python benchmarks/first_difference.py \\
        --first results/table1-lavacrossing-a2c-authors-hyperparameters lr_a2c_kg \\
        --second results/table1-lavacrossing-a2c-authors-hyperparameters lr_a2c_ku \\
        --ignore train/robust_loss

Each side is a sweep (or run) directory and a method; runs are paired by environment and seed.
A finished run's log is its ``progress.csv``; a JAX run still in training is read from its
committed ``checkpoint/`` (:func:`lrpg.experiments.jax_trainer.checkpoint_progress_csv`), so a
cell in training can be compared with a finished one over the updates it has done.

Rows are compared as the text the log holds, which for the JAX trainer's logs is every float's
``repr`` (so "equal" means equal to the bit), over the columns both logs have, less SB3's
wall-clock columns and any ``--ignore`` names (an LR cell logs its robustness loss in the
warm-up too, where it is not trained on and differs between K_T^u and K_T^g: hence the
``--ignore`` above). For each pair the table gives the rows compared (the shorter log's), how
many leading rows are equal, and at the first differing row its ``time/iterations``, its step
and, for up to ``--show`` differing columns, both values.
"""

from __future__ import annotations

import argparse
import io
from collections.abc import Sequence

import pandas as pd

# a sibling script: benchmarks/ is on sys.path when this file is run as a script
from training_log_at import method_runs

from lrpg.experiments.jax_trainer import training_log_csv
from lrpg.experiments.rundir import RunDir

STEP_COLUMN = "time/total_timesteps"
UPDATE_COLUMN = "time/iterations"
WALL_CLOCK_COLUMNS = frozenset({"time/fps", "time/time_elapsed"})  # differ between any two runs


def first_differing_row(
    first: pd.DataFrame, second: pd.DataFrame, columns: Sequence[str]
) -> tuple[int, list[str]] | None:
    """The position of the first of the leading rows the two logs share that differs in any of
    ``columns``, and the columns it differs in; None when every shared row is equal.

    The logs are compared as they are given (read them with ``dtype=str`` to compare the text).
    """
    rows = min(len(first), len(second))
    left = first[list(columns)].iloc[:rows].reset_index(drop=True)
    right = second[list(columns)].iloc[:rows].reset_index(drop=True)
    unequal = left.ne(right)
    differing_rows = unequal.any(axis=1)
    if not differing_rows.any():
        return None
    position = int(differing_rows.to_numpy().argmax())
    return position, [column for column in columns if unequal.at[position, column]]


def read_log(run: RunDir) -> pd.DataFrame | None:
    """The run's training log as text cells (:func:`training_log_csv`: ``progress.csv`` once
    trained, else what its JAX checkpoint holds); None when it has neither yet."""
    text = training_log_csv(run)
    if text is None:
        return None
    return pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)


def logs_by_seed(sweep: str, method: str) -> dict[tuple[str, int], pd.DataFrame]:
    """The training logs of ``method``'s runs under ``sweep``, keyed by (env_id, seed).

    :raises SystemExit: when the sweep holds no run of the method with a log.
    """
    logs = {}
    for run, config in method_runs([sweep], method, ("partial", "trained", "done")):
        log = read_log(run)
        if log is not None:
            logs[(config["env_id"], int(config["seed"]))] = log
    if not logs:
        raise SystemExit(f"no run of method {method!r} with a training log under {sweep!r}")
    return logs


def compare(
    first: dict[tuple[str, int], pd.DataFrame],
    second: dict[tuple[str, int], pd.DataFrame],
    show: int,
    ignore: frozenset[str] = frozenset(),
) -> pd.DataFrame:
    """One row per (env_id, seed) both sides have: rows compared, leading equal rows, and the
    first differing row's update, step and differing columns with both values. ``ignore``:
    columns left out of the comparison besides the wall-clock ones."""
    rows = []
    for key in sorted(first.keys() & second.keys()):
        a, b = first[key], second[key]
        columns = [c for c in a.columns if c in b.columns and c not in WALL_CLOCK_COLUMNS | ignore]
        compared = min(len(a), len(b))
        found = first_differing_row(a, b, columns)
        if found is None:
            rows.append([*key, compared, compared, "", "", "none"])
            continue
        position, differing = found
        shown = "; ".join(
            f"{c} {a.at[position, c]} vs {b.at[position, c]}" for c in differing[:show]
        )
        if len(differing) > show:
            shown += f"; and {len(differing) - show} more"
        rows.append(
            [
                *key,
                compared,
                position,
                a.at[position, UPDATE_COLUMN],
                a.at[position, STEP_COLUMN],
                shown,
            ]
        )
    if not rows:
        raise SystemExit("the two sides share no (env_id, seed)")
    return pd.DataFrame(
        rows,
        columns=["env_id", "seed", "rows", "equal_rows", "first_update", "first_step", "differs"],
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for side in ("first", "second"):
        parser.add_argument(
            f"--{side}",
            nargs=2,
            required=True,
            metavar=("SWEEP", "METHOD"),
            help="e.g. results/x ppo",
        )
    parser.add_argument(
        "--ignore",
        nargs="+",
        default=[],
        metavar="COLUMN",
        help="columns to leave out, e.g. train/robust_loss (logged but not trained on in warm-up)",
    )
    parser.add_argument("--show", type=int, default=2, help="differing columns to print per pair")
    args = parser.parse_args()
    table = compare(
        logs_by_seed(*args.first), logs_by_seed(*args.second), args.show, frozenset(args.ignore)
    )
    with pd.option_context("display.max_colwidth", None, "display.width", 250):
        print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
