"""Robustness curves during training (issue 13, point 5): evaluated clean and under the
kernels while the agent trains, without changing its training, and drawn by the report."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import torch

from lrpg.experiments.artifacts import read_weights
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.curves import agents_band, method_label
from lrpg.experiments.report import build_report
from lrpg.experiments.runner import SweepSpec, run_sweep
from lrpg.experiments.train import execute_run

TINY = [
    "n_timesteps=512",
    "n_envs=2",
    "ppo:n_steps=64",
    "protocol.n_episodes=2",
    "protocol.n_envs=2",
    "protocol.conditions=[clean,T1]",
    "protocol.curve_fraction=0.25",
    "protocol.curve_episodes=2",
]


def test_curves_are_written_and_leave_training_unchanged(tmp_path: Path):
    env = "MiniGrid-LavaGapS6-v0"
    with_curves = resolve_run_config("lr_ppo_ku", env, 0, "quick", TINY)
    without = resolve_run_config("lr_ppo_ku", env, 0, "quick", [*TINY, "protocol.curve_fraction=0"])
    execute_run(with_curves, tmp_path / "with")
    execute_run(without, tmp_path / "without")
    a, b = (
        read_weights(tmp_path / "with" / "model.zip"),
        read_weights(tmp_path / "without" / "model.zip"),
    )
    assert all(torch.equal(a["policy"][k], b["policy"][k]) for k in a["policy"])
    assert not (tmp_path / "without" / "curves.csv").exists()
    curves = pd.read_csv(tmp_path / "with" / "curves.csv")
    assert list(curves.columns) == ["timesteps", "condition", "mean", "std", "episodes"]
    assert sorted(set(curves["timesteps"])) == [128, 256, 384, 512]  # each quarter, and the end
    assert set(curves["condition"]) == {"clean", "T1", "T2"} and set(curves["episodes"]) == {2}


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("curve_fraction", "1.5", r"protocol.curve_fraction must be a number in \[0, 1\]"),
        ("curve_episodes", "0", r"protocol.curve_episodes must be an integer in \[1, 1000\]"),
        ("curve_conditions", "[clean,T9]", "T9"),
    ],
)
def test_curve_settings_are_validated(key, value, message):
    with pytest.raises(ValueError, match=message):
        resolve_run_config("ppo", "MiniGrid-LavaGapS6-v0", 0, "quick", [f"protocol.{key}={value}"])


def test_the_report_draws_the_curves_with_the_agents_range(tmp_path: Path):
    spec = SweepSpec(
        preset="quick",
        methods=["ppo"],
        envs=["MiniGrid-LavaGapS6-v0"],
        seeds=[0, 1],
        overrides=TINY,
    )
    run_sweep(tmp_path / "sweep", spec, workers=1, progress=False)
    report = build_report([tmp_path / "sweep"], out=tmp_path / "report", reps=50)
    assert str(tmp_path / "report" / "curves_LavaGap.png") in report["files"]
    median, low, high = agents_band(torch.tensor([[0.0, 1.0], [1.0, 0.5]]).numpy())
    assert (
        median.tolist() == [0.5, 0.75]
        and low.tolist() == [0.0, 0.5]
        and high.tolist() == [1.0, 1.0]
    )
    assert method_label("lr_ppo_ku") == "LR-PPO(K_T^u)"
    assert method_label("lr_ppo_ku-tol0.05").endswith("tol 0.05")
