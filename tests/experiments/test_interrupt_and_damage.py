"""Ctrl-C, damaged files, fsync and non-finite observations (issue 14, point 4)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.report import build_report
from lrpg.experiments.rundir import (
    DONE_MARKER,
    EVALUATION_FILE,
    TRAINED_MARKER,
    RunDir,
    atomic_save,
)
from lrpg.experiments.runner import SweepSpec, run_sweep
from lrpg.experiments.train import execute_run, make_train_env

TINY = [
    "n_timesteps=256",
    "n_envs=2",
    "ppo:n_steps=128",
    "a2c:n_steps=8",
    "protocol.n_episodes=1",
    "protocol.n_envs=1",
    "protocol.conditions=[clean]",
]
LAVAGAP = "MiniGrid-LavaGapS6-v0"


def _runs(sweep: Path) -> set[str]:
    return {p.name for p in sweep.iterdir() if p.is_dir() and not p.name.startswith("_")}


# passes alone in ~20 s (and 10 times of 10 by hand, SIGINT at any point of the pool's start), but
# timed out twice in the parallel suite on a loaded VM and once in `make test-slow` (2026-12-17,
# serial, idle machine): not understood; a failure now lists the sweep's live processes
@pytest.mark.slow
def test_ctrl_c_stops_a_pool_sweep(tmp_path: Path):
    """SIGINT to the process group (what Ctrl-C sends): no run starts after it, exit 130, no
    traceback, and no lock is left held."""
    sweep = tmp_path / "sweep"
    command = [sys.executable, "-m", "lrpg", "sweep", "--out", str(sweep), "--methods", "ppo,a2c"]
    command += ["--envs", LAVAGAP, "--seeds", "0-3", "--workers", "2", "--no-progress"]
    for override in [*TINY, "n_timesteps=20000"]:
        command += ["--set", override]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    deadline = time.monotonic() + 120
    while not (sweep.exists() and _runs(sweep)) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    started = _runs(sweep)
    os.killpg(process.pid, signal.SIGINT)
    try:
        _, err = process.communicate(timeout=180)  # generous: a loaded machine stops slowly
    except subprocess.TimeoutExpired:  # say which processes of the sweep were still alive
        alive = subprocess.run(
            ["ps", "-o", "pid,ppid,stat,etime,args", "-g", str(process.pid)],
            capture_output=True,
            text=True,
        ).stdout
        os.killpg(process.pid, signal.SIGKILL)
        pytest.fail(f"the sweep had not stopped 180 s after SIGINT; its processes:\n{alive}")
    assert process.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert _runs(sweep) == started and len(started) <= 2  # 8 planned, none started after
    for name in started:
        assert not RunDir(sweep / name).is_complete
        with RunDir(sweep / name).locked():  # released by the kernel
            pass


@pytest.fixture
def done_sweep(tmp_path: Path) -> Path:
    spec = SweepSpec(preset="quick", methods=["ppo"], envs=[LAVAGAP], seeds=[0], overrides=TINY)
    results = run_sweep(tmp_path / "sweep", spec, workers=1, progress=False)
    assert [r["status"] for r in results] == ["completed"]
    return tmp_path / "sweep"


def test_a_truncated_evaluation_is_named_and_evaluated_again(done_sweep: Path):
    run = RunDir(done_sweep / f"{LAVAGAP}__ppo__s0")
    expected = run.read_evaluation()
    text = run.evaluation_path.read_text()
    run.evaluation_path.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match=r"evaluation\.json"):
        build_report([done_sweep], out=done_sweep / "report", reps=10, plots=False)
    spec = SweepSpec(preset="quick", methods=["ppo"], envs=[LAVAGAP], seeds=[0], overrides=TINY)
    (result,) = run_sweep(done_sweep, spec, workers=1, progress=False)
    assert result["status"] == "completed" and result["resumed_from"] == "trained"
    assert "evaluation.json" in result["repaired"][0]
    assert run.read_evaluation()["conditions"] == expected["conditions"]
    assert list((done_sweep / "_aborted").glob("*-damaged/evaluation.json"))


@pytest.mark.parametrize("marker", ["with digests", "without digests (older runs)"])
def test_a_truncated_model_is_named_and_trained_again(done_sweep: Path, marker: str):
    run = RunDir(done_sweep / f"{LAVAGAP}__ppo__s0")
    config = run.read_config()
    (run.path / DONE_MARKER).unlink()
    (run.path / EVALUATION_FILE).unlink()
    if marker.startswith("without"):
        (run.path / TRAINED_MARKER).write_text('{"time": "2024-01-01T00:00:00Z"}')
    data = run.model_path.read_bytes()
    run.model_path.write_bytes(data[: len(data) // 2])
    assert any("model.zip" in problem for problem in run.damaged(TRAINED_MARKER))
    result = execute_run(config, run.path)
    assert result["status"] == "completed" and result["resumed_from"] == "new"
    assert "model.zip" in result["repaired"][0]


def test_atomic_save_fsyncs_the_file_and_its_folder(tmp_path: Path, monkeypatch):
    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    atomic_save(tmp_path / "model.zip", lambda path: path.write_bytes(b"weights"))
    assert any(Path(p).name.endswith(".tmp.zip") for p in synced)  # the file, before replace
    assert str(tmp_path) in synced  # the folder, after it


def test_training_refuses_non_finite_observations_naming_them(monkeypatch):
    import gymnasium as gym

    from lrpg import envs

    real_make_env = envs.make_env

    def infinite(env_id: str, **kwargs):
        return gym.wrappers.TransformObservation(
            real_make_env(env_id, **kwargs), lambda obs: obs + np.inf, None
        )

    monkeypatch.setattr(envs, "make_env", infinite)
    config = resolve_run_config("ppo", "MountainCarContinuous-v0", 0, "quick", TINY)
    venv = make_train_env(config, None)
    with pytest.raises(ValueError, match="inf.*observations"):
        venv.reset()
    venv.close()
