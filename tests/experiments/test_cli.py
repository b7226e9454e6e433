"""The experiment subcommands: thin wrappers, configuration errors as one line with exit code 2."""

from __future__ import annotations

import shutil
from pathlib import Path

from lrpg.cli import main
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.runner import run_name
from run_fixtures import write_finished_run


def test_subcommands_are_registered(capsys):
    for command in ("train", "sweep", "evaluate", "report"):
        try:
            main([command, "--help"])
        except SystemExit as exit_:
            assert exit_.code == 0
        assert "usage: lrpg " + command in capsys.readouterr().out


def test_bad_config_is_one_error_line_and_nothing_is_written(tmp_path: Path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", "--out", str(out), "--methods", "ppo,lr_ppo_kx", "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: method 'lr_ppo_kx' is unknown; expected one of [")
    assert not out.exists()
    # one run of "sa_ppo" (a sweep's every-kappa name) is told which name it needs
    code = main(
        [
            "train",
            "--method",
            "sa_ppo",
            "--env",
            "MiniGrid-LavaGapS6-v0",
            "--run-dir",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 2 and "one run needs one kappa: sa_ppo_k<kappa>" in capsys.readouterr().err
    assert not out.exists()
    code = main(["sweep", "--out", str(out), "--set", "gamma=fast", "--no-progress"])
    assert code == 2 and "'gamma' must be int or float, got 'fast'" in capsys.readouterr().err
    assert not out.exists()


def test_evaluate_refuses_an_untrained_run(tmp_path: Path, capsys):
    assert main(["evaluate", str(tmp_path)]) == 2
    assert "holds no trained model (state: new)" in capsys.readouterr().err


def test_sweep_refuses_a_non_empty_foreign_directory(tmp_path: Path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["sweep", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "is not empty and holds no sweep.yaml" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_report_names_the_runs_it_leaves_out(tmp_path: Path, capsys):
    env = "MiniGrid-LavaGapS6-v0"
    for seed, done in ((0, True), (1, True), (2, False)):
        config = resolve_run_config("ppo", env, seed, "quick", ["protocol.conditions=[clean]"])
        write_finished_run(tmp_path, run_name("ppo", env, seed), config, {"clean": [1.0]}, done)
    out = ["--out", str(tmp_path / "report"), "--reps", "10", "--no-plots"]
    assert main(["report", str(tmp_path), *out]) == 0
    captured = capsys.readouterr()
    assert "(2 complete runs)" in captured.out
    assert captured.err.strip() == (
        "note: 1 run(s) without a DONE marker (in training or not yet evaluated) are not in "
        f"this report: {run_name('ppo', env, 2)}"
    )
    # once every run is complete there is no note (the report/ folder is not a run)
    shutil.rmtree(tmp_path / run_name("ppo", env, 2))
    assert main(["report", str(tmp_path), *out]) == 0
    assert capsys.readouterr().err == ""
