"""The analysis scripts behind statements, tables and plots in results/README.md and
docs/results.md: training_log_at, first_difference, plot_agent_returns, plot_over_training,
robustness_over_training, scores_by_checkpoint, episode_outcomes, learning_onsets,
lambda_summary, run_times, paper_differences, agent_scores, compare_weights and
action_probabilities. They read the data the project commits (training logs, checkpoints,
evaluations, markers), so a silent mistake in one is a wrong published number."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import action_probabilities
import agent_scores
import compare_weights
import episode_outcomes
import first_difference
import lambda_summary
import learning_onsets
import numpy as np
import pandas as pd
import paper_differences
import plot_agent_returns
import plot_over_training
import pytest
import robustness_over_training as rot
import run_times
import scores_by_checkpoint
import torch
import training_log_at

from lrpg.envs import make_vec_env
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.run_config import as_run_config
from lrpg.experiments.rundir import PROGRESS_FILE, RunDir, atomic_write_yaml
from lrpg.experiments.runner import run_name
from lrpg.experiments.train import build_model
from run_fixtures import write_finished_run

ENV = "MiniGrid-LavaGapS6-v0"
STEP = training_log_at.STEP_COLUMN
RETURN = plot_agent_returns.RETURN_COLUMN


def finished_run(
    sweep: Path,
    method: str,
    seed: int,
    log: pd.DataFrame | None = None,
    returns: dict[str, list[float]] | None = None,
) -> Path:
    """A finished run of ``method`` with ``returns`` per condition (default: a clean score of
    ``seed / 10``), a training state of ``4096 + seed`` steps and, given, ``log`` as its
    ``progress.csv``."""
    returns = returns or {"clean": [seed / 10]}
    conditions = "protocol.conditions=[" + ",".join(returns) + "]"
    config = resolve_run_config(method, ENV, seed, "quick", [conditions])
    path = write_finished_run(sweep, run_name(method, ENV, seed), config, returns)
    (path / "training_state.json").write_text(json.dumps({"num_timesteps": 4096 + seed}))
    if log is not None:
        log.to_csv(path / PROGRESS_FILE, index=False)
    return path


def log_of(steps: list[int], returns: list[float]) -> pd.DataFrame:
    return pd.DataFrame({STEP: steps, RETURN: returns, "train/loss": np.arange(len(steps))})


# ----------------------------------------------------------------------------------------------
# training_log_at.py
# ----------------------------------------------------------------------------------------------
def test_a_value_is_the_last_logged_row_at_or_before_the_step():
    # rows out of order on purpose: the log is sorted by step before reading
    log = log_of([300, 100, 200], [0.7, float("nan"), 0.5])
    got = training_log_at.values_at(log, [50, 100, 150, 200, 299, 300, 10_000], RETURN)
    # before the first row: NaN; at 100 and 150 the row at 100 holds no return yet: NaN
    np.testing.assert_array_equal(got, [np.nan, np.nan, np.nan, 0.5, 0.5, 0.7, 0.7])


def test_a_missing_column_is_named_with_the_columns_the_log_has():
    with pytest.raises(ValueError, match=r"no column 'rollout/ep_rew_max'.*train/loss"):
        training_log_at.values_at(log_of([1], [0.0]), [1], "rollout/ep_rew_max")


def test_the_logs_of_a_method_are_its_finished_runs_with_a_log(tmp_path: Path):
    logs = {seed: log_of([2048 * (seed + 1), 4096 * (seed + 1)], [0.1, 0.2]) for seed in (0, 1)}
    for seed, log in logs.items():
        finished_run(tmp_path, "sa_ppo_k1", seed, log)
    finished_run(tmp_path, "ppo", 0, log_of([1], [0.9]))  # another method
    (tmp_path / "report").mkdir()  # a folder with no config.yaml is not a run
    (tmp_path / "report" / "table.md").write_text("|")
    unfinished = finished_run(tmp_path, "sa_ppo_k1", 3, log_of([1], [0.5]))
    (unfinished / "DONE").unlink()

    found = training_log_at.method_logs([str(tmp_path)], "sa_ppo_k1", training_log_at.FINISHED)

    assert [config["seed"] for config, _ in found] == [0, 1]
    for config, log in found:
        pd.testing.assert_frame_equal(log, logs[config["seed"]])
    assert training_log_at.method_logs([str(tmp_path)], "lr_ppo_ku", training_log_at.FINISHED) == []


# ----------------------------------------------------------------------------------------------
# first_difference.py
# ----------------------------------------------------------------------------------------------
def text_log(rows: list[dict[str, str]]) -> pd.DataFrame:
    return pd.DataFrame(rows, dtype=str)


def logged(update: int, loss: str, value: str, fps: str = "100") -> dict[str, str]:
    return {
        "time/iterations": str(update),
        "time/total_timesteps": str(2048 * update),
        "time/fps": fps,
        "train/loss": loss,
        "train/value_loss": value,
    }


def test_the_first_differing_row_is_found_in_the_shared_rows_with_its_columns():
    a = text_log([logged(1, "0.5", "1.0"), logged(2, "0.25", "2.0"), logged(3, "0.1", "3.0")])
    same = text_log([logged(1, "0.5", "1.0"), logged(2, "0.25", "2.0")])  # shorter, equal
    columns = ["train/loss", "train/value_loss"]
    assert first_difference.first_differing_row(a, same, columns) is None
    # equal as numbers, not as text: "equal" is to the bit of the logged repr
    other = text_log([logged(1, "0.5", "1.0"), logged(2, "0.250", "2.5"), logged(3, "9", "9")])
    assert first_difference.first_differing_row(a, other, columns) == (1, columns)
    assert first_difference.first_differing_row(a, other, ["train/value_loss"]) == (
        1,
        ["train/value_loss"],
    )


def test_compare_pairs_runs_by_seed_and_leaves_out_wall_clock_and_ignored_columns():
    a = {
        (ENV, 0): text_log([logged(1, "0.5", "1.0", fps="90"), logged(2, "0.2", "2.0")]),
        (ENV, 1): text_log([logged(1, "0.5", "1.0"), logged(2, "0.2", "2.0")]),
        (ENV, 5): text_log([logged(1, "0.5", "1.0")]),  # only on one side: not compared
    }
    b = {
        (ENV, 0): text_log([logged(1, "0.5", "1.0", fps="120"), logged(2, "0.2", "2.0")]),
        (ENV, 1): text_log([logged(1, "0.5", "1.0"), logged(2, "0.3", "2.5")]),
    }

    table = first_difference.compare(a, b, show=1)

    assert table.values.tolist() == [
        # seed 0 differs only in time/fps, a wall-clock column
        [ENV, 0, 2, 2, "", "", "none"],
        [ENV, 1, 2, 1, "2", "4096", "train/loss 0.2 vs 0.3; and 1 more"],
    ]
    ignored = first_difference.compare(a, b, show=2, ignore=frozenset({"train/loss"}))
    assert ignored["differs"].tolist() == ["none", "train/value_loss 2.0 vs 2.5"]
    with pytest.raises(SystemExit, match="share no"):
        first_difference.compare({(ENV, 5): a[(ENV, 5)]}, b, show=1)


# ----------------------------------------------------------------------------------------------
# plot_agent_returns.py
# ----------------------------------------------------------------------------------------------
def test_agent_returns_are_per_method_and_seed_sorted_by_step_without_empty_rows(tmp_path: Path):
    finished_run(tmp_path, "sa_ppo_k1", 1, log_of([300, 100, 200], [0.3, float("nan"), 0.2]))
    finished_run(tmp_path, "sa_ppo_k1", 0, log_of([100], [0.4]))
    finished_run(tmp_path, "ppo", 0, log_of([100], [0.9]))

    returns = plot_agent_returns.agent_returns([str(tmp_path)], ["ppo", "sa_ppo_k1"])

    assert list(returns) == ["ppo", "sa_ppo_k1"]  # the order given
    assert sorted(returns["sa_ppo_k1"]) == [0, 1]
    curve = returns["sa_ppo_k1"][1]
    assert list(curve.columns) == [STEP, RETURN]
    assert curve[STEP].tolist() == [200, 300] and curve[RETURN].tolist() == [0.2, 0.3]


def test_agent_returns_refuse_a_method_without_runs_and_a_seed_seen_twice(tmp_path: Path):
    first, second = tmp_path / "a", tmp_path / "b"
    for sweep in (first, second):
        finished_run(sweep, "ppo", 0, log_of([100], [0.9]))
    with pytest.raises(ValueError, match="no run of method 'sa_ppo_k1' with a training log"):
        plot_agent_returns.agent_returns([str(first)], ["ppo", "sa_ppo_k1"])
    with pytest.raises(ValueError, match="two runs of ppo with seed 0"):
        plot_agent_returns.agent_returns([str(first), str(second)], ["ppo"])


def test_agent_returns_read_runs_whatever_their_state(tmp_path: Path, monkeypatch):
    # a finished method beside one with a run trained but not evaluated and two in training:
    # one whose checkpoint holds a log (stood in for: a JAX checkpoint takes a training to make)
    # and one without a checkpoint yet
    finished_run(tmp_path, "ppo", 0, log_of([100], [0.9]))
    trained = finished_run(tmp_path, "sa_ppo_k1", 0, log_of([100, 200], [0.1, 0.2]))
    (trained / "DONE").unlink()
    (trained / "TRAINED").write_text("")
    in_training = {}
    for seed in (1, 2):
        in_training[seed] = finished_run(tmp_path, "sa_ppo_k1", seed)
        for marker in ("DONE", "evaluation.json"):
            (in_training[seed] / marker).unlink()
    real = training_log_at.training_log_csv

    def with_a_checkpoint_log(run):  # noqa: ANN001, ANN202
        if run.path == in_training[1]:
            return log_of([100], [0.7]).to_csv(index=False)
        return real(run)

    monkeypatch.setattr(training_log_at, "training_log_csv", with_a_checkpoint_log)

    returns = plot_agent_returns.agent_returns([str(tmp_path)], ["ppo", "sa_ppo_k1"])

    assert sorted(returns["ppo"]) == [0]
    assert sorted(returns["sa_ppo_k1"]) == [0, 1]  # seed 2 has no log yet
    assert returns["sa_ppo_k1"][0][RETURN].tolist() == [0.1, 0.2]
    assert returns["sa_ppo_k1"][1][RETURN].tolist() == [0.7]


def test_panels_are_the_methods_by_their_names_then_each_panel_by_its_title(tmp_path: Path):
    kl, authors = tmp_path / "kl", tmp_path / "authors"
    finished_run(kl, "ppo", 0, log_of([100], [0.9]))
    finished_run(kl, "sa_ppo_k1", 0, log_of([100], [0.5]))
    finished_run(authors, "sa_ppo_k1", 0, log_of([100, 200], [0.1, 0.2]))

    returns = plot_agent_returns.panel_returns(
        [str(kl)], ["ppo", "sa_ppo_k1"], [(str(authors), "sa_ppo_k1", "authors' term")]
    )

    assert list(returns) == ["PPO", "SA-PPO(kappa=1)", "authors' term"]
    assert returns["SA-PPO(kappa=1)"][0][RETURN].tolist() == [0.5]  # the KL sweep's run
    assert returns["authors' term"][0][RETURN].tolist() == [0.1, 0.2]  # the other sweep's
    # a panel alone, without --methods
    alone = plot_agent_returns.panel_returns([], [], [(str(kl), "ppo", "p")])
    assert list(alone) == ["p"]


def test_panels_refuse_nothing_asked_methods_or_sweeps_alone_and_a_shared_title(tmp_path: Path):
    finished_run(tmp_path, "sa_ppo_k1", 0, log_of([100], [0.5]))
    with pytest.raises(ValueError, match="nothing to plot"):
        plot_agent_returns.panel_returns([], [], [])
    with pytest.raises(ValueError, match="--methods needs the sweep folder"):
        plot_agent_returns.panel_returns([], ["sa_ppo_k1"], [])
    with pytest.raises(ValueError, match="without --methods"):  # a panel's sweep is its own
        plot_agent_returns.panel_returns([str(tmp_path)], [], [(str(tmp_path), "sa_ppo_k1", "t")])
    with pytest.raises(ValueError, match=r"two panels would be titled \['SA-PPO\(kappa=1\)'\]"):
        plot_agent_returns.panel_returns(
            [str(tmp_path)], ["sa_ppo_k1"], [(str(tmp_path), "sa_ppo_k1", "SA-PPO(kappa=1)")]
        )
    with pytest.raises(ValueError, match="no run of method 'ppo'"):  # a panel's own sweep
        plot_agent_returns.panel_returns([], [], [(str(tmp_path), "ppo", "p")])


class FigureKept:
    """Stands in for ``save_figure``: keeps the figure to look at instead of writing it."""

    def __init__(self) -> None:
        self.figure = None

    def __call__(self, fig, out: Path, stem: str) -> Path:
        self.figure = fig
        return out / f"{stem}.png"


@pytest.fixture
def kept():
    """A :class:`FigureKept`; its figure is closed after the test."""
    import matplotlib.pyplot as plt

    kept = FigureKept()
    yield kept
    if kept.figure is not None:
        plt.close(kept.figure)


def lines_of(ax) -> list[tuple[str, list[float]]]:
    """Each line of ``ax`` as its label and x data (vertical marks included)."""
    return [(line.get_label(), list(line.get_xdata())) for line in ax.get_lines()]


def test_the_agent_returns_plot_has_a_panel_per_entry_and_a_line_per_agent(
    tmp_path: Path, monkeypatch, kept: FigureKept
):
    monkeypatch.setattr(plot_agent_returns, "save_figure", kept)
    returns = {
        "PPO": {0: log_of([100, 200], [0.1, 0.2])[[STEP, RETURN]]},
        "authors' term": {
            2: log_of([100, 200, 300], [0.1, 0.2, 0.3])[[STEP, RETURN]],
            0: log_of([100, 300], [0.5, 0.6])[[STEP, RETURN]],
        },
    }

    path = plot_agent_returns.plot(returns, tmp_path, "t", from_step=200, marks=[(250, "m")])

    assert path == tmp_path / "agent_returns.png"
    assert kept.figure.get_suptitle() == "t"  # the figure's title, not the last panel's
    first, second = kept.figure.axes
    assert first.get_title() == "PPO" and second.get_title() == "authors' term"
    assert lines_of(first)[0] == ("s0", [200])
    # one line per seed in seed order, only the steps from from_step on, then the mark
    assert lines_of(second)[:2] == [("s0", [300]), ("s2", [200, 300])]
    assert lines_of(second)[2][0] == "m" and lines_of(second)[2][1][0] == 250


# ----------------------------------------------------------------------------------------------
# plot_over_training.py
# ----------------------------------------------------------------------------------------------
def summary_frame(conditions: list[str], steps: list[int], median: float) -> pd.DataFrame:
    rows = [
        {"num_timesteps": s, "condition": c, "median": median, "median_low": 0, "median_high": 1}
        for s in steps
        for c in conditions
    ]
    return pd.DataFrame(rows)


def test_summaries_are_read_per_method_folder_and_bad_folders_refused(tmp_path: Path):
    good = tmp_path / "ppo"
    good.mkdir()
    summary_frame(["clean"], [10, 20], 0.5).to_csv(good / "summary.csv", index=False)
    assert list(plot_over_training.read_summaries([good])) == ["ppo"]

    empty = tmp_path / "lr_ppo_ku"
    empty.mkdir()
    with pytest.raises(ValueError, match="holds no summary.csv"):
        plot_over_training.read_summaries([good, empty])
    summary_frame(["clean"], [10], 0.5).drop(columns="median_high").to_csv(
        empty / "summary.csv", index=False
    )
    with pytest.raises(ValueError, match=r"lacks the columns \['median_high'\]"):
        plot_over_training.read_summaries([empty])
    twin = tmp_path / "elsewhere" / "ppo"
    twin.mkdir(parents=True)
    (twin / "summary.csv").write_text((good / "summary.csv").read_text())
    with pytest.raises(ValueError, match="two folders are named 'ppo'"):
        plot_over_training.read_summaries([good, twin])


def test_the_over_training_plot_has_a_panel_per_condition_and_a_line_per_method(
    tmp_path: Path, monkeypatch, kept: FigureKept
):
    monkeypatch.setattr(plot_over_training, "save_figure", kept)
    conditions = ["clean", "T1", "T2", "T_adv_0.5"]
    summaries = {
        "ppo": summary_frame(conditions, [20, 10], 0.9),
        # a method scored under fewer conditions has no line in the others' panels
        "lr_ppo_ku": summary_frame(["clean"], [10], 0.4),
    }

    plot_over_training.plot(summaries, "t", tmp_path, marks=[(15, "warm-up ends")])

    axes = kept.figure.axes
    assert len(axes) == 6  # a 2 x 3 grid for four conditions
    assert [ax.get_visible() for ax in axes] == [True] * 4 + [False] * 2
    assert [ax.get_title() for ax in axes[:4]] == ["∅", "T1", "T2", "T_adv^0.5"]
    assert [label for label, _ in lines_of(axes[0])] == ["PPO", "LR-PPO(K_T^u)", "warm-up ends"]
    assert lines_of(axes[0])[0][1] == [10, 20]  # sorted by step
    assert [label for label, _ in lines_of(axes[3])] == ["PPO", "warm-up ends"]


def test_a_line_is_named_by_its_label_else_by_the_method_its_folder_is_named_after(
    tmp_path: Path, monkeypatch, kept: FigureKept
):
    monkeypatch.setattr(plot_over_training, "save_figure", kept)
    summaries = {
        name: summary_frame(["clean"], [10], 0.5)
        for name in ("ppo", "sa_ppo_k1", "sa_ppo_k1_authors")
    }
    labels = plot_over_training.labels_of([["sa_ppo_k1_authors", "SA-PPO (authors' term)"]])

    plot_over_training.plot(summaries, "t", tmp_path, labels=labels)

    names = [label for label, _ in lines_of(kept.figure.axes[0])]
    assert names == ["PPO", "SA-PPO(kappa=1)", "SA-PPO (authors' term)"]


def test_labels_refuse_an_unknown_folder_a_folder_named_twice_and_a_shared_name():
    summaries = {name: summary_frame(["clean"], [10], 0.5) for name in ("ppo", "sa_ppo_k1")}
    with pytest.raises(ValueError, match=r"--label names \['ppo_x'\], not among the folders"):
        plot_over_training.line_labels(summaries, {"ppo_x": "PPO"})
    with pytest.raises(ValueError, match="names the folder 'ppo' twice"):
        plot_over_training.labels_of([["ppo", "a"], ["ppo", "b"]])
    with pytest.raises(ValueError, match=r"two lines would be named \['PPO'\]"):
        plot_over_training.line_labels(summaries, {"sa_ppo_k1": "PPO"})


def test_repeated_names_are_those_occurring_more_than_once_each_named_once_and_sorted():
    assert plot_over_training.repeated_names(["b", "a", "c", "b", "a", "b"]) == ["a", "b"]
    assert plot_over_training.repeated_names(["PPO", "LR-PPO"]) == []
    assert plot_over_training.repeated_names([]) == []


def test_marks_are_read_as_step_and_label_pairs():
    import argparse

    parser = argparse.ArgumentParser()
    plot_over_training.add_mark_argument(parser)
    args = parser.parse_args(["--mark", "2000896", "term starts", "--mark", "10", "x"])
    assert plot_over_training.marks_of(args) == [(2000896, "term starts"), (10, "x")]
    assert plot_over_training.marks_of(parser.parse_args([])) == []


# ----------------------------------------------------------------------------------------------
# robustness_over_training.py
# ----------------------------------------------------------------------------------------------
def test_a_finished_runs_scores_are_its_mean_return_per_condition(tmp_path: Path):
    runs = [
        RunDir(finished_run(tmp_path, "ppo", 0, returns={"clean": [1.0, 0.0], "T1": [0.5, 0.5]})),
        RunDir(finished_run(tmp_path, "ppo", 1, returns={"clean": [0.25, 0.75], "T1": [0.0, 0.1]})),
    ]
    rows = pd.DataFrame(rot.scores_at("abc", runs))
    assert rows.to_dict("records") == [
        {"commit": "abc", "updates_done": None, "num_timesteps": 4096, "seed": 0}
        | {"condition": "clean", "score": 0.5},
        {"commit": "abc", "updates_done": None, "num_timesteps": 4096, "seed": 0}
        | {"condition": "T1", "score": 0.5},
        {"commit": "abc", "updates_done": None, "num_timesteps": 4097, "seed": 1}
        | {"condition": "clean", "score": 0.5},
        {"commit": "abc", "updates_done": None, "num_timesteps": 4097, "seed": 1}
        | {"condition": "T1", "score": pytest.approx(0.05)},
    ]


def test_scores_refuse_a_cell_part_finished(tmp_path: Path):
    done = RunDir(finished_run(tmp_path, "ppo", 0, returns={"clean": [1.0]}))
    other = RunDir(finished_run(tmp_path, "ppo", 1, returns={"clean": [1.0]}))
    (other.path / "evaluation.json").unlink()
    with pytest.raises(ValueError, match="some of the runs are finished and others are not"):
        rot.scores_at("abc", [done, other])


def test_the_summary_is_the_agents_median_per_step_in_the_conditions_order():
    scores = pd.DataFrame(
        [
            {"commit": c, "num_timesteps": n, "seed": s, "condition": cond, "score": v}
            for c, n, values in (("b", 200, (0.1, 0.5, 0.9)), ("a", 100, (0.0, 0.2, 0.3)))
            for cond, shift in (("clean", 0.0), ("T1", -0.1))
            for s, v in enumerate(np.add(values, shift))
        ]
    )
    summary = rot.summary_of(scores, ENV, "ppo")
    assert list(summary.columns[:2]) == ["num_timesteps", "commit"]
    assert summary[["num_timesteps", "commit", "condition"]].values.tolist() == [
        [100, "a", "clean"],
        [100, "a", "T1"],
        [200, "b", "clean"],
        [200, "b", "T1"],
    ]
    np.testing.assert_allclose(summary["median"], [0.2, 0.1, 0.5, 0.4])
    assert (summary["n_agents"] == 3).all()
    assert (summary["median_low"] <= summary["median"]).all()
    assert (summary["median"] <= summary["median_high"]).all()


def git(repo: Path, *args: str) -> str:
    done = subprocess.run(["git", *args], cwd=repo, check=True, capture_output=True, text=True)
    return done.stdout.strip()


def test_the_runs_at_a_commit_are_the_methods_run_files_as_committed(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    folder = repo / "results" / "table"
    for method, seed in (("ppo", 10), ("ppo", 2), ("lr_ppo_ku", 0)):
        path = finished_run(folder, method, seed, returns={"clean": [float(seed)]})
        (path / "model.zip").write_bytes(b"not taken")
    git(repo, "init", "-q")
    git(repo, "add", ".")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "runs")
    commit = git(repo, "rev-parse", "HEAD")
    # the committed state is read, not the working tree
    atomic_write_yaml(folder / run_name("ppo", ENV, 2) / "config.yaml", {"changed": True})
    monkeypatch.chdir(repo)

    runs = rot.runs_at(commit, "results/table", "ppo", tmp_path / "scratch")

    # in seed order (the names sort s10 before s2), only the method's runs
    assert [run.read_config()["seed"] for run in runs] == [2, 10]
    assert all(run.path.is_relative_to(tmp_path / "scratch") for run in runs)
    # the files scoring needs (RUN_FILES), not the model or the markers
    assert sorted(p.name for p in runs[0].path.iterdir()) == [
        "config.yaml",
        "evaluation.json",
        "training_state.json",
    ]
    assert rot.env_of(commit, "results/table", "ppo") == ENV
    with pytest.raises(ValueError, match="holds no run of 'sa_ppo_k1'"):
        rot.runs_at(commit, "results/table", "sa_ppo_k1", tmp_path / "scratch")


def test_scores_by_checkpoint_are_agents_by_updates_in_step_order_with_the_median():
    rows = [
        # updates 900 and 1000 head their columns; a finished run has no update: its step does
        (None, 6_000_000, seed, condition, score)
        for seed, score in ((0, 0.9), (1, 0.5), (2, 0.1))
        for condition in ("clean", "T1")
    ]
    rows += [(1000, 2_048_000, seed, "clean", 0.2 * seed) for seed in (2, 0, 1)]
    rows += [(900, 1_843_200, seed, "clean", 0.95) for seed in (0, 1, 2)]
    scores = pd.DataFrame(rows, columns=rot.SCORE_COLUMNS[1:]).astype({"updates_done": "Int64"})
    scores.insert(0, "commit", scores["updates_done"].astype("string").fillna("done"))

    table = scores_by_checkpoint.scores_by_checkpoint(scores, "clean")

    # 900 before 1000 by step, though "1000" sorts first as text
    assert list(table.columns) == ["900", "1000", "step 6000000"]
    assert list(table.index) == ["s0", "s1", "s2", "median"]
    np.testing.assert_allclose(table["1000"], [0.0, 0.2, 0.4, 0.2])
    np.testing.assert_allclose(table.loc["median"], [0.95, 0.2, 0.5])
    assert scores_by_checkpoint.markdown(table.iloc[[0, -1]], "agent").splitlines() == [
        "| agent | 900 | 1000 | step 6000000 |",
        "|---|---|---|---|",
        "| s0 | 0.95 | 0.00 | 0.90 |",
        "| median | 0.95 | 0.20 | 0.50 |",
    ]
    with pytest.raises(ValueError, match=r"no scores under 'T2'; there are \['clean', 'T1'\]"):
        scores_by_checkpoint.scores_by_checkpoint(scores, "T2")
    # the same checkpoint at two commits (a watcher's commit and a stop's) would be two columns
    again = scores[scores["updates_done"] == 900].assign(commit="other")
    with pytest.raises(ValueError, match="checkpoint 900 was scored at more than one commit"):
        scores_by_checkpoint.scores_by_checkpoint(pd.concat([scores, again]), "clean")


def test_medians_by_checkpoint_are_a_row_per_checkpoint_in_step_order_headed_by_its_update():
    summary_columns = ["num_timesteps", "commit", "condition", "median", "median_low"]
    summary = pd.DataFrame(
        [
            # the finished runs first and the smaller step last: rows come out in step order
            (6_000_640, "done", "clean", 0.63, 0.4, 0.78),
            (6_000_640, "done", "T_adv_2", 0.0, 0.0, 0.014),
            (573_440, "c280", "clean", 0.893, 0.551, 0.95),
            (573_440, "c280", "T_adv_2", 0.04, 0.025, 0.0801),
        ],
        columns=[*summary_columns, "median_high"],
    )
    scores = pd.DataFrame(
        {"commit": ["c280", "done"], "updates_done": pd.array([280, None], dtype="Int64")}
    )

    table = scores_by_checkpoint.medians_by_checkpoint(summary, scores)

    assert scores_by_checkpoint.markdown(table, "steps (update)").splitlines() == [
        "| steps (update) | ∅ | T_adv^2 |",
        "|---|---|---|",
        "| 573k (280) | 0.89 [0.55, 0.95] | 0.04 [0.03, 0.08] |",
        "| 6.00M (end) | 0.63 [0.40, 0.78] | 0.00 [0.00, 0.01] |",
    ]
    assert [scores_by_checkpoint.steps_label(n) for n in (999_499, 1_000_000, 2_109_440)] == [
        "999k",
        "1.00M",
        "2.11M",
    ]
    with pytest.raises(ValueError, match=r"names commits that scores.csv lacks: \['c280'\]"):
        scores_by_checkpoint.medians_by_checkpoint(summary, scores.iloc[1:])
    # the same checkpoint at two commits would be one row written twice
    again = summary[summary["commit"] == "c280"].assign(commit="c280b")
    both = pd.concat([scores, scores.iloc[:1].assign(commit="c280b")])
    with pytest.raises(ValueError, match=r"573k \(280\) was scored at more than one commit"):
        scores_by_checkpoint.medians_by_checkpoint(pd.concat([summary, again]), both)


# ----------------------------------------------------------------------------------------------
# episode_outcomes.py, learning_onsets.py, lambda_summary.py, run_times.py
# ----------------------------------------------------------------------------------------------
def test_episodes_end_at_the_goal_by_timeout_or_early():
    limit = episode_outcomes.max_steps(ENV)
    assert limit == 4 * 6**2  # MiniGrid's 4 x size^2
    episodes = pd.DataFrame(
        {
            "env_id": ENV,
            "method": "ppo",
            "condition": ["clean"] * 4 + ["T1"],
            # a goal on the last step is a goal; no reward at the limit is a timeout
            "return": [0.9, 0.05, 0.0, 0.0, 0.0],
            "length": [10, limit, limit, 3, limit],
        }
    )
    shares = episode_outcomes.outcomes(episodes)
    assert shares.loc[(ENV, "ppo", "clean")].to_dict() == {
        "goal": 0.5,
        "timeout": 0.25,
        "early_end": 0.25,
        "episodes": 4,
    }
    assert shares.loc[(ENV, "ppo", "T1"), "timeout"] == 1.0


def test_an_agents_onset_is_its_first_step_above_the_threshold_with_peak_and_final():
    curves = pd.DataFrame(
        {
            "env_id": ENV,
            "method": "ppo",
            "seed": [0, 0, 0, 0, 1, 1],
            "timesteps": [400, 100, 200, 300, 100, 200],  # out of order: sorted by step
            "return": [0.2, 0.1, 0.6, 0.9, 0.3, 0.4],
        }
    )
    table = learning_onsets.onsets(curves, above=0.5)
    assert table.loc[(ENV, "ppo", 0)].to_dict() == {
        "first step above 0.5": 200,
        "peak training return": 0.9,
        "peak step": 300,
        "final training return": 0.2,
    }
    assert np.isnan(table.loc[(ENV, "ppo", 1), "first step above 0.5"])  # never above
    assert table.loc[(ENV, "ppo", 1), "final training return"] == 0.4


def test_lambda_summary_is_the_median_of_each_agents_largest_and_last_lambda(
    tmp_path: Path, monkeypatch, capsys
):
    for seed, lam in enumerate(([0.0, 2.0, 1.0], [0.0, 4.0, 3.0], [1.0, 6.0, 0.5])):
        run = tmp_path / run_name("lr_ppo_ku", ENV, seed)
        run.mkdir()
        pd.DataFrame({"train/lambda": lam}).to_csv(run / PROGRESS_FILE, index=False)
    plain = tmp_path / run_name("ppo", ENV, 0)
    plain.mkdir()
    pd.DataFrame({"train/loss": [1.0]}).to_csv(plain / PROGRESS_FILE, index=False)
    monkeypatch.setattr("sys.argv", ["lambda_summary.py", str(tmp_path)])

    assert lambda_summary.main() == 0

    # largest 2, 4, 6 (median 4); last 1, 3, 0.5 (median 1); ppo logs no lambda: not listed
    assert capsys.readouterr().out == (
        f"{tmp_path} lr_ppo_ku: 3 agents, median largest lambda 4, median last 1\n"
    )


def test_a_runs_machines_are_named_piece_by_piece_from_its_trained_marker():
    cpu = {"cpu": "EPYC"}
    pieces = [{"from_step": 0, "machine": cpu}, {"from_step": 2048, "machine": {"cpu": "Xeon"}}]
    assert run_times.machines({"trained_on": pieces}) == "EPYC from step 0, Xeon from step 2048"
    # markers written before trained_on was recorded: the last machine, and unknown before it
    assert run_times.machines({"machine": cpu}) == "EPYC from step 0"
    assert run_times.machines({"machine": cpu, "resumed_at": 4096}) == (
        "unknown from step 0, EPYC from step 4096"
    )


def test_a_difference_from_the_paper_is_binned_by_its_size_either_side():
    bins = [paper_differences.size_of(d) for d in (0.0, -0.05, 0.05, 0.07, -0.1, 0.1001, -0.5)]
    assert bins == ["<= 0.05", "<= 0.05", "<= 0.05", "0.05-0.1", "0.05-0.1", "> 0.1", "> 0.1"]


# ----------------------------------------------------------------------------------------------
# agent_scores.py, compare_weights.py, action_probabilities.py
# ----------------------------------------------------------------------------------------------
def test_agent_scores_are_each_agents_mean_return_per_condition(tmp_path: Path):
    finished_run(tmp_path, "ppo", 0, returns={"clean": [1.0, 0.0], "T1": [0.5, 0.25]})
    finished_run(tmp_path, "ppo", 1, returns={"clean": [0.75, 0.75], "T1": [0.0, 0.5]})
    finished_run(tmp_path, "lr_ppo_ku", 0, returns={"clean": [0.25, 0.5], "T1": [1.0, 1.0]})

    scores = agent_scores.agent_scores([str(tmp_path)])

    assert scores.loc[(ENV, "ppo", 0)].to_dict() == {"T1": 0.375, "clean": 0.5}
    assert scores.loc[(ENV, "ppo", 1)].to_dict() == {"T1": 0.25, "clean": 0.75}
    assert scores.loc[(ENV, "lr_ppo_ku", 0)].to_dict() == {"T1": 1.0, "clean": 0.375}
    assert len(scores) == 3


def policy_run(sweep: Path, seed: int, action_probabilities: list[float]) -> Path:
    """A finished PPO run whose policy picks each action with ``action_probabilities`` in every
    state (its action head's weights zeroed, its biases their logarithms), saved by SB3."""
    path = finished_run(sweep, "ppo", seed)
    env = make_vec_env(ENV, n_envs=1, seed=seed)
    model = build_model(as_run_config(RunDir(path).read_config()), env)  # the run's own config
    env.close()
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(torch.tensor(action_probabilities).log())
    model.save(path / "model.zip")
    return path


def test_weights_are_equal_to_the_bit_or_not(tmp_path: Path):
    a = policy_run(tmp_path / "a", 0, [1 / 7] * 7)
    b = policy_run(tmp_path / "b", 0, [1 / 7] * 7)
    other_seed = policy_run(tmp_path / "c", 1, [1 / 7] * 7)
    tensors = compare_weights.policy_tensors(a)

    assert compare_weights.equal_to_the_bit(tensors, compare_weights.policy_tensors(b))
    assert not compare_weights.equal_to_the_bit(tensors, compare_weights.policy_tensors(other_seed))
    # one value one float32 step away
    nudged = {k: v.clone() for k, v in tensors.items()}
    bias = nudged["action_net.bias"]
    bias[0] = torch.nextafter(bias[0], torch.tensor(1.0))
    assert not compare_weights.equal_to_the_bit(tensors, nudged)
    # the same values in another dtype, or a tensor missing, are not the same policy
    assert not compare_weights.equal_to_the_bit(
        tensors, {k: v.double() if k == "action_net.bias" else v for k, v in tensors.items()}
    )
    assert not compare_weights.equal_to_the_bit(
        tensors, {k: v for k, v in tensors.items() if k != "action_net.bias"}
    )


def test_the_mean_action_probabilities_are_the_policys_over_its_own_rollout(tmp_path: Path):
    probabilities = [0.4, 0.3, 0.1, 0.1, 0.05, 0.03, 0.02]  # MiniGrid's seven actions
    run = RunDir(policy_run(tmp_path, 0, probabilities))

    got = action_probabilities.mean_action_probabilities(run, steps=5)

    np.testing.assert_allclose(got, probabilities, rtol=1e-6)
