"""A tiny real sweep (2 methods x 2 seeds x 256 steps on LavaGap): killed part-way and resumed it
gives the same report as an uninterrupted one; the Ray backend gives it too; a directory holding
another sweep is refused and nothing on disk is overwritten or lost."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from lrpg.experiments.report import build_report
from lrpg.experiments.rundir import ABORTED_DIR, DONE_MARKER, RunDir
from lrpg.experiments.runner import SweepSpec, run_sweep

TINY = [
    "n_timesteps=256",
    "n_envs=2",
    "ppo:n_steps=128",
    "protocol.n_episodes=2",
    "protocol.n_envs=2",
    "protocol.conditions=[clean,T1,T_adv_1]",
    "protocol.attack_steps=2",
]
SPEC = SweepSpec(
    preset="quick",
    methods=["ppo", "a2c"],
    envs=["MiniGrid-LavaGapS6-v0"],
    seeds=[0, 1],
    overrides=TINY,
)


def _report_numbers(sweep: Path, out: Path) -> tuple[pd.DataFrame, str]:
    build_report([sweep], out=out, reps=200, plots=False)
    return pd.read_csv(out / "summary.csv"), (out / "adversarial.md").read_text()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[Path, pd.DataFrame, str]:
    root = tmp_path_factory.mktemp("uninterrupted")
    results = run_sweep(root / "sweep", SPEC, workers=1, progress=False)
    assert sorted(r["status"] for r in results) == ["completed"] * 4
    summary, table = _report_numbers(root / "sweep", root / "report")
    return root / "sweep", summary, table


def test_run_directory_contents(uninterrupted):
    sweep, summary, _ = uninterrupted
    run = RunDir(sweep / "MiniGrid-LavaGapS6-v0__ppo__s0")
    names = {p.name for p in run.path.iterdir()}
    assert {
        "config.yaml",
        "model.zip",
        "progress.csv",
        "evaluation.json",
        "TRAINED",
        "DONE",
    } <= names
    assert any((run.path / "monitor").iterdir()) and any((run.path / "tb").rglob("events.*"))
    assert not [p for p in run.path.rglob("*.tmp*")]  # no temporary file left behind
    evaluation = run.read_evaluation()
    assert list(evaluation["conditions"]) == ["clean", "T1", "T_adv_1"]
    assert all(len(c["returns"]) == 2 for c in evaluation["conditions"].values())
    assert set(summary["method"]) == {"ppo", "a2c"} and set(summary["n_agents"]) == {2}


def test_killed_sweep_resumes_to_the_same_report(uninterrupted, tmp_path: Path):
    _, expected_summary, expected_table = uninterrupted
    sweep = tmp_path / "sweep"
    command = [sys.executable, "-m", "lrpg", "sweep", "--out", str(sweep), "--methods", "ppo,a2c"]
    command += [
        "--envs",
        "MiniGrid-LavaGapS6-v0",
        "--seeds",
        "0-1",
        "--workers",
        "1",
        "--no-progress",
    ]
    for override in TINY:
        command += ["--set", override]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while not list(sweep.glob(f"*/{DONE_MARKER}")):  # kill as soon as the first run is done
            assert process.poll() is None, process.stderr.read().decode()
            assert time.monotonic() < deadline, "the first run did not finish in 120 s"
            time.sleep(0.02)
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.wait()
    finished = {p.parent.name: p.read_bytes() for p in sweep.glob(f"*/{DONE_MARKER}")}
    assert len(finished) == 1
    first = next(iter(finished))
    model_before = (sweep / first / "model.zip").read_bytes()

    results = run_sweep(sweep, SPEC, workers=1, progress=False)

    by_run = {Path(r["run"]).name: r for r in results}
    assert by_run[first]["status"] == "skipped"  # never redone
    assert sorted(r["status"] for r in results) == ["completed"] * 3 + ["skipped"]
    assert (sweep / first / DONE_MARKER).read_bytes() == finished[first]
    assert (sweep / first / "model.zip").read_bytes() == model_before
    # a run caught mid-training was moved aside (not deleted) and redone from scratch
    for aborted in (sweep / ABORTED_DIR).glob("*") if (sweep / ABORTED_DIR).exists() else []:
        assert not (aborted / DONE_MARKER).exists()
    summary, table = _report_numbers(sweep, tmp_path / "report")
    pd.testing.assert_frame_equal(summary, expected_summary)
    assert table == expected_table


def test_interrupted_training_is_archived_and_restarted(uninterrupted, tmp_path: Path):
    source, expected_summary, _ = uninterrupted
    sweep = tmp_path / "sweep"
    shutil.copytree(source, sweep)
    # simulate a crash mid-training of one run: no TRAINED, no DONE, a half-written model
    run = RunDir(sweep / "MiniGrid-LavaGapS6-v0__a2c__s1")
    for marker in ("DONE", "TRAINED", "evaluation.json"):
        (run.path / marker).unlink()
    (run.path / "model.zip").write_bytes(b"half a zip")
    results = run_sweep(sweep, SPEC, workers=1, progress=False)
    assert sorted(r["status"] for r in results) == ["completed"] + ["skipped"] * 3
    archived = list((sweep / ABORTED_DIR).iterdir())
    assert len(archived) == 1 and (archived[0] / "model.zip").read_bytes() == b"half a zip"
    summary, _ = _report_numbers(sweep, tmp_path / "report")
    pd.testing.assert_frame_equal(summary, expected_summary)


def test_a_different_sweep_is_refused_and_nothing_is_touched(
    uninterrupted, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    sweep = tmp_path / "sweep"
    shutil.copytree(uninterrupted[0], sweep)
    before = {p: p.read_bytes() for p in sweep.rglob("*") if p.is_file()}
    changed = SweepSpec(**{**SPEC.as_dict(), "overrides": [*TINY, "gamma=0.9"]})
    with pytest.raises(ValueError, match=r"holds a different sweep \(differing: \['overrides'\]\)"):
        run_sweep(sweep, changed, workers=1, progress=False)
    bad = SweepSpec(**{**SPEC.as_dict(), "overrides": [*TINY, "gama=0.9"]})
    with pytest.raises(ValueError, match="unknown key 'gama'"):
        run_sweep(tmp_path / "other", bad, workers=1, progress=False)
    assert not (tmp_path / "other").exists()  # refused before anything was written
    after = {p: p.read_bytes() for p in sweep.rglob("*") if p.is_file()}
    assert after == before
    # told to, the sweep is extended: old runs move to _superseded/, the old sweep.yaml is kept
    extended = SweepSpec(
        **{
            **SPEC.as_dict(),
            "seeds": [0, 1],
            "methods": ["ppo"],
            "overrides": [*TINY, "ppo:gamma=0.9"],
        }
    )
    capsys.readouterr()
    results = run_sweep(sweep, extended, workers=1, progress=False, allow_changes=True)
    assert sorted(r["status"] for r in results) == ["completed"] * 2
    assert len(list((sweep / "_superseded").iterdir())) == 2
    # and says so: two finished runs moved, because of their hyperparams
    told = capsys.readouterr().err
    assert "moved 2 run(s)" in told and "2 of them finished" in told
    assert "their config differs: ['hyperparams.gamma']" in told
    assert (sweep / "sweep.1.yaml").read_bytes() == before[sweep / "sweep.yaml"]
    assert (sweep / "MiniGrid-LavaGapS6-v0__a2c__s0" / "DONE").exists()  # unchanged run kept


def test_ray_backend_runs_the_tiny_sweep(uninterrupted, tmp_path: Path):
    pytest.importorskip("ray")
    _, expected_summary, expected_table = uninterrupted
    results = run_sweep(tmp_path / "sweep", SPEC, backend="ray", workers=2, progress=False)
    assert sorted(r["status"] for r in results) == ["completed"] * 4, results
    summary, table = _report_numbers(tmp_path / "sweep", tmp_path / "report")
    pd.testing.assert_frame_equal(summary, expected_summary)
    assert table == expected_table


def test_local_pool_with_two_workers(uninterrupted, tmp_path: Path):
    _, expected_summary, _ = uninterrupted
    results = run_sweep(tmp_path / "sweep", SPEC, backend="local", workers=2, progress=False)
    assert sorted(r["status"] for r in results) == ["completed"] * 4
    summary, _ = _report_numbers(tmp_path / "sweep", tmp_path / "report")
    pd.testing.assert_frame_equal(summary, expected_summary)


def test_learning_curves_and_scatter_are_drawn(uninterrupted, tmp_path: Path):
    from lrpg.experiments.report import find_runs, learning_curves

    sweep = uninterrupted[0]
    curves = learning_curves(find_runs([sweep]))
    # rollout/ep_rew_mean exists once an episode has ended (not always within 256 steps)
    assert not curves.empty and set(curves["method"]) <= {"ppo", "a2c"}
    assert curves["timesteps"].max() <= 256
    report = build_report([sweep], out=tmp_path, reps=100, plots=True)
    for name in ("learning_LavaGap.png", "utility_robustness_LavaGap.png"):
        assert str(tmp_path / name) in report["files"]
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
