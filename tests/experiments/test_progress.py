"""Step-level progress of sweeps (issue 13, point 6): runs report their steps, the sweep sums
them into a bar with rate and ETA."""

from __future__ import annotations

import json
from pathlib import Path

from lrpg.experiments.progress import STEPS_FILE, StepsMonitor, read_steps, write_steps
from lrpg.experiments.runner import SweepSpec, run_sweep

TINY = [
    "n_timesteps=256",
    "n_envs=2",
    "ppo:n_steps=64",
    "protocol.n_episodes=1",
    "protocol.n_envs=1",
    "protocol.conditions=[clean]",
]


def test_the_monitor_sums_what_pending_runs_report(tmp_path: Path):
    runs = [tmp_path / name for name in ("a", "b", "c", "d")]
    for run in runs:
        run.mkdir()
    write_steps(runs[0] / STEPS_FILE, 300, 1000)  # resumed before the sweep started
    monitor = StepsMonitor([(run, 1000) for run in runs], progress=True, every_s=0.01)
    assert monitor.bar.total == 4000 and monitor.bar.n == 300  # rate counts new steps only
    with monitor:
        write_steps(runs[1] / STEPS_FILE, 500, 1000)
        write_steps(runs[2] / STEPS_FILE, 5000, 1000)  # more than its total: counted as 1000
        (runs[3] / STEPS_FILE).write_text("{not json")  # unreadable: 0
    assert monitor.bar.n == 300 + 500 + 1000
    assert read_steps(runs[3]) == 0 and read_steps(tmp_path / "missing") == 0


def test_a_sweep_shows_steps_done(tmp_path: Path, capsys):
    spec = SweepSpec(
        preset="quick", methods=["ppo"], envs=["MiniGrid-LavaGapS6-v0"], seeds=[0], overrides=TINY
    )
    results = run_sweep(tmp_path / "sweep", spec, workers=1, progress=True)
    assert [r["status"] for r in results] == ["completed"]
    run = tmp_path / "sweep" / "MiniGrid-LavaGapS6-v0__ppo__s0"
    assert json.loads((run / STEPS_FILE).read_text()) == {"num_timesteps": 256, "total": 256}
    err = capsys.readouterr().err
    assert "steps" in err and "256/256" in err
