"""Where a learning curve plateaus (the measurement behind the ``converged`` preset), and the
preset itself: the paper's configs with only the measured step budgets changed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lrpg.experiments.config import get_preset, resolve_run_config
from lrpg.experiments.report import build_report
from lrpg.experiments.report.plateau import _smoothed, plateau_step, plateau_table
from lrpg.experiments.runner import SweepSpec, run_name
from run_fixtures import write_finished_run

LAVAGAP = "MiniGrid-LavaGapS6-v0"


def _ramp_then_flat(points: int = 100, ramp: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """0 rising linearly to 1 over the first ``ramp`` points, then 1: grid 0, 10, 20, ..."""
    grid = 10.0 * np.arange(points)
    curve = np.minimum(np.arange(points) / (ramp - 1), 1.0)
    return grid, curve


def test_a_ramp_plateaus_where_it_comes_within_the_tolerance_of_its_final_level():
    grid, curve = _ramp_then_flat()
    step, final, rise = plateau_step(grid, curve, tolerance=0.05, smooth=1)
    # final level 1, rise 1: the first point with i / 29 >= 0.95 is i = 28 (27.55 rounded up)
    assert (final, rise) == (1.0, 1.0)
    assert step == grid[28]
    assert plateau_step(grid, curve, tolerance=0.2, smooth=1)[0] == grid[24]  # 23.2 -> 24


def test_a_dip_after_the_plateau_moves_the_plateau_past_it():
    grid, curve = _ramp_then_flat()
    curve[60] = 0.5  # one point far below the final level: the curve has not settled before it
    assert plateau_step(grid, curve, tolerance=0.05, smooth=1)[0] == grid[61]


def test_the_moving_average_is_centred_and_shrinks_at_the_ends():
    curve = np.array([0.0, 3.0, 6.0, 3.0, 0.0, 9.0])
    np.testing.assert_allclose(
        _smoothed(curve, 3), [1.5, 3.0, 4.0, 3.0, 4.0, 4.5]
    )  # ends: the mean of the two points that exist
    np.testing.assert_array_equal(_smoothed(curve, 1), curve)


@settings(max_examples=50, deadline=None)
@given(
    arrays(np.float64, st.integers(5, 60), elements=st.floats(-10, 10)),
    st.sampled_from([1, 3, 5, 7]),
)
def test_the_plateau_is_the_start_of_the_longest_tail_within_the_band(curve, window):
    """Property: from the plateau step on, the smoothed curve is within the band of the final
    level, and the point just before it (if any) is outside."""
    grid = np.arange(len(curve), dtype=float)
    step, final, rise = plateau_step(grid, curve, tolerance=0.1, smooth=window)
    smoothed = _smoothed(curve, window)
    i = int(step)
    inside = np.abs(smoothed - final) <= 0.1 * rise
    assert inside[i:].all() or i == len(curve) - 1
    if i > 0 and inside[i:].all():
        assert not inside[i - 1]
    assert smoothed.min() - 1e-9 <= final <= smoothed.max() + 1e-9


def test_bad_input_is_refused():
    grid, curve = _ramp_then_flat()
    with pytest.raises(ValueError, match="one non-zero length"):
        plateau_step(grid, curve[:-1])
    with pytest.raises(ValueError, match="non-finite"):
        plateau_step(grid, np.where(grid > 50, np.nan, curve))
    with pytest.raises(ValueError, match="tolerance"):
        plateau_step(grid, curve, tolerance=0.0)
    with pytest.raises(ValueError, match="flat_fraction"):
        plateau_table(
            pd.DataFrame(columns=["env_id", "method", "seed", "timesteps", "return"]),
            flat_fraction=1.0,
        )


def _curves(method: str, curves: list[np.ndarray], grid: np.ndarray) -> pd.DataFrame:
    return pd.concat(
        pd.DataFrame(
            {"env_id": LAVAGAP, "method": method, "seed": seed, "timesteps": grid, "return": c}
        )
        for seed, c in enumerate(curves)
    )


def test_the_table_uses_the_median_agent_curve_and_flags_a_run_still_rising():
    grid, ramp = _ramp_then_flat()
    # three agents: the median curve is the ramp itself (one above it, one below)
    settled = _curves("ppo", [ramp, ramp + 0.1, ramp - 0.1], grid)
    rising = _curves("lr_ppo_ku", [np.linspace(0, 1, 100)] * 2, grid)
    table = plateau_table(pd.concat([settled, rising]), tolerance=0.05, smooth=1)
    rows = table.set_index("method")
    assert rows.loc["ppo", "agents"] == 3 and rows.loc["ppo", "steps"] == grid[-1]
    assert rows.loc["ppo", "plateau_step"] == grid[28] and rows.loc["ppo", "plateaued"]
    # a straight line never settles: its plateau is near the end, and it is not "plateaued"
    assert rows.loc["lr_ppo_ku", "plateau_step"] > 0.5 * grid[-1]
    assert not rows.loc["lr_ppo_ku", "plateaued"]


def test_the_report_writes_the_plateau_table_from_the_runs_training_logs(tmp_path: Path):
    grid, ramp = _ramp_then_flat()
    for seed in range(2):
        config = resolve_run_config("ppo", LAVAGAP, seed, "quick", ["protocol.conditions=[clean]"])
        path = write_finished_run(
            tmp_path, run_name("ppo", LAVAGAP, seed), config, {"clean": [1.0]}
        )
        pd.DataFrame({"time/total_timesteps": grid, "rollout/ep_rew_mean": ramp}).to_csv(
            path / "progress.csv", index=False
        )
    build_report([tmp_path], out=tmp_path / "report", reps=50, plots=False)
    table = pd.read_csv(tmp_path / "report" / "plateaus.csv")
    assert table[["method", "agents", "plateaued"]].values.tolist() == [["ppo", 2, True]]
    assert "Learning-curve plateaus" in (tmp_path / "report" / "report.md").read_text()


def test_the_converged_preset_is_the_paper_preset_with_only_the_measured_budgets_changed():
    converged, paper = get_preset("converged"), get_preset("paper")
    for key in ("methods", "envs", "seeds", "sa_ppo_kappas", "protocol"):
        assert converged[key] == paper[key], key
    pairs = SweepSpec(preset="converged").resolved().pairs()
    assert len(pairs) == 3 * 10  # Table 1: 8 methods, SA-PPO with 3 kappas, 3 environments
    changed = {}
    for env_id, method in pairs:
        ours = resolve_run_config(method, env_id, 0, "converged")
        theirs = resolve_run_config(method, env_id, 0, "paper")
        assert ours.method_options == theirs.method_options
        assert ours.protocol == theirs.protocol and ours.noise == theirs.noise
        for key in theirs.hyperparams:
            if ours.hyperparams[key] != theirs.hyperparams[key]:
                changed[(method, env_id, key)] = ours.hyperparams[key]
    ppo_block = ["ppo", "lr_ppo_ku", "lr_ppo_kg", "sa_ppo_k0.1", "sa_ppo_k1", "sa_ppo_k2"]
    assert changed == {(m, LAVAGAP, "n_timesteps"): 500_000 for m in ppo_block}


def test_a_tolerance_sweep_gets_one_curve_per_tolerance(tmp_path: Path):
    """Runs of one method with two tolerances are two curves (and two plateau rows), not one
    median over both."""
    from lrpg.experiments.report import find_runs, learning_curves

    grid, ramp = _ramp_then_flat()
    for tolerance, curve in ((0.01, ramp), (0.3, 0.5 * ramp)):
        config = resolve_run_config(
            "lr_ppo_ku",
            LAVAGAP,
            0,
            "quick",
            ["protocol.conditions=[clean]", f"method_options.lexicographic.tolerance={tolerance}"],
        )
        name = run_name(f"lr_ppo_ku-tol{tolerance}", LAVAGAP, 0)
        path = write_finished_run(tmp_path, name, config, {"clean": [1.0]})
        pd.DataFrame({"time/total_timesteps": grid, "rollout/ep_rew_mean": curve}).to_csv(
            path / "progress.csv", index=False
        )
    table = plateau_table(learning_curves(find_runs([tmp_path])), smooth=1).set_index("method")
    assert sorted(table.index) == ["lr_ppo_ku-tol0.01", "lr_ppo_ku-tol0.3"]
    assert table.loc["lr_ppo_ku-tol0.3", "final"] == pytest.approx(0.5)
