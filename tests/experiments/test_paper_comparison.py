"""The paper's reported scores and the report's comparison with them (paper_comparison.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.paper import (
    CONTINUOUS_ENV_IDS,
    MINIGRID_ENV_IDS,
    TABLE_COLUMNS,
    PaperScore,
    paper_conditions,
    paper_scores,
)
from lrpg.experiments.report import build_report, paper_comparison
from lrpg.experiments.report.statistics import _interval
from lrpg.experiments.runner import run_name
from run_fixtures import write_finished_run

LAVAGAP = "MiniGrid-LavaGapS6-v0"


def test_paper_scores_hold_every_entry_of_the_papers_tables():
    scores = paper_scores()
    # Appendix C.1's extended table: 3 environments x 6 conditions x 8 columns; Table 4: 3 x 3 x 7
    assert len(scores) == 3 * 6 * 8 + 3 * 3 * 7
    for env_id in MINIGRID_ENV_IDS:
        for condition in paper_conditions(env_id):
            for column in TABLE_COLUMNS["ppo"] + TABLE_COLUMNS["a2c"]:
                assert (env_id, condition, column) in scores
    for env_id in CONTINUOUS_ENV_IDS:
        for condition in paper_conditions(env_id):
            for column in TABLE_COLUMNS["ppo"] + TABLE_COLUMNS["sac"]:
                assert (env_id, condition, column) in scores
    # entries read off the paper's LaTeX by hand (Table 1, the extended table, Table 4)
    assert scores[(LAVAGAP, "clean", "ppo")] == PaperScore(0.95, 0.003)
    assert scores[(LAVAGAP, "T_adv_2", "lr_ppo_kg")] == PaperScore(0.21, 0.357)
    assert scores[("MiniGrid-LavaCrossingS9N1-v0", "T_adv_1", "sa_ppo")] == PaperScore(0.87, 0.059)
    assert scores[("MiniGrid-LavaCrossingS9N1-v0", "T_adv_2", "ppo")] == PaperScore(0.0, 0.004)
    dynobs = "MiniGrid-Dynamic-Obstacles-6x6-v0"
    assert scores[(dynobs, "T_adv_2", "lr_a2c_ku")] == PaperScore(-0.21, 0.192)
    assert scores[(dynobs, "T_adv_2", "lr_a2c_kd")] == PaperScore(-0.51, 0.26)
    assert scores[("LunarLanderContinuous", "T1", "sa_ppo")] == PaperScore(164.53, 45.48)
    assert scores[("BipedalWalker-v3", "T2", "lr_sac_kg")] == PaperScore(229.75, 166.87)


def test_median_interval_is_over_agents():
    # rliable's aggregate_median would give the mean over agents here (4.0), not the median
    values = np.array([0.0] * 6 + [10.0] * 4)
    point, low, high = _interval(values, "median", reps=500, seed=0)
    assert point == 0.0
    assert low == 0.0 and 0.0 <= high <= 10.0
    point, low, high = _interval(np.arange(10.0), "median", reps=500, seed=0)
    assert point == 4.5
    assert 0.0 <= low < 4.5 < high <= 9.0


def _entry(env_id: str, condition: str, column: str, median: float, low: float, high: float):
    return {
        "env_id": env_id,
        "condition": condition,
        "column": column,
        "method": column,
        "n_agents": 10,
        "median": median,
        "std": 0.1,
        "median_low": low,
        "median_high": high,
    }


def test_verdict_counts_the_papers_rounding():
    # the paper's LavaGap PPO clean entry is 0.95: any median in [0.945, 0.955]
    entries = pd.DataFrame(
        [
            _entry(LAVAGAP, "clean", "ppo", 0.93, 0.90, 0.946),  # meets 0.945
            _entry(LAVAGAP, "T1", "ppo", 0.60, 0.50, 0.70),  # paper 0.80: above our interval
            _entry(LAVAGAP, "T2", "ppo", 0.97, 0.93, 0.99),  # paper 0.92: below it
            _entry(LAVAGAP, "T_adv_2", "ppo", 0.10, 0.016, 0.20),  # paper 0.01: 0.015 < 0.016
            _entry("lrpg/SignMatch-v0", "clean", "ppo", 1.0, 1.0, 1.0),  # not in the paper
        ]
    )
    table = paper_comparison(entries).set_index("condition")
    assert list(table.index) == ["clean", "T1", "T2", "T_adv_2"]
    assert table["verdict"].to_dict() == {
        "clean": "consistent",
        "T1": "ours lower",
        "T2": "ours higher",
        "T_adv_2": "ours higher",
    }
    assert table.loc["T1", "paper_median"] == 0.80 and table.loc["T1", "paper_std"] == 0.041
    assert table.loc["T1", "difference"] == pytest.approx(-0.20)


def test_report_writes_the_comparison(tmp_path: Path):
    for seed, clean in enumerate([0.9, 0.8, 0.95]):
        config = resolve_run_config("ppo", LAVAGAP, seed, "quick", ["protocol.conditions=[clean]"])
        write_finished_run(
            tmp_path, run_name("ppo", LAVAGAP, seed), config, {"clean": [clean, clean]}
        )
    build_report([tmp_path], out=tmp_path / "report", reps=200, plots=False)
    md = (tmp_path / "report" / "paper_comparison.md").read_text()
    assert "1 entries: 1 consistent, 0 ours higher, 0 ours lower" in md
    row = (
        "| LavaGap | ∅ | PPO | 3 | 0.90 ± 0.062 [0.80, 0.95] | 0.95 ± 0.003 | -0.05 | consistent |"
    )
    assert row in md.splitlines()
    assert "Beside the paper" in (tmp_path / "report" / "report.md").read_text()
    csv = pd.read_csv(tmp_path / "report" / "paper_comparison.csv")
    assert csv.loc[0, "paper_median"] == 0.95
