"""The whole report: read the runs, compute the statistics, write tables, plots and ``runs.json``."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path
from typing import Any

from lrpg.experiments.paper import (
    LAYOUTS,
)
from lrpg.experiments.report.loading import (
    constraint_traces,
    find_runs,
    learning_curves,
    load_episodes,
)
from lrpg.experiments.report.plateau import plateau_table, render_plateaus
from lrpg.experiments.report.plots import (
    plot_constraint_traces,
    plot_learning_curves,
    plot_tradeoff,
    plot_utility_robustness,
)
from lrpg.experiments.report.render import (
    render_details,
    render_paper_comparison,
    render_table,
    render_tradeoff,
)
from lrpg.experiments.report.statistics import (
    paper_comparison,
    summarize,
    table_entries,
    tradeoff_table,
)
from lrpg.experiments.rundir import atomic_write_text


def build_report(
    sweep_dirs: Iterable[str | os.PathLike[str]],
    out: str | os.PathLike[str] | None = None,
    reps: int = 2000,
    seed: int = 0,
    plots: bool = True,
) -> dict[str, Any]:
    """Read the complete runs under ``sweep_dirs`` and write the report into ``out`` (default:
    ``<first sweep dir>/report``).

    Files: ``summary.csv`` (every statistic of every method), ``entries.csv`` (one row per table
    entry), ``<table>.md/.tex/.csv`` per layout with data, ``report.md`` (all tables and the
    details), ``learning_<env>.png``, ``curves_<env>.png`` (evaluation during training,
    :mod:`~lrpg.experiments.curves`), ``utility_robustness_<env>.png``, ``plateaus.md/.csv``
    (where each method's training curve plateaued, :mod:`~lrpg.experiments.report.plateau`),
    ``paper_comparison.md/.csv`` (every entry the paper reports too, beside its number,
    :func:`~lrpg.experiments.report.statistics.paper_comparison`) and, for a tolerance sweep,
    ``tradeoff.md/.csv`` and ``tradeoff_<env>.png`` (:func:`tradeoff_table`).

    :returns: ``{"markdown": report text, "files": [paths], "n_runs": int}``.
    """
    sweep_dirs = [Path(p) for p in sweep_dirs]
    if not sweep_dirs:
        raise ValueError("build_report needs at least one sweep directory")
    runs = find_runs(sweep_dirs)
    if not runs:
        raise ValueError(
            f"no complete runs (with a DONE marker) under {[str(p) for p in sweep_dirs]}"
        )
    out_dir = Path(out) if out is not None else sweep_dirs[0] / "report"
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarize(load_episodes(runs), reps=reps, seed=seed)
    entries = table_entries(summary)
    files: list[Path] = []

    def write(name: str, text: str) -> None:
        atomic_write_text(out_dir / name, text)
        files.append(out_dir / name)

    write("summary.csv", summary.to_csv(index=False))
    write("entries.csv", entries.to_csv(index=False))
    sections = [f"# lrpg report ({len(runs)} complete runs)\n"]

    def write_table(
        stem: str, render: Callable[[str], str | None], formats: tuple[str, ...]
    ) -> None:
        """``<stem>.<fmt>`` for each format ``render`` gives text for; the Markdown one also
        goes into report.md."""
        for fmt in formats:
            text = render(fmt)
            if text is not None:
                write(f"{stem}.{fmt}", text)
                if fmt == "md":
                    sections.append(text)

    for layout in LAYOUTS:
        write_table(layout.name, partial(render_table, entries, layout), ("md", "tex", "csv"))
    tradeoff = tradeoff_table(summary)
    write_table("tradeoff", partial(render_tradeoff, tradeoff), ("md", "csv"))
    comparison = paper_comparison(entries)
    write_table("paper_comparison", partial(render_paper_comparison, comparison), ("md", "csv"))
    sections += [
        "**Details** (median ± std across agents; IQM and rho with 95% bootstrap CIs)\n",
        render_details(entries),
    ]
    training_curves = learning_curves(runs)
    plateaus = plateau_table(training_curves)
    plateau_text = render_plateaus(plateaus)
    if plateau_text is not None:
        write("plateaus.csv", plateaus.to_csv(index=False))
        write("plateaus.md", plateau_text)
        sections.append(plateau_text)
    markdown = "\n".join(sections)
    write("report.md", markdown)
    if plots:
        files += plot_learning_curves(training_curves, out_dir)
        files += plot_constraint_traces(constraint_traces(runs), out_dir)
        from lrpg.experiments.curves import plot_robustness_curves, robustness_curves

        files += plot_robustness_curves(robustness_curves(runs), out_dir)
        files += plot_utility_robustness(entries, out_dir)
        if not tradeoff.empty:
            files += plot_tradeoff(tradeoff, out_dir)
    atomic_write_text(
        out_dir / "runs.json", json.dumps(sorted(str(r.path) for r in runs), indent=2)
    )
    return {"markdown": markdown, "files": [str(f) for f in files], "n_runs": len(runs)}
