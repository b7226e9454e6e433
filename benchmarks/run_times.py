"""Training and evaluation times of committed runs, from their ``TRAINED`` and ``DONE`` markers:
per method, the seeds' training wall and CPU seconds (a JAX cell trains its seeds in one program,
so every seed records the cell's time) and the summed evaluation seconds. A run resumed from a
checkpoint reports ``train_seconds_total`` (every process's training time, summed through its
checkpoints); one resumed from a checkpoint written before that was recorded has only the
resuming process's time, and is flagged with the step it resumed at. The machines that trained
each method's runs are listed with the step each took over at (``TRAINED``'s ``trained_on``; a
marker written before that was recorded names only the last machine, the one before a resume
reads ``unknown``). Used for the wall-time figures in results/README.md and docs/results.md::

    .venv/bin/python benchmarks/run_times.py results/table1-lavagap-ppo-converged-500k
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

from lrpg.experiments.rundir import runs_under


def machines(trained: dict) -> str:
    """The machines of a ``TRAINED`` marker, ``"<cpu> from step <n>"`` piece by piece."""
    pieces = trained.get("trained_on")
    if pieces is None:  # written before the record: the last machine, from where it resumed
        resumed = int(trained.get("resumed_at", 0))
        pieces = [{"from_step": 0, "machine": None}] if resumed else []
        pieces.append({"from_step": resumed, "machine": trained.get("machine")})
    return ", ".join(
        f"{(piece['machine'] or {}).get('cpu', 'unknown')} from step {piece['from_step']}"
        for piece in pieces
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    args = parser.parse_args()
    rows: dict[str, list[tuple[int, float, float, float, int]]] = defaultdict(list)
    machines_of: dict[str, set[str]] = defaultdict(set)
    for run in runs_under(args.sweeps):
        config = run.read_config()
        trained = json.loads(run.file("TRAINED").read_text())
        done = json.loads(run.file("DONE").read_text())
        total = trained.get("train_seconds_total")
        resumed_at = int(trained.get("resumed_at", 0)) if total is None else 0
        machines_of[f"{config['env_id']} {config['method']}"].add(machines(trained))
        rows[f"{config['env_id']} {config['method']}"].append(
            (
                config["seed"],
                total if total is not None else trained.get("train_seconds", float("nan")),
                trained.get("train_cpu_seconds", float("nan")),
                done.get("eval_seconds", float("nan")),
                resumed_at,  # 0 unless only the last process's time is known
            )
        )
    for key, seeds in sorted(rows.items()):
        seeds.sort()
        resumed = sorted({s[4] for s in seeds if s[4]})
        partial = f" (resumed at step {resumed}: the last process's time only)" if resumed else ""
        print(
            f"{key}: {len(seeds)} runs; training s per seed "
            f"{[round(s[1]) for s in seeds]}, training CPU s {[round(s[2]) for s in seeds]}"
            f"{partial}; evaluation s summed {sum(s[3] for s in seeds):.0f}; "
            f"trained on {' | '.join(sorted(machines_of[key]))}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
