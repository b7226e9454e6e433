"""Each agent's training return along training, one panel per method and a line per agent:
where a median hides what happens to single agents, such as SA-PPO's term taking one agent's
task and leaving another's::

    .venv/bin/python benchmarks/plot_agent_returns.py results/table1-lavagap-ppo-paper-6m \\
        --methods sa_ppo_k1 sa_ppo_k0.1 --from-step 1800000 \\
        --mark 2000896 "robustness term starts" \\
        --out results/table1-lavagap-ppo-paper-6m-over-training

``--panel SWEEP METHOD TITLE`` (repeatable) adds a panel of one method's runs under one sweep,
titled TITLE, after those of ``--methods``: for one method trained in two sweeps with different
options, such as SA-PPO's KL term and the authors' term::

    .venv/bin/python benchmarks/plot_agent_returns.py results/table1-lavagap-ppo-paper-6m \\
        --methods sa_ppo_k1 \\
        --panel results/table1-lavagap-ppo-paper-6m-sappo-authors-loss sa_ppo_k1 \\
            "SA-PPO(kappa=1), authors' term" \\
        --out results/table1-lavagap-ppo-paper-6m-over-training

Writes ``<out>/agent_returns.png``. The values are each run's logged ``rollout/ep_rew_mean``
(the mean return of its last 100 training episodes, with the training disturbance that the
method trains under), from ``progress.csv`` once the run is trained, and for a JAX run still in
training from the log its committed ``checkpoint/`` holds, so a finished method and one in
training can be drawn side by side. Nothing is trained or scored here: the plot is of
committed data.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

# sibling scripts: benchmarks/ is on sys.path when this file is run as a script
from plot_over_training import add_mark_argument, draw_marks, marks_of, repeated_names
from training_log_at import FINISHED, IN_TRAINING, STEP_COLUMN, method_logs

from lrpg.experiments.curves import method_label
from lrpg.experiments.report.plots import save_figure

RETURN_COLUMN = "rollout/ep_rew_mean"
ANY_STATE = (*FINISHED, "trained", *IN_TRAINING)
"""Runs evaluated, trained but not yet evaluated, and in training: every run with a log."""


def agent_returns(
    sweeps: Sequence[str], methods: Sequence[str]
) -> dict[str, dict[int, pd.DataFrame]]:
    """Per method (in the order given) and seed, the run's steps and training returns, from
    every run with a training log (finished or in training).

    :raises ValueError: when a method has no run under ``sweeps`` with a training log, or two
        runs of one method share a seed (give one sweep per environment).
    """
    found: dict[str, dict[int, pd.DataFrame]] = {}
    for method in methods:
        seeds: dict[int, pd.DataFrame] = {}
        for config, log in method_logs(sweeps, method, ANY_STATE):
            if config["seed"] in seeds:
                raise ValueError(
                    f"two runs of {method} with seed {config['seed']} under {sweeps}: "
                    "give the sweep of one environment"
                )
            seeds[config["seed"]] = (
                log[[STEP_COLUMN, RETURN_COLUMN]].dropna().sort_values(STEP_COLUMN)
            )
        if not seeds:
            raise ValueError(f"no run of method {method!r} with a training log under {sweeps}")
        found[method] = seeds
    return found


def panel_returns(
    sweeps: Sequence[str],
    methods: Sequence[str],
    panels: Sequence[Sequence[str]] = (),
) -> dict[str, dict[int, pd.DataFrame]]:
    """What :func:`plot` draws, keyed by each panel's title: one panel per method of
    ``methods`` under ``sweeps`` (titled by the paper's name for it), then one per
    ``(sweep, method, title)`` of ``panels``.

    :raises ValueError: as :func:`agent_returns`; when no panel is asked for, ``methods``
        come without ``sweeps`` or ``sweeps`` without ``methods`` (a ``--panel`` names its
        own), or two panels share a title.
    """
    if methods and not sweeps:
        raise ValueError("--methods needs the sweep folder(s) to read them from")
    if sweeps and not methods:
        raise ValueError(f"sweep folders {list(sweeps)} without --methods to read from them")
    if not methods and not panels:
        raise ValueError("nothing to plot: give --methods with sweep folders, or --panel")
    titled = []
    if methods:
        found = agent_returns(sweeps, methods)
        titled = [(method_label(method), found[method]) for method in methods]
    for sweep, method, title in panels:
        titled.append((title, agent_returns([sweep], [method])[method]))
    titles = [title for title, _ in titled]
    repeated = repeated_names(titles)
    if repeated:
        raise ValueError(f"two panels would be titled {repeated}: give a --panel another title")
    return dict(titled)


def plot(
    returns: dict[str, dict[int, pd.DataFrame]],
    out: Path,
    title: str,
    from_step: int = 0,
    marks: Sequence[tuple[int, str]] = (),
) -> Path:
    """One panel per entry of ``returns`` (titled by its key, as :func:`panel_returns` gives
    them), a line per agent (labelled by seed) from ``from_step`` on; each of ``marks`` (step,
    label) a dashed vertical line in every panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(returns), figsize=(5 * len(returns), 3.5), sharey=True, squeeze=False
    )
    for ax, (panel, seeds) in zip(axes[0], returns.items(), strict=True):
        for i, (seed, curve) in enumerate(sorted(seeds.items())):
            shown = curve[curve[STEP_COLUMN] >= from_step]
            ax.plot(
                shown[STEP_COLUMN], shown[RETURN_COLUMN], lw=1, color=f"C{i % 10}", label=f"s{seed}"
            )
        draw_marks(ax, marks)
        ax.set_title(panel)
        ax.set_xlabel("training timesteps")
    axes[0][0].set_ylabel("training return (last 100 episodes)")
    axes[0][-1].legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1))
    fig.suptitle(title)
    return save_figure(fig, out, "agent_returns")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="*", help="the sweep folder(s) of one environment")
    parser.add_argument("--methods", nargs="+", default=[], help="e.g. sa_ppo_k1 ppo")
    parser.add_argument(
        "--panel",
        nargs=3,
        action="append",
        default=[],
        metavar=("SWEEP", "METHOD", "TITLE"),
        help="a panel of METHOD's runs under SWEEP, titled TITLE, after --methods' (repeatable)",
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="training return per agent")
    parser.add_argument("--from-step", type=int, default=0, help="start the x axis here")
    add_mark_argument(parser)
    args = parser.parse_args()
    try:
        returns = panel_returns(args.sweeps, args.methods, args.panel)
    except ValueError as error:
        raise SystemExit(str(error)) from error
    print(plot(returns, args.out, args.title, args.from_step, marks_of(args)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
