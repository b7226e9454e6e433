"""The report's numbers equal a hand computation from the stored evaluation JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.report import build_report, find_runs, load_episodes, summarize
from lrpg.experiments.runner import run_name
from run_fixtures import write_finished_run

LAVAGAP = "MiniGrid-LavaGapS6-v0"


def fake_run(
    sweep: Path, method: str, seed: int, returns: dict[str, list[float]], done: bool = True
) -> Path:
    """A run directory as a finished run leaves it, with hand-chosen episode returns."""
    config = resolve_run_config(method, LAVAGAP, seed, "quick", ["protocol.conditions=[clean,T1]"])
    return write_finished_run(sweep, run_name(method, LAVAGAP, seed), config, returns, done)


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    # agent means, clean: 0.85, 0.60, 0.95; T1: 0.40, 0.20, 0.80
    fake_run(tmp_path, "ppo", 0, {"clean": [0.9, 0.8], "T1": [0.5, 0.3]})
    fake_run(tmp_path, "ppo", 1, {"clean": [0.5, 0.7], "T1": [0.2, 0.2]})
    fake_run(tmp_path, "ppo", 2, {"clean": [1.0, 0.9], "T1": [0.9, 0.7]})
    # SA-PPO: kappa 1 is better without noise, kappa 2 under T1
    fake_run(tmp_path, "sa_ppo_k1", 0, {"clean": [0.9, 0.9], "T1": [0.1, 0.1]})
    fake_run(tmp_path, "sa_ppo_k2", 0, {"clean": [0.7, 0.7], "T1": [0.6, 0.6]})
    # an unfinished run is never read
    fake_run(tmp_path, "ppo", 3, {"clean": [-100.0, -100.0], "T1": [-100.0, -100.0]}, done=False)
    return tmp_path


def test_entries_equal_hand_computation(sweep: Path):
    summary = summarize(load_episodes(find_runs([sweep])), reps=500, seed=0)
    ppo = summary[summary["method"] == "ppo"].set_index("condition")
    assert ppo.loc["clean", "n_agents"] == 3  # seed 3 has no DONE marker
    assert ppo.loc["clean", "median"] == pytest.approx(0.85)
    # std across agents (ddof=0) of 0.85, 0.60, 0.95: sqrt(((0.05)^2 + 0.2^2 + 0.15^2) / 3)
    assert ppo.loc["clean", "std"] == pytest.approx(np.sqrt(0.065 / 3))
    assert ppo.loc["T1", "median"] == pytest.approx(0.40)
    assert ppo.loc["T1", "std"] == pytest.approx(np.std([0.4, 0.2, 0.8]))
    # rho per agent = clean mean - T1 mean = 0.45, 0.40, 0.15; mean 1/3
    assert ppo.loc["T1", "regret"] == pytest.approx(1.0 / 3.0)
    assert ppo.loc["T1", "regret_low"] <= 1.0 / 3.0 <= ppo.loc["T1", "regret_high"]
    assert (
        0.15 - 1e-12 <= ppo.loc["T1", "regret_low"] and ppo.loc["T1", "regret_high"] <= 0.45 + 1e-12
    )
    assert ppo.loc["clean", "regret"] == 0.0


def test_iqm_is_the_mean_of_the_middle_half():
    episodes = pd.DataFrame(
        {
            "env_id": LAVAGAP,
            "method": "ppo",
            "column": "ppo",
            "algo": "ppo",
            "seed": range(8),
            "condition": "clean",
            "episode": 0,
            "return": [0.0, 10.0, 1.0, 9.0, 2.0, 8.0, 3.0, 7.0],
            "length": 1,
        }
    )
    row = summarize(episodes, reps=500, seed=0).iloc[0]
    assert row["iqm"] == pytest.approx(np.mean([2.0, 3.0, 7.0, 8.0]))  # sorted[2:6]
    assert row["median"] == pytest.approx(5.0)
    assert row["iqm_low"] <= row["iqm"] <= row["iqm_high"]


def test_intervals_do_not_depend_on_numpy_global_state():
    """A rebuilt report has the same intervals, whatever drew from numpy before (rliable
    resamples from numpy's global generator)."""
    rng = np.random.default_rng(1)
    episodes = pd.DataFrame(
        {
            "env_id": LAVAGAP,
            "method": "ppo",
            "column": "ppo",
            "algo": "ppo",
            "seed": range(10),
            "condition": "clean",
            "episode": 0,
            "return": rng.uniform(0, 1, 10),
            "length": 1,
        }
    )
    np.random.seed(123)
    first = summarize(episodes, reps=200, seed=0)
    np.random.seed(456)
    before = np.random.get_state()[1].copy()
    second = summarize(episodes, reps=200, seed=0)
    assert np.array_equal(np.random.get_state()[1], before)  # the caller's state is kept
    pd.testing.assert_frame_equal(first, second)
    assert first["iqm_low"].iloc[0] < first["iqm_high"].iloc[0]


def test_tables_layout_bold_and_best_kappa(sweep: Path, tmp_path: Path):
    report = build_report([sweep], out=tmp_path / "report", reps=500, plots=True)
    md = (tmp_path / "report" / "adversarial.md").read_text().splitlines()
    assert md[2] == "| Noise | PPO | LR-PPO(K_T^u) | LR-PPO(K_T^g) | SA-PPO |"
    # SA-PPO's column holds kappa 1 without noise (0.90 > 0.85) and kappa 2 under T1
    assert "| ∅ | 0.85 ± 0.147 | – | – | **0.90** ± 0.000 |" in md
    assert "| T1 | 0.40 ± 0.249 | – | – | **0.60** ± 0.000 |" in md
    assert len(md) == 7  # conditions without data (T2, T_adv) get no row
    entries = pd.read_csv(tmp_path / "report" / "entries.csv")
    sa = entries[entries["column"] == "sa_ppo"].set_index("condition")["method"]
    assert sa.to_dict() == {"T1": "sa_ppo_k2", "clean": "sa_ppo_k1"}
    tex = (tmp_path / "report" / "table1.tex").read_text()
    assert r"\bf{0.90}$\pm$0.000" in tex and r"0.85$\pm$0.147" in tex
    csv = pd.read_csv(tmp_path / "report" / "table1.csv")
    assert list(csv.columns) == [
        "env",
        "condition",
        "PPO",
        "LR-PPO(K_T^u)",
        "LR-PPO(K_T^g)",
        "SA-PPO",
    ]
    assert report["n_runs"] == 5
    assert (tmp_path / "report" / "utility_robustness_LavaGap.png").stat().st_size > 0
    runs = json.loads((tmp_path / "report" / "runs.json").read_text())
    assert not any(name.endswith("__s3") for name in runs)


def test_report_refuses_empty_input(tmp_path: Path):
    with pytest.raises(ValueError, match="no complete runs"):
        build_report([tmp_path])
    with pytest.raises(ValueError, match="is not a directory"):
        build_report([tmp_path / "missing"])


def _episodes(returns: np.ndarray, condition: str) -> pd.DataFrame:
    agents, episodes = returns.shape
    return pd.DataFrame(
        {
            "env_id": LAVAGAP,
            "method": "ppo",
            "column": "ppo",
            "algo": "ppo",
            "seed": np.repeat(np.arange(agents), episodes),
            "condition": condition,
            "episode": np.tile(np.arange(episodes), agents),
            "return": returns.reshape(-1),
            "length": 1,
        }
    )


def test_median_agent_is_ranked_by_its_worst_attack_score_and_reported_under_every_condition():
    """Zhang et al.'s median agent: one agent, ranked by the strongest attack, in every row."""
    from lrpg.experiments.report import agent_scores, median_agent

    rows = []
    # seed: clean, T1, T_adv_1, T_adv_2 -> worst attack score 0.1, 0.5, 0.3, 0.3, 0.9
    for seed, values in enumerate(
        [
            (0.9, 0.2, 0.1, 0.4),
            (0.5, 0.9, 0.6, 0.5),
            (0.8, 0.1, 0.3, 0.7),
            (0.7, 0.6, 0.3, 0.3),
            (0.2, 0.9, 0.9, 0.95),
        ]
    ):
        for condition, value in zip(("clean", "T1", "T_adv_1", "T_adv_2"), values, strict=True):
            rows.append(
                {
                    "env_id": LAVAGAP,
                    "method": "ppo",
                    "column": "ppo",
                    "algo": "ppo",
                    "seed": seed,
                    "condition": condition,
                    "episode": 0,
                    "return": value,
                    "length": 1,
                }
            )
    episodes = pd.DataFrame(rows)
    scores = agent_scores(episodes)
    # sorted by (worst, seed): s0 (0.1), s2 (0.3), s3 (0.3), s1 (0.5), s4 (0.9): middle is s3
    assert median_agent(scores) == 3
    # four agents (s4 dropped): s0, s2, s3, s1 -> the lower median, position 1: s2
    assert median_agent(scores[scores["seed"] != 4]) == 2
    # without attack conditions the disturbed ones rank: T1 worst = 0.2, 0.9, 0.1, 0.6, 0.9
    assert median_agent(scores[~scores["condition"].str.startswith("T_adv")]) == 3
    summary = summarize(episodes, reps=50, seed=0).set_index("condition")
    assert set(summary["median_agent_seed"]) == {3}
    assert summary.loc["clean", "median_agent"] == pytest.approx(0.7)
    assert summary.loc["T_adv_2", "median_agent"] == pytest.approx(0.3)
    # the per-entry median mixes agents: clean 0.7 (s3) but T1 0.6 (s3) and T_adv_2 0.5 (s1)
    assert summary.loc["T_adv_2", "median"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="no agent has a score"):
        median_agent(scores.iloc[0:0])


@settings(max_examples=25, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 4)), elements=st.floats(-1, 1)),
    arrays(np.float64, st.just((6, 4)), elements=st.floats(-1, 1)),
)
def test_summary_matches_numpy_on_random_returns(clean, noisy):
    noisy = noisy[: clean.shape[0], : clean.shape[1]]
    episodes = pd.concat([_episodes(clean, "clean"), _episodes(noisy, "T1")], ignore_index=True)
    summary = summarize(episodes, reps=50, seed=0).set_index("condition")
    clean_means, noisy_means = clean.mean(axis=1), noisy.mean(axis=1)
    assert summary.loc["T1", "median"] == pytest.approx(np.median(noisy_means), abs=1e-12)
    assert summary.loc["T1", "std"] == pytest.approx(np.std(noisy_means), abs=1e-12)
    regrets = clean_means - noisy_means
    assert summary.loc["T1", "regret"] == pytest.approx(regrets.mean(), abs=1e-12)
    assert (
        regrets.min() - 1e-12 <= summary.loc["T1", "regret_low"] <= summary.loc["T1", "regret_high"]
    )
    assert summary.loc["T1", "regret_high"] <= regrets.max() + 1e-12
    assert summary.loc["clean", "regret"] == pytest.approx(0.0, abs=1e-12)
    # the median's bootstrap interval lies between the smallest and largest agent
    low, high = summary.loc["T1", "median_low"], summary.loc["T1", "median_high"]
    assert noisy_means.min() - 1e-12 <= low <= high <= noisy_means.max() + 1e-12


def test_table4_layout_for_continuous_control(tmp_path: Path):
    for method, seed, clean, t1 in [
        ("ppo", 0, 250.0, 150.0),
        ("sac", 0, 270.0, 120.0),
        ("lr_sac_ku", 0, 260.0, 190.0),
    ]:
        config = resolve_run_config(method, "LunarLanderContinuous", seed, "paper")
        returns = {"clean": [clean], "T1": [t1], "T2": [t1 + 10.0]}
        name = run_name(method, "LunarLanderContinuous", seed)
        write_finished_run(tmp_path, name, config, returns, length=300)
    build_report([tmp_path], out=tmp_path / "report", reps=100, plots=False)
    assert not (tmp_path / "report" / "table1.md").exists()  # no MiniGrid data
    md = (tmp_path / "report" / "table4.md").read_text().splitlines()
    assert md[2] == (
        "| Noise | PPO | LR-PPO(K_T^u) | LR-PPO(K_T^g) | SA-PPO | SAC | LR-SAC(K_T^u) | LR-SAC(K_T^g) |"
    )
    assert md[4] == "| *LunarLander* |" + " |" * 7
    # best per family: PPO alone in its family; LR-SAC(K^u) beats SAC under T1, SAC wins clean
    assert (
        md[5] == "| ∅ | **250.00** ± 0.000 | – | – | – | **270.00** ± 0.000 | 260.00 ± 0.000 | – |"
    )
    assert (
        md[6] == "| T1 | **150.00** ± 0.000 | – | – | – | 120.00 ± 0.000 | **190.00** ± 0.000 | – |"
    )


def test_constraint_traces_give_the_bound_and_the_report_plots_them(tmp_path: Path):
    """LRPG runs' progress.csv -> the bound k1_hat - tol |k1_hat| per update, and a PNG."""
    from lrpg.experiments.report import constraint_traces
    from lrpg.experiments.rundir import RunDir

    rows = "time/total_timesteps,rollout/ep_rew_mean,train/k1_hat,train/lambda\n"
    for seed, k1_hats in enumerate([(0.5, 0.8), (-2.0, -1.0)]):
        config = resolve_run_config(
            "lr_ppo_ku",
            LAVAGAP,
            seed,
            "quick",
            ["protocol.conditions=[clean]", "method_options.lexicographic.tolerance=0.1"],
        )
        path = write_finished_run(
            tmp_path, run_name("lr_ppo_ku", LAVAGAP, seed), config, {"clean": [1.0]}
        )
        text = (
            rows
            + "100,0.1,,0.0\n"
            + "".join(f"{200 * (i + 1)},0.7,{k},{0.5 * i}\n" for i, k in enumerate(k1_hats))
        )
        (path / "progress.csv").write_text(text)
    write_finished_run(
        tmp_path,
        run_name("ppo", LAVAGAP, 0),
        resolve_run_config("ppo", LAVAGAP, 0, "quick", ["protocol.conditions=[clean]"]),
        {"clean": [1.0]},
    )
    runs = [RunDir(p) for p in sorted(tmp_path.iterdir())]
    traces = constraint_traces(runs)
    assert set(traces["method"]) == {"lr_ppo_ku-tol0.1"}  # PPO has no constraint; variant name
    assert len(traces) == 4  # the row before the first reference is dropped
    np.testing.assert_allclose(traces["threshold"], [0.45, 0.72, -2.2, -1.1])
    np.testing.assert_allclose(traces["lam"], [0.0, 0.5, 0.0, 0.5])
    build_report([tmp_path], out=tmp_path / "report", reps=50)
    assert (tmp_path / "report" / "constraint_LavaGap.png").stat().st_size > 0
