"""The report's tables as text: Markdown, LaTeX and CSV in the paper's layouts
(:data:`lrpg.experiments.paper.LAYOUTS`), the details table and the trade-off table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from lrpg.experiments.methods import COLUMN_LABELS
from lrpg.experiments.paper import (
    ENV_SHORT,
    TABLE_COLUMNS,
    TableLayout,
    condition_label,
)
from lrpg.experiments.report.statistics import (
    tradeoff_conditions,
)


def _cell(entry: pd.Series | None, latex: bool) -> str:
    if entry is None:
        return "–" if not latex else "--"
    value = f"{entry['median']:.2f}"
    if entry["best"]:
        value = rf"\bf{{{value}}}" if latex else f"**{value}**"
    sep = r"$\pm$" if latex else " ± "
    return f"{value}{sep}{entry['std']:.3f}"


def _layout_grid(
    entries: pd.DataFrame, layout: TableLayout
) -> tuple[list[str], list[tuple[str, str, list[str]]]] | None:
    """Columns and rows (env, condition, cells) of a layout, or None when it has no data."""
    present = entries[
        entries["env_id"].isin(layout.envs) & entries["condition"].isin(layout.conditions)
    ]
    if present.empty:
        return None
    families = [f for f in layout.families if (present["algo"] == f).any()]
    columns = [c for f in families for c in TABLE_COLUMNS[f]]
    index = {(r.env_id, r.column, r.condition): r for r in present.itertuples(index=False)}
    rows = []
    for env_id in layout.envs:
        if not (present["env_id"] == env_id).any():
            continue
        for condition in layout.conditions:
            entries_row = [index.get((env_id, column, condition)) for column in columns]
            if any(entry is not None for entry in entries_row):
                rows.append((env_id, condition, entries_row))
    return columns, rows


def render_table(entries: pd.DataFrame, layout: TableLayout, fmt: str) -> str | None:
    """A layout as Markdown (``md``), LaTeX (``tex``) or CSV (``csv``); None without data."""
    grid = _layout_grid(entries, layout)
    if grid is None:
        return None
    columns, rows = grid
    latex = fmt == "tex"

    def cell(entry: Any) -> str:
        return _cell(None if entry is None else pd.Series(entry._asdict()), latex)

    if fmt == "csv":
        records = []
        for env_id, condition, row in rows:
            record = {"env": ENV_SHORT.get(env_id, env_id), "condition": condition}
            for column, entry in zip(columns, row, strict=True):
                record[COLUMN_LABELS[column][0]] = (
                    "" if entry is None else f"{entry.median:.6g}±{entry.std:.6g}"
                )
            records.append(record)
        return pd.DataFrame(records).to_csv(index=False)
    if fmt == "md":
        header = "| Noise | " + " | ".join(COLUMN_LABELS[c][0] for c in columns) + " |"
        lines = [f"**{layout.title}**", "", header, "|---|" + "---:|" * len(columns)]
        current = None
        for env_id, condition, row in rows:
            if env_id != current:
                lines.append(f"| *{ENV_SHORT.get(env_id, env_id)}* |" + " |" * len(columns))
                current = env_id
            cells = " | ".join(cell(e) for e in row)
            lines.append(f"| {condition_label(condition)} | {cells} |")
        return "\n".join(lines) + "\n"
    if fmt == "tex":
        spec = "@{}l" + "r" * len(columns) + "@{}"
        lines = [
            r"\begin{table*}\centering\tiny",
            rf"\begin{{tabular}}{{{spec}}}\toprule",
            "Noise & " + " & ".join(COLUMN_LABELS[c][1] for c in columns) + r"\\ \midrule",
        ]
        current = None
        for env_id, condition, row in rows:
            if env_id != current:
                if current is not None:
                    lines.append(r"\midrule")
                lines.append(
                    rf"\multicolumn{{2}}{{l}}{{\emph{{{ENV_SHORT.get(env_id, env_id)}}}}}\\"
                )
                current = env_id
            lines.append(
                condition_label(condition, latex=True)
                + " & "
                + " & ".join(cell(e) for e in row)
                + r"\\"
            )
        lines += [r"\bottomrule", r"\end{tabular}", rf"\caption{{{layout.title}}}", r"\end{table*}"]
        return "\n".join(lines) + "\n"
    raise ValueError(f"fmt={fmt!r} is unknown; expected 'md', 'tex' or 'csv'")


def render_details(entries: pd.DataFrame) -> str:
    """Markdown table of every entry: n, median ± std, the median agent's score (its seed),
    IQM [95% CI], regret rho [95% CI]."""
    lines = [
        "| env | noise | method | n | median ± std | median agent (seed) | IQM [95% CI] "
        "| rho [95% CI] |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for e in entries.itertuples(index=False):
        rho = (
            "–"
            if np.isnan(e.regret)
            else f"{e.regret:.3f} [{e.regret_low:.3f}, {e.regret_high:.3f}]"
        )
        lines.append(
            f"| {ENV_SHORT.get(e.env_id, e.env_id)} | {condition_label(e.condition)} | {e.method} "
            f"| {e.n_agents} | {e.median:.3f} ± {e.std:.3f} "
            f"| {e.median_agent:.3f} (s{e.median_agent_seed}) "
            f"| {e.iqm:.3f} [{e.iqm_low:.3f}, {e.iqm_high:.3f}] | {rho} |"
        )
    return "\n".join(lines) + "\n"


def render_paper_comparison(table: pd.DataFrame, fmt: str) -> str | None:
    """A :func:`~lrpg.experiments.report.statistics.paper_comparison` as Markdown (``md``) or
    CSV (``csv``, the table itself); None when no measured entry is one the paper reports."""
    if table.empty:
        return None
    if fmt == "csv":
        return table.to_csv(index=False)
    if fmt != "md":
        raise ValueError(f"fmt={fmt!r} is unknown; expected 'md' or 'csv'")
    counts = table["verdict"].value_counts()
    summary = ", ".join(
        f"{counts.get(v, 0)} {v}" for v in ("consistent", "ours higher", "ours lower")
    )
    lines = [
        "**Beside the paper** (median ± std across agents, ours with the 95% bootstrap interval "
        "of the median; the verdict says whether the paper's median, to its printed precision, "
        f"lies in that interval; {len(table)} entries: {summary})",
        "",
        "| env | noise | method | n | ours: median ± std [95% CI] | paper | ours - paper "
        "| verdict |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    for r in table.to_dict("records"):
        lines.append(
            f"| {ENV_SHORT.get(r['env_id'], r['env_id'])} | {condition_label(r['condition'])} "
            f"| {COLUMN_LABELS[r['column']][0]} | {r['n_agents']} "
            f"| {r['median']:.2f} ± {r['std']:.3f} [{r['median_low']:.2f}, {r['median_high']:.2f}] "
            f"| {r['paper_median']:.2f} ± {r['paper_std']:.3f} | {r['difference']:+.2f} "
            f"| {r['verdict']} |"
        )
    return "\n".join(lines) + "\n"


def _interval_text(point: float, low: float, high: float) -> str:
    return "–" if np.isnan(point) else f"{point:.3f} [{low:.3f}, {high:.3f}]"


def render_tradeoff(table: pd.DataFrame, fmt: str) -> str | None:
    """A :func:`tradeoff_table` as Markdown (``md``, one section per environment) or CSV
    (``csv``, the table itself); None when it is empty."""
    if table.empty:
        return None
    if fmt == "csv":
        return table.to_csv(index=False)
    if fmt != "md":
        raise ValueError(f"fmt={fmt!r} is unknown; expected 'md' or 'csv'")
    lines = [
        "**The utility-robustness trade-off** (clean return: median ± std across agents and "
        "IQM [95% CI]; rho = clean return - return under the condition, mean [95% CI])",
        "",
    ]
    for env_id, env_table in table.groupby("env_id", sort=False):
        conditions = [
            c for c in tradeoff_conditions(env_table) if env_table[f"rho_{c}"].notna().any()
        ]
        rho_headers = "".join(f" rho {condition_label(c)} [95% CI] |" for c in conditions)
        lines += [
            f"*{ENV_SHORT.get(env_id, env_id)}*",
            "",
            "| method | tolerance | n | clean return (median ± std) | clean IQM [95% CI] |"
            + rho_headers,
            "|---|---:|---:|---:|---:|" + "---:|" * len(conditions),
        ]
        for r in env_table.to_dict("records"):
            tolerance = "–" if np.isnan(r["tolerance"]) else f"{r['tolerance']:g}"
            label = COLUMN_LABELS[r["column"]][0]
            rhos = "".join(
                " " + _interval_text(r[f"rho_{c}"], r[f"rho_{c}_low"], r[f"rho_{c}_high"]) + " |"
                for c in conditions
            )
            lines.append(
                f"| {label} | {tolerance} | {r['n_agents']} | {r['median']:.3f} ± {r['std']:.3f} "
                f"| {_interval_text(r['iqm'], r['iqm_low'], r['iqm_high'])} |{rhos}"
            )
        lines.append("")
    return "\n".join(lines)
