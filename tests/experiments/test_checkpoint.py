"""Checkpoints and resuming (issue 13, point 4) and ``--device`` (point 7).

A run killed after a checkpoint and resumed ends with the weights, optimiser state, training
state and evaluation returns of the uninterrupted run, bit for bit; its progress.csv and Monitor
CSVs continue where they stopped. Nothing in a checkpoint is unpickled.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

import lrpg.experiments.checkpoint as checkpoint
import lrpg.experiments.rundir as rundir
from lrpg.experiments.artifacts import read_weights
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.rundir import ABORTED_DIR, RunDir
from lrpg.experiments.train import execute_run

SMALL = [
    "n_timesteps=512",
    "n_envs=2",
    "checkpoint_fraction=0.25",
    "protocol.n_episodes=2",
    "protocol.n_envs=2",
    "protocol.conditions=[clean,T1]",
]


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if torch.is_tensor(a):
        return torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def _killed_after(n: int, monkeypatch) -> None:
    """Make the run die (an exception out of learn) right after its ``n``-th checkpoint."""
    original = checkpoint.write_checkpoint
    written = {"n": 0}

    def write_then_die(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        out = original(*args, **kwargs)
        written["n"] += 1
        if written["n"] == n:
            raise KeyboardInterrupt("simulated kill")
        return out

    monkeypatch.setattr(checkpoint, "write_checkpoint", write_then_die)


def _same_run(a: Path, b: Path) -> None:
    assert _equal(read_weights(a / "model.zip"), read_weights(b / "model.zip"))  # + optimiser
    assert (a / "training_state.json").read_text() == (b / "training_state.json").read_text()
    evaluations = [json.loads((p / "evaluation.json").read_text())["conditions"] for p in (a, b)]
    assert evaluations[0] == evaluations[1]
    for name in ("vecnormalize.npz",):
        if (a / name).exists():
            with np.load(a / name) as x, np.load(b / name) as y:
                assert all(np.array_equal(x[k], y[k]) for k in x.files)
    monitors = [sorted((p / "monitor").glob("*.csv")) for p in (a, b)]
    for x, y in zip(*monitors, strict=True):
        columns = ["r", "l"]
        pd.testing.assert_frame_equal(
            pd.read_csv(x, skiprows=1)[columns], pd.read_csv(y, skiprows=1)[columns]
        )
    curves = [(p / "curves.csv").read_text() for p in (a, b)]
    assert curves[0] == curves[1] and curves[0].count("\n") > 3  # robustness curves too
    if (a / "progress.csv").stat().st_size:
        left, right = pd.read_csv(a / "progress.csv"), pd.read_csv(b / "progress.csv")
        same = [c for c in left.columns if not c.startswith("time/")]  # wall clock, iterations
        pd.testing.assert_frame_equal(left[same], right[same])


CASES = [
    pytest.param("lr_ppo_ku", "MiniGrid-Dynamic-Obstacles-6x6-v0", ["ppo:n_steps=64"], id="lr-ppo"),
    pytest.param(
        "lr_ppo_kg",
        "MountainCarContinuous-v0",
        ["ppo:n_steps=64", "use_sde=true"],
        id="lr-ppo-gsde-vecnormalize",
    ),
    pytest.param(
        "ppo",
        "LunarLanderContinuous",
        ["ppo:n_steps=64", "protocol.curve_conditions=[clean]", "protocol.curve_episodes=1"],
        id="ppo-box2d-replayed",
    ),
    pytest.param(
        # one Box2D world for the environment's life: exact because each episode runs in a new
        # copy (lrpg.experiments.replay); the killed run resumes mid-episode after earlier ones
        "ppo",
        "BipedalWalker-v3",
        ["ppo:n_steps=64", "protocol.curve_conditions=[clean]", "protocol.curve_episodes=1"],
        id="ppo-bipedalwalker-replayed",
    ),
    pytest.param(
        "lr_a2c_kd",
        "MiniGrid-LavaGapS6-v0",
        ["a2c:n_steps=16"],
        id="lr-a2c-kd",
        marks=pytest.mark.slow,
    ),
    pytest.param(
        "sa_ppo_k1",
        "MiniGrid-LavaGapS6-v0",
        ["ppo:n_steps=64", "method_options.attack_steps=2"],
        id="sa-ppo",
        marks=pytest.mark.slow,
    ),
    pytest.param(
        "lr_sac_ku",
        "MountainCarContinuous-v0",
        ["n_envs=1", "sac:learning_starts=100", "sac:buffer_size=400"],
        id="lr-sac-replay-buffer",
        marks=pytest.mark.slow,
    ),
]


@pytest.mark.parametrize(("method", "env_id", "extra"), CASES)
def test_a_resumed_run_is_the_uninterrupted_run(method, env_id, extra, tmp_path, monkeypatch):
    config = resolve_run_config(method, env_id, 0, "quick", [*SMALL, *extra])
    whole = execute_run(config, tmp_path / "whole")
    assert whole["checkpoints"] == [128, 256, 384]
    assert not (tmp_path / "whole" / checkpoint.CHECKPOINT_DIR).exists()  # removed once trained

    with monkeypatch.context() as patch:
        _killed_after(2, patch)
        with pytest.raises(KeyboardInterrupt):
            execute_run(config, tmp_path / "killed")
    assert RunDir(tmp_path / "killed").state == "partial"
    latest = checkpoint.latest_checkpoint(tmp_path / "killed")
    before = checkpoint.checkpoint_train_seconds(latest)
    here = rundir.machine_description()
    assert checkpoint.checkpoint_trained_on(latest) == [{"from_step": 0, "machine": here}]
    other = {**here, "cpu": "another CPU"}  # resumed on another machine type
    monkeypatch.setattr(rundir, "machine_description", lambda: other)
    resumed = execute_run(config, tmp_path / "killed")
    assert resumed["resumed_from"] == "checkpoint" and resumed["resumed_at"] == 256
    assert whole["trained_on"] == [{"from_step": 0, "machine": here}]
    pieces = [{"from_step": 0, "machine": here}, {"from_step": 256, "machine": other}]
    assert resumed["trained_on"] == pieces
    marker = json.loads((tmp_path / "killed" / "TRAINED").read_text())
    assert marker["trained_on"] == pieces and marker["machine"] == other
    assert resumed["checkpoints"] == [384]
    # the training time of both processes: the killed one's (in its checkpoint) and this one's
    assert whole["train_seconds_total"] >= whole["train_seconds"] > 0
    assert before is not None and before > 0
    assert resumed["train_seconds_total"] - before >= resumed["train_seconds"] > 0
    assert resumed["train_seconds_total"] - before < resumed["train_seconds"] + 5.0
    assert not (tmp_path / ABORTED_DIR).exists()
    _same_run(tmp_path / "whole", tmp_path / "killed")


@pytest.mark.slow
def test_sigkill_mid_run_then_resume(tmp_path):
    """A real ``kill -9`` of ``lrpg train`` once a checkpoint is on disk; the same command
    resumes it to the uninterrupted run's result."""
    overrides = ["n_timesteps=4096", "ppo:n_steps=64", *SMALL[1:]]
    overrides[overrides.index("checkpoint_fraction=0.25")] = "checkpoint_fraction=0.1"
    command = [sys.executable, "-m", "lrpg", "train", "--method", "lr_ppo_ku", "--no-progress"]
    command += ["--env", "MiniGrid-LavaGapS6-v0"]
    for override in overrides:
        command += ["--set", override]
    subprocess.run([*command, "--run-dir", str(tmp_path / "whole")], check=True)
    killed = tmp_path / "killed"
    process = subprocess.Popen([*command, "--run-dir", str(killed)], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (killed / checkpoint.CHECKPOINT_DIR / checkpoint.CHECKPOINT_MARKER).exists():
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert RunDir(killed).state == "partial"
    subprocess.run([*command, "--run-dir", str(killed)], check=True)
    trained = json.loads((killed / "TRAINED").read_text())
    assert trained["resumed_at"] > 0
    _same_run(tmp_path / "whole", killed)


def test_the_training_time_of_a_checkpoint_without_one_is_unknown(tmp_path):
    """A checkpoint written before ``train_seconds`` was recorded (or with it null) reads as
    None, and a run resumed from it has no total (None), not this process's time alone."""
    state = tmp_path / checkpoint.CHECKPOINT_STATE
    state.write_text(json.dumps({"trainer": "jax", "updates_done": 2}))
    assert checkpoint.checkpoint_train_seconds(tmp_path) is None
    state.write_text(json.dumps({"train_seconds": 12.5}))
    assert checkpoint.checkpoint_train_seconds(tmp_path) == 12.5
    state.write_text("{not json")
    with pytest.raises(ValueError, match="unreadable checkpoint state"):
        checkpoint.checkpoint_train_seconds(tmp_path)
    unknown = checkpoint.Checkpointer(object(), tmp_path, 100, 0.0, earlier_seconds=None)
    unknown.install()
    assert unknown.train_seconds() is None
    known = checkpoint.Checkpointer(object(), tmp_path, 100, 0.0, earlier_seconds=12.5)
    known.install()
    assert known.train_seconds() >= 12.5


def test_the_machines_that_trained_a_run_are_kept_piece_by_piece(tmp_path, monkeypatch):
    """A fresh run is one piece; a resume on the same machine adds none, on another one a
    piece from the step it resumed at; a resume from a checkpoint that predates the record
    starts with an unknown machine. A checkpoint without the record reads as None."""
    first, second = {"cpu": "A", "cores": 2}, {"cpu": "B", "cores": 2}
    monkeypatch.setattr(rundir, "machine_description", lambda: first)
    fresh = checkpoint.trained_on_so_far([], 0)
    assert fresh == [{"from_step": 0, "machine": first}]
    assert checkpoint.trained_on_so_far(fresh, 300) == fresh
    monkeypatch.setattr(rundir, "machine_description", lambda: second)
    moved = checkpoint.trained_on_so_far(fresh, 300)
    assert moved == [{"from_step": 0, "machine": first}, {"from_step": 300, "machine": second}]
    assert fresh == [{"from_step": 0, "machine": first}]  # the earlier pieces are not changed
    assert checkpoint.trained_on_so_far(None, 500) == [
        {"from_step": 0, "machine": None},
        {"from_step": 500, "machine": second},
    ]
    state = tmp_path / checkpoint.CHECKPOINT_STATE
    state.write_text(json.dumps({"train_seconds": 12.5}))
    assert checkpoint.checkpoint_trained_on(tmp_path) is None
    state.write_text(json.dumps({"trained_on": moved}))
    assert checkpoint.checkpoint_trained_on(tmp_path) == moved


def test_a_damaged_checkpoint_is_not_resumed(tmp_path, monkeypatch):
    config = resolve_run_config(
        "ppo", "MiniGrid-LavaGapS6-v0", 0, "quick", [*SMALL, "ppo:n_steps=64"]
    )
    with monkeypatch.context() as patch:
        _killed_after(1, patch)
        with pytest.raises(KeyboardInterrupt):
            execute_run(config, tmp_path / "run")
    state = tmp_path / "run" / checkpoint.CHECKPOINT_DIR / checkpoint.CHECKPOINT_STATE
    state.write_text(state.read_text().replace('"num_timesteps": 128', '"num_timesteps": 129'))
    assert checkpoint.checkpoint_problems(state.parent) == [
        "state.json does not match the SHA-256 in CHECKPOINT"
    ]
    result = execute_run(config, tmp_path / "run")
    assert result["resumed_from"] == "new" and result["resumed_at"] == 0
    assert len(list((tmp_path / ABORTED_DIR).iterdir())) == 1  # archived, trained afresh


def test_the_environment_snapshot_is_plain_data_and_refuses_other_classes():
    from lrpg.experiments.train import make_train_env

    config = resolve_run_config("ppo", "MiniGrid-Dynamic-Obstacles-6x6-v0", 0, "quick", SMALL)
    venv = make_train_env(config, None)
    venv.reset()
    venv.step(np.array([2, 2]))
    snapshot = json.loads(json.dumps(checkpoint.snapshot_vec_env(venv)))
    fresh = make_train_env(config, None)
    assert checkpoint.restore_vec_env(fresh, snapshot, "here")
    for _ in range(20):
        actions = np.random.default_rng(0).integers(0, 3, size=2)
        assert _equal(list(venv.step(actions)[:3]), list(fresh.step(actions)[:3]))
    env = fresh.venv.envs[0].unwrapped
    assert all(env.grid.get(*o.cur_pos) is o for o in env.obstacles)  # shared, not copied
    for node in (
        {"__object__": "os:system", "id": 0, "state": {}},
        {"__object__": "minigrid.core.grid:os", "id": 0, "state": {}},
        {"__array__": "|O", "shape": [1], "data": ""},
        {"__generator__": "Evil", "state": {}},
    ):
        with pytest.raises(ValueError):
            checkpoint.decode(node)
    with pytest.raises(checkpoint.NotSnapshotable, match="state.x: a builtins.object"):
        checkpoint.encode({"x": object()})


def test_checkpoint_fraction_is_validated():
    with pytest.raises(ValueError, match="'checkpoint_fraction' must be a finite number in"):
        resolve_run_config("ppo", "MiniGrid-LavaGapS6-v0", 0, "quick", ["checkpoint_fraction=2.0"])
    config = resolve_run_config(
        "ppo", "MiniGrid-LavaGapS6-v0", 0, "quick", ["checkpoint_fraction=0"]
    )
    assert config.hyperparams["checkpoint_fraction"] == 0


def test_device_option_is_validated_and_recorded(tmp_path, capsys):
    from lrpg.cli import main

    run = tmp_path / "run"
    args = ["train", "--method", "ppo", "--env", "MiniGrid-LavaGapS6-v0", "--no-progress"]
    args += ["--run-dir", str(run), "--device", "cpu"]
    for override in [*SMALL, "n_timesteps=128", "ppo:n_steps=64", "protocol.conditions=[clean]"]:
        args += ["--set", override]
    assert main(args) == 0
    assert RunDir(run).read_config()["hyperparams"]["device"] == "cpu"
    assert json.loads((run / "TRAINED").read_text())["device"] == "cpu"
    with pytest.raises(SystemExit):
        main(["sweep", "--out", str(tmp_path / "s"), "--device", "gpu"])
    assert "invalid choice: 'gpu'" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert main(["sweep", "--out", str(tmp_path / "s"), "--device", "cuda"]) == 2
        assert "torch sees no CUDA device" in capsys.readouterr().err
        assert not (tmp_path / "s").exists()
