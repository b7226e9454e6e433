"""The report: the paper's tables (Markdown, LaTeX, CSV) and plots, from complete runs only.

Statistics per table entry (environment, method, condition), over the agents (seeds):

* ``median`` ± ``std``: the median over agents of each agent's mean return, and the standard
  deviation (``ddof=0``) of those means across agents -- the paper's entry (Section 6: "scores
  of the median agent"; DESIGN.md: ± is the std across agents);
* ``median_agent`` (``median_agent_seed``): the paper's other reading of "the median agent (as
  in Zhang et al.)": one agent per method and environment, the median when the agents are ranked
  by their worst score under the attacks (Zhang et al.'s SA_PPO README ranks by the strongest
  attack), and its score under each condition, so that a row shows one agent
  (:func:`~lrpg.experiments.report.statistics.median_agent`). The authors' LRPG code takes
  ``median`` (per entry); both are reported (Details table, ``entries.csv``);
* ``[median_low, median_high]``: the 95% stratified-bootstrap percentile interval of
  ``median`` (resampling agents), which ``paper_comparison.md`` holds against the paper's
  reported median (:func:`~lrpg.experiments.report.statistics.paper_comparison`);
* ``iqm`` with ``[iqm_low, iqm_high]``: rliable's interquartile mean of the agents' means with a
  95% stratified-bootstrap percentile interval;
* ``regret`` with ``[regret_low, regret_high]``: the robustness regret rho(pi, T) = J(pi) -
  J(<pi, T>) (Section 2), estimated per agent as its clean mean return minus its mean return
  under the condition (episodes share seeds, so the difference is paired), averaged over agents,
  with a 95% stratified-bootstrap interval over agents (rliable).

SA-PPO is trained with several kappas; as in Appendix C its column holds, per environment and
condition, the kappa with the best median (the chosen kappa is kept in the CSV). Runs of a
tolerance sweep (``lrpg sweep --tolerances``) are the variants ``<method>-tol<t>`` of their
method: the paper's tables keep, like SA-PPO's kappas, the best variant per entry, and the
trade-off table and plot (:func:`tradeoff_table`, :func:`plot_tradeoff`) show every tolerance
against the vanilla method of the family.

The package has one module per job: :mod:`~lrpg.experiments.report.loading` (runs, episodes,
training logs), :mod:`~lrpg.experiments.report.statistics` (scores, intervals, table entries,
the trade-off table), :mod:`~lrpg.experiments.report.plateau` (where the training curves
plateau, the ``converged`` preset's measurement), :mod:`~lrpg.experiments.report.render` (Markdown, LaTeX, CSV),
:mod:`~lrpg.experiments.report.plots` and :mod:`~lrpg.experiments.report.build`
(:func:`build_report`, what ``lrpg report`` runs). The paper's table layouts, columns and
environment names are facts of :mod:`lrpg.experiments.paper`; the names below are re-exported here.
"""

from lrpg.experiments.paper import (
    CONTINUOUS_ENV_IDS as CONTINUOUS,
)
from lrpg.experiments.paper import (
    ENV_SHORT,
    LAYOUTS,
    TableLayout,
    env_stem,
)
from lrpg.experiments.paper import (
    MINIGRID_ENV_IDS as MINIGRID,
)
from lrpg.experiments.report.build import build_report
from lrpg.experiments.report.loading import (
    constraint_traces,
    find_runs,
    incomplete_runs,
    learning_curves,
    load_episodes,
)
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
    ENTRY_KEYS,
    agent_scores,
    median_agent,
    paper_comparison,
    summarize,
    table_entries,
    tradeoff_conditions,
    tradeoff_table,
)

__all__ = [
    "CONTINUOUS",
    "ENTRY_KEYS",
    "ENV_SHORT",
    "LAYOUTS",
    "MINIGRID",
    "TableLayout",
    "agent_scores",
    "median_agent",
    "paper_comparison",
    "build_report",
    "env_stem",
    "find_runs",
    "incomplete_runs",
    "constraint_traces",
    "learning_curves",
    "load_episodes",
    "plot_constraint_traces",
    "plot_learning_curves",
    "plot_tradeoff",
    "plot_utility_robustness",
    "render_details",
    "render_paper_comparison",
    "render_table",
    "render_tradeoff",
    "summarize",
    "table_entries",
    "tradeoff_conditions",
    "tradeoff_table",
]
