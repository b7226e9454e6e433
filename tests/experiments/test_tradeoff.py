"""The tolerance axis of ``lrpg sweep`` and the report's utility-robustness trade-off.

The report's numbers are checked against a hand computation on a synthetic sweep directory
(evaluation JSON written by hand, as in test_report.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lrpg.experiments.cli import register
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.report import (
    build_report,
    find_runs,
    load_episodes,
    render_tradeoff,
    summarize,
    tradeoff_table,
)
from lrpg.experiments.runner import SweepSpec, plan_runs, prepare_sweep_dir, run_name
from lrpg.experiments.tolerances import (
    parse_tolerances,
    run_tolerance,
    run_variants,
    validate_tolerances,
    variant_name,
    with_tolerance,
)
from run_fixtures import write_finished_run

TOY = "lrpg/SignMatch-v0"
CONDITIONS = ["protocol.conditions=[clean,T1,T2]"]


# ----------------------------------------------------------------------------------------------
# the sweep axis
# ----------------------------------------------------------------------------------------------
def test_variants_and_names():
    assert run_variants("ppo", [0.05, 0.3]) == [("ppo", None)]
    assert run_variants("sa_ppo_k1", [0.05]) == [("sa_ppo_k1", None)]
    assert run_variants("lr_ppo_ku", []) == [("lr_ppo_ku", None)]
    assert run_variants("lr_a2c_kd", [0.05, 0.3]) == [
        ("lr_a2c_kd-tol0.05", 0.05),
        ("lr_a2c_kd-tol0.3", 0.3),
    ]
    # the shortest text that reads back as the same float: distinct tolerances, distinct names
    assert variant_name("lr_ppo_ku", 0.1234567) != variant_name("lr_ppo_ku", 0.1234568)
    assert variant_name("lr_ppo_ku", 0) == "lr_ppo_ku-tol0.0"
    assert run_name("lr_ppo_ku-tol0.05", TOY, 1) == "lrpg-SignMatch-v0__lr_ppo_ku-tol0.05__s1"
    # the paper's ids keep their names
    assert run_name("ppo", "MiniGrid-LavaGapS6-v0", 0) == "MiniGrid-LavaGapS6-v0__ppo__s0"


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ([0.1, float("nan")], "not a finite number"),
        ([float("inf")], "not a finite number"),
        ([-0.01], "not a finite number >= 0"),
        ([True], "not a finite number"),
        (["0.1"], "not a finite number"),
        ([0.1, 0.10], "more than once"),
        ([1, 1.0], "more than once"),
    ],
)
def test_bad_tolerances_are_refused_naming_the_option(values, message):
    with pytest.raises(ValueError, match="--tolerances") as error:
        validate_tolerances(values)
    assert message in str(error.value)


def test_parse_tolerances():
    assert parse_tolerances("0.01, 0.05,0.3") == [0.01, 0.05, 0.3]
    assert parse_tolerances("0,1e-3") == [0.0, 0.001]
    for text, message in [("0.1,abc", "'abc' is not a number"), (",", "names no tolerance")]:
        with pytest.raises(ValueError, match=message):
            parse_tolerances(text)
    with pytest.raises(ValueError, match="more than once"):
        parse_tolerances("0.1,0.1")


def test_plan_runs_one_run_per_tolerance_for_lexicographic_methods():
    spec = SweepSpec(preset="tradeoff-toy", seeds=[0], tolerances=[0.3, 0.02]).resolved()
    planned = dict(plan_runs(spec))
    assert list(planned) == [
        "lrpg-SignMatch-v0__ppo__s0",
        "lrpg-SignMatch-v0__lr_ppo_ku-tol0.3__s0",
        "lrpg-SignMatch-v0__lr_ppo_ku-tol0.02__s0",
    ]
    lr = planned["lrpg-SignMatch-v0__lr_ppo_ku-tol0.02__s0"]
    # the preset's options are kept, the tolerance is added and recorded
    assert lr.method_options["lexicographic"] == {"beta1": 0.05, "beta2": 1.0, "tolerance": 0.02}
    assert run_tolerance(lr) == 0.02
    assert run_tolerance(planned["lrpg-SignMatch-v0__ppo__s0"]) is None
    assert lr.noise.as_dict() == {"uniform_bound": 3.0, "gaussian_std": 1.5}
    assert lr.protocol.conditions == ["clean", "T1", "T2"]
    assert spec.as_dict()["tolerances"] == [0.3, 0.02]


def test_without_the_axis_nothing_changes():
    spec = SweepSpec(preset="tradeoff-toy", seeds=[0]).resolved()
    assert "tolerances" not in spec.as_dict()  # an old sweep.yaml still matches
    names = [name for name, _ in plan_runs(spec)]
    assert names == ["lrpg-SignMatch-v0__ppo__s0", "lrpg-SignMatch-v0__lr_ppo_ku__s0"]


def test_the_axis_is_recorded_and_a_changed_axis_refused(tmp_path: Path):
    spec = SweepSpec(preset="tradeoff-toy", seeds=[0], tolerances=[0.1])
    prepare_sweep_dir(tmp_path / "s", spec)
    from lrpg.experiments.rundir import read_yaml

    assert read_yaml(tmp_path / "s" / "sweep.yaml")["tolerances"] == [0.1]
    prepare_sweep_dir(tmp_path / "s", spec)  # the same sweep resumes
    with pytest.raises(ValueError, match="tolerances"):
        prepare_sweep_dir(tmp_path / "s", SweepSpec(preset="tradeoff-toy", seeds=[0]))


def test_tolerance_override_beside_the_axis_is_refused():
    spec = SweepSpec(
        preset="tradeoff-toy",
        tolerances=[0.1],
        overrides=["method_options.lexicographic.tolerance=0.2"],
    )
    with pytest.raises(ValueError, match="--tolerances and --set"):
        spec.resolved()


def test_cli_sweep_takes_tolerances(monkeypatch, capsys):
    import argparse

    import lrpg.experiments.runner as runner

    seen = {}

    def fake_run_sweep(out, spec, **kwargs):
        seen["spec"] = spec
        return []

    monkeypatch.setattr(runner, "run_sweep", fake_run_sweep)
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(
        ["sweep", "--out", "x", "--preset", "tradeoff-toy", "--tolerances", "0.02,0.1"]
    )
    assert args.func(args) == 0
    assert seen["spec"].tolerances == [0.02, 0.1]
    args = parser.parse_args(["sweep", "--out", "x", "--tolerances", "0.1,-1"])
    assert args.func(args) == 2
    assert "--tolerances" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------
# the report
# ----------------------------------------------------------------------------------------------
def fake_run(
    sweep: Path, method: str, seed: int, returns: dict[str, list[float]], tolerance=None
) -> Path:
    """A finished run's directory with hand-chosen episode returns."""
    config = resolve_run_config(method, TOY, seed, "tradeoff-toy", CONDITIONS)
    if tolerance is not None:
        config = with_tolerance(config, tolerance)
    name = run_name(variant_name(method, tolerance), TOY, seed)
    return write_finished_run(sweep, name, config, returns)


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    # agent means (clean, T1, T2) and rho = clean - condition, per agent:
    # ppo s0: 10, 6, 8 (rho 4, 2); s1: 8, 4, 6 (rho 4, 2)
    fake_run(tmp_path, "ppo", 0, {"clean": [10, 10], "T1": [6, 6], "T2": [8, 8]})
    fake_run(tmp_path, "ppo", 1, {"clean": [8, 8], "T1": [4, 4], "T2": [6, 6]})
    # tol 0.05, s0: 9, 7, 8 (rho 2, 1); s1: 9, 7, 8 (rho 2, 1)
    for seed in (0, 1):
        fake_run(
            tmp_path,
            "lr_ppo_ku",
            seed,
            {"clean": [9, 9], "T1": [7, 7], "T2": [8, 8]},
            tolerance=0.05,
        )
    # tol 0.3, s0: 7, 6.5, 7 (rho 0.5, 0); s1: 6, 6, 6 (rho 0, 0)
    fake_run(tmp_path, "lr_ppo_ku", 0, {"clean": [7, 7], "T1": [6, 7], "T2": [7, 7]}, tolerance=0.3)
    fake_run(tmp_path, "lr_ppo_ku", 1, {"clean": [6, 6], "T1": [6, 6], "T2": [6, 6]}, tolerance=0.3)
    return tmp_path


def test_runs_of_different_tolerances_are_not_pooled(sweep: Path):
    episodes = load_episodes(find_runs([sweep]))
    assert sorted(episodes["method"].unique()) == [
        "lr_ppo_ku-tol0.05",
        "lr_ppo_ku-tol0.3",
        "ppo",
    ]
    assert set(episodes.loc[episodes["method"] == "ppo", "tolerance"].isna()) == {True}
    summary = summarize(episodes, reps=200, seed=0)
    clean = summary[summary["condition"] == "clean"].set_index("method")
    assert clean.loc["lr_ppo_ku-tol0.3", "tolerance"] == 0.3
    assert clean.loc["lr_ppo_ku-tol0.3", "n_agents"] == 2


def test_tradeoff_table_equals_hand_computation(sweep: Path):
    summary = summarize(load_episodes(find_runs([sweep])), reps=200, seed=0)
    table = tradeoff_table(summary)
    assert list(table["method"]) == ["ppo", "lr_ppo_ku-tol0.05", "lr_ppo_ku-tol0.3"]
    assert list(table["role"]) == ["vanilla", "lexicographic", "lexicographic"]
    assert table["tolerance"].iloc[0] != table["tolerance"].iloc[0]  # NaN for vanilla
    assert list(table["tolerance"].iloc[1:]) == [0.05, 0.3]
    assert list(table["n_agents"]) == [2, 2, 2]
    assert list(table["median"]) == [9.0, 9.0, 6.5]  # medians of (10, 8), (9, 9), (7, 6)
    assert list(table["std"]) == [1.0, 0.0, 0.5]  # ddof=0
    assert list(table["iqm"]) == [9.0, 9.0, 6.5]  # two agents: the IQM is their mean
    assert list(table["rho_T1"]) == [4.0, 2.0, 0.25]  # means of (4, 4), (2, 2), (0.5, 0)
    assert list(table["rho_T2"]) == [2.0, 1.0, 0.0]
    # equal regrets across agents: the bootstrap interval is the point
    assert list(table["rho_T1_low"])[:2] == [4.0, 2.0]
    assert list(table["rho_T1_high"])[:2] == [4.0, 2.0]
    assert list(table["iqm_low"])[1] == 9.0 and list(table["iqm_high"])[1] == 9.0
    # the other intervals are summarize's, within the agents' range
    assert 0.0 <= table["rho_T1_low"].iloc[2] <= 0.25 <= table["rho_T1_high"].iloc[2] <= 0.5
    row = summary[(summary["method"] == "lr_ppo_ku-tol0.3") & (summary["condition"] == "T1")]
    assert table["rho_T1_low"].iloc[2] == row["regret_low"].iloc[0]
    assert table["rho_T1_high"].iloc[2] == row["regret_high"].iloc[0]


def test_tradeoff_markdown_and_csv(sweep: Path, tmp_path: Path):
    report = build_report([sweep], out=tmp_path / "report", reps=200, plots=True)
    md = (tmp_path / "report" / "tradeoff.md").read_text().splitlines()
    assert md[2] == "*SignMatch*"
    assert md[4] == (
        "| method | tolerance | n | clean return (median ± std) | clean IQM [95% CI] |"
        " rho T1 [95% CI] | rho T2 [95% CI] |"
    )
    assert md[6].startswith("| PPO | – | 2 | 9.000 ± 1.000 | 9.000 [")
    assert md[6].endswith("| 4.000 [4.000, 4.000] | 2.000 [2.000, 2.000] |")
    assert md[7] == (
        "| LR-PPO(K_T^u) | 0.05 | 2 | 9.000 ± 0.000 | 9.000 [9.000, 9.000] "
        "| 2.000 [2.000, 2.000] | 1.000 [1.000, 1.000] |"
    )
    assert md[8].startswith("| LR-PPO(K_T^u) | 0.3 | 2 | 6.500 ± 0.500 | 6.500 [")
    csv = pd.read_csv(tmp_path / "report" / "tradeoff.csv")
    assert list(csv["method"]) == ["ppo", "lr_ppo_ku-tol0.05", "lr_ppo_ku-tol0.3"]
    assert np.allclose(csv["rho_T1"], [4.0, 2.0, 0.25])
    assert (tmp_path / "report" / "tradeoff_SignMatch.png").stat().st_size > 0
    assert (tmp_path / "report" / "utility_robustness_SignMatch.png").stat().st_size > 0
    assert "The utility-robustness trade-off" in report["markdown"]
    # the paper's table keeps the best variant per entry (no MiniGrid env here: no table1)
    entries = pd.read_csv(tmp_path / "report" / "entries.csv")
    best = entries[entries["column"] == "lr_ppo_ku"].set_index("condition")["method"]
    assert best["clean"] == "lr_ppo_ku-tol0.05"


def test_no_tradeoff_without_two_tolerances(tmp_path: Path):
    fake_run(tmp_path, "ppo", 0, {"clean": [10.0], "T1": [5.0]})
    fake_run(tmp_path, "lr_ppo_ku", 0, {"clean": [9.0], "T1": [8.0]}, tolerance=0.1)
    summary = summarize(load_episodes(find_runs([tmp_path])), reps=100, seed=0)
    assert tradeoff_table(summary).empty
    assert render_tradeoff(tradeoff_table(summary), "md") is None
    build_report([tmp_path], out=tmp_path / "report", reps=100, plots=False)
    assert not (tmp_path / "report" / "tradeoff.md").exists()
    assert math.isnan(summary[summary["method"] == "ppo"]["tolerance"].iloc[0])
