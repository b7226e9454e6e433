"""Methods side by side along training: one panel per condition, per method the median of its
agents' scores with its 95% bootstrap interval, from the ``summary.csv`` files that
``benchmarks/robustness_over_training.py`` wrote (one folder per method)::

    .venv/bin/python benchmarks/plot_over_training.py \\
        results/table1-lavagap-ppo-paper-6m-over-training/ppo \\
        results/table1-lavagap-ppo-paper-6m-over-training/lr_ppo_ku \\
        --out results/table1-lavagap-ppo-paper-6m-over-training \\
        --mark 2000896 "robustness term starts"

Writes ``<out>/over_training.png``. A method is named by its folder (``ppo``, ``lr_ppo_ku``)
and shown by the paper's name for it; ``--label FOLDER LABEL`` names a folder's line otherwise
(two folders of one method, such as ``sa_ppo_k1`` and ``sa_ppo_k1_authors``, trained with
different options). Nothing is scored here: the plot is of committed data.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from lrpg.experiments.curves import method_label
from lrpg.experiments.paper import condition_label
from lrpg.experiments.report.plots import save_figure

COLUMNS = ("num_timesteps", "condition", "median", "median_low", "median_high")


def read_summaries(folders: list[Path]) -> dict[str, pd.DataFrame]:
    """Each folder's ``summary.csv``, keyed by the folder's name (the method).

    :raises ValueError: when a folder has no ``summary.csv``, lacks one of its columns, or two
        folders share a name.
    """
    summaries: dict[str, pd.DataFrame] = {}
    for folder in folders:
        path = folder / "summary.csv"
        if not path.exists():
            raise ValueError(f"{folder} holds no summary.csv (run robustness_over_training.py)")
        summary = pd.read_csv(path)
        missing = [c for c in COLUMNS if c not in summary.columns]
        if missing:
            raise ValueError(f"{path} lacks the columns {missing}")
        if folder.name in summaries:
            raise ValueError(f"two folders are named {folder.name!r}: one per method")
        summaries[folder.name] = summary
    return summaries


def add_mark_argument(parser: argparse.ArgumentParser) -> None:
    """``--mark STEP LABEL`` (repeatable), read by :func:`marks_of`; also used by
    ``benchmarks/plot_agent_returns.py``."""
    parser.add_argument(
        "--mark",
        nargs=2,
        action="append",
        default=[],
        metavar=("STEP", "LABEL"),
        help="a dashed vertical line at STEP, e.g. where a warm-up ends (repeatable)",
    )


def marks_of(args: argparse.Namespace) -> list[tuple[int, str]]:
    """The (step, label) pairs given with ``--mark``."""
    return [(int(step), label) for step, label in args.mark]


def draw_marks(ax: Any, marks: Sequence[tuple[int, str]]) -> None:
    """Each of ``marks`` (step, label) a dashed vertical line in ``ax``."""
    for step, label in marks:
        ax.axvline(step, color="0.4", ls="--", lw=1, label=label)


def labels_of(pairs: Sequence[Sequence[str]]) -> dict[str, str]:
    """The (folder, label) pairs given with ``--label`` as a mapping.

    :raises ValueError: when a folder is given two labels.
    """
    labels: dict[str, str] = {}
    for folder, label in pairs:
        if folder in labels:
            raise ValueError(f"--label names the folder {folder!r} twice")
        labels[folder] = label
    return labels


def repeated_names(names: Sequence[str]) -> list[str]:
    """The names that occur more than once in ``names``, sorted: for refusing a plot in which
    two lines or panels would carry one name (and so could not be told apart)."""
    return sorted({name for name in names if names.count(name) > 1})


def line_labels(summaries: Mapping[str, pd.DataFrame], labels: Mapping[str, str]) -> list[str]:
    """Each summary's name in the legend, in ``summaries``' order: ``labels[folder]`` where
    given, else the paper's name of the method the folder is named after.

    :raises ValueError: when ``labels`` names a folder that is not among ``summaries`` (a typo
        would otherwise leave the line named by its folder without notice) or two lines would
        share a name.
    """
    unknown = sorted(set(labels) - set(summaries))
    if unknown:
        raise ValueError(f"--label names {unknown}, not among the folders {list(summaries)}")
    names = [labels.get(folder, method_label(folder)) for folder in summaries]
    repeated = repeated_names(names)
    if repeated:
        raise ValueError(f"two lines would be named {repeated}: name one with --label")
    return names


def plot(
    summaries: dict[str, pd.DataFrame],
    title: str,
    out: Path,
    marks: Sequence[tuple[int, str]] = (),
    labels: Mapping[str, str] | None = None,
) -> Path:
    """A grid of panels, one per condition (in the first summary's order), a line per method
    (named by :func:`line_labels` from ``labels``); each of ``marks`` (step, label) a dashed
    vertical line in every panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = line_labels(summaries, labels or {})
    conditions = list(dict.fromkeys(next(iter(summaries.values()))["condition"]))
    cols = 3
    rows = -(-len(conditions) // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4 * cols, 3 * rows), sharex=True, sharey=True, squeeze=False
    )
    flat = axes.ravel()
    for ax, condition in zip(flat[: len(conditions)], conditions, strict=True):
        for i, (name, summary) in enumerate(zip(names, summaries.values(), strict=True)):
            group = summary[summary["condition"] == condition].sort_values("num_timesteps")
            if group.empty:
                continue
            color = f"C{i % 10}"
            steps = group["num_timesteps"]
            ax.plot(steps, group["median"], "o-", ms=3, color=color, label=name)
            ax.fill_between(
                steps, group["median_low"], group["median_high"], color=color, alpha=0.2
            )
        draw_marks(ax, marks)
        ax.set_title(condition_label(condition))
    for ax in flat[len(conditions) :]:
        ax.set_visible(False)
    for ax in flat[(rows - 1) * cols :]:
        ax.set_xlabel("training timesteps")
    for ax in flat[::cols]:
        ax.set_ylabel("median score (95% CI)")
    flat[0].legend(fontsize="small")
    fig.suptitle(title)
    return save_figure(fig, out, "over_training")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="one folder per method")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="scores along training")
    parser.add_argument(
        "--label",
        nargs=2,
        action="append",
        default=[],
        metavar=("FOLDER", "LABEL"),
        help="in the legend, call the line of the folder named FOLDER LABEL (repeatable)",
    )
    add_mark_argument(parser)
    args = parser.parse_args()
    try:
        summaries = read_summaries(args.folders)
        path = plot(summaries, args.title, args.out, marks_of(args), labels_of(args.label))
    except ValueError as error:
        raise SystemExit(str(error)) from error
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
