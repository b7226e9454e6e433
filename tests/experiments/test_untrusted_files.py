"""Opening a run directory runs no code from it (issue 14, point 1).

A hostile run directory (shared results) may hold a ``model.zip`` whose ``data`` member or
``policy.pth`` is a crafted pickle, or a crafted ``vecnormalize.pkl``. Resuming (``execute_run``,
what ``lrpg sweep`` does) and ``lrpg evaluate`` must execute none of it; what cannot be loaded
safely is refused with an error that names the file.
"""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lrpg.cli import main
from lrpg.experiments.artifacts import (
    UnsafeFileError,
    file_digest,
    load_vecnormalize,
    save_vecnormalize,
)
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.rundir import (
    DONE_MARKER,
    EVALUATION_FILE,
    LEGACY_VECNORMALIZE_FILE,
    TRAINED_MARKER,
    VECNORMALIZE_FILE,
    RunDir,
)
from lrpg.experiments.train import execute_run

TINY = [
    "n_timesteps=256",
    "n_envs=2",
    "ppo:n_steps=128",
    "protocol.n_episodes=1",
    "protocol.n_envs=1",
    "protocol.conditions=[clean,T1]",
]


class _Payload:
    """Unpickling this writes ``marker``: proof that code from the file ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').write('pwned')",))


def _trained(root: Path, env_id: str) -> tuple[dict, RunDir]:
    config = resolve_run_config("ppo", env_id, 0, "quick", TINY)
    run = RunDir(root / env_id)
    assert execute_run(config, run.path)["status"] == "completed"
    return config, run


@pytest.fixture(scope="module")
def trained_runs(tmp_path_factory) -> dict[str, tuple[dict, RunDir]]:
    root = tmp_path_factory.mktemp("trained")
    return {
        "minigrid": _trained(root, "MiniGrid-LavaGapS6-v0"),
        "normalized": _trained(root, "MountainCarContinuous-v0"),
    }


def _copy_as_trained(source: RunDir, destination: Path) -> RunDir:
    """A copy of a finished run with its evaluation removed (resumes as ``trained``)."""
    shutil.copytree(source.path, destination)
    run = RunDir(destination)
    (run.path / DONE_MARKER).unlink()
    (run.path / EVALUATION_FILE).unlink()
    return run


def _rewrite_zip(path: Path, replace: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    members.update(replace)
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _vouch(run: RunDir, *names: str) -> None:
    """What an attacker who writes the whole directory does: markers that match the files."""
    payload = json.loads((run.path / TRAINED_MARKER).read_text())
    payload["files"] = {name: file_digest(run.path / name) for name in names}
    (run.path / TRAINED_MARKER).write_text(json.dumps(payload))


def _poison_data(run: RunDir, marker: Path) -> None:
    with zipfile.ZipFile(run.model_path) as archive:
        data = json.loads(archive.read("data"))
    serialized = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data["lr_schedule"] = {":type:": "<class 'function'>", ":serialized:": serialized}
    data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": serialized}
    _rewrite_zip(run.model_path, {"data": json.dumps(data).encode()})


def test_a_poisoned_model_data_entry_is_never_unpickled(trained_runs, tmp_path: Path, capsys):
    config, source = trained_runs["minigrid"]
    marker = tmp_path / "pwned"
    # resuming a TRAINED run, as `lrpg sweep` does
    run = _copy_as_trained(source, tmp_path / "resume")
    _poison_data(run, marker)
    _vouch(run, "model.zip", "training_state.json")
    result = execute_run(config, run.path)
    assert result["status"] == "completed" and not marker.exists()
    assert run.read_evaluation()["conditions"] == source.read_evaluation()["conditions"]
    # `lrpg evaluate DIR`
    run = _copy_as_trained(source, tmp_path / "evaluate")
    _poison_data(run, marker)
    _vouch(run, "model.zip", "training_state.json")
    assert main(["evaluate", str(run.path), "--no-progress"]) == 0
    assert not marker.exists()


def test_a_poisoned_policy_pth_is_refused_naming_the_file(trained_runs, tmp_path: Path):
    import io

    import torch

    config, source = trained_runs["minigrid"]
    marker = tmp_path / "pwned"
    run = _copy_as_trained(source, tmp_path / "run")
    buffer = io.BytesIO()
    torch.save({"weight": _Payload(marker)}, buffer)
    _rewrite_zip(run.model_path, {"policy.pth": buffer.getvalue()})
    _vouch(run, "model.zip", "training_state.json")
    with pytest.raises(UnsafeFileError, match=r"model\.zip.*policy\.pth"):
        execute_run(config, run.path)
    assert not marker.exists() and run.state == "trained"


def test_a_poisoned_vecnormalize_pkl_is_refused_naming_the_file(
    trained_runs, tmp_path: Path, capsys
):
    config, source = trained_runs["normalized"]
    marker = tmp_path / "pwned"
    run = _copy_as_trained(source, tmp_path / "run")
    (run.path / VECNORMALIZE_FILE).unlink()
    (run.path / LEGACY_VECNORMALIZE_FILE).write_bytes(pickle.dumps(_Payload(marker)))
    _vouch(run, "model.zip", "training_state.json")
    with pytest.raises(UnsafeFileError, match=r"vecnormalize\.pkl.*--trust"):
        execute_run(config, run.path)
    assert main(["evaluate", str(run.path), "--no-progress"]) == 2
    assert "vecnormalize.pkl" in capsys.readouterr().err
    assert not marker.exists()


def test_a_foreign_model_zip_is_refused_by_evaluate_and_retrained_by_a_sweep(
    trained_runs, tmp_path: Path, capsys
):
    config, source = trained_runs["minigrid"]
    run = _copy_as_trained(source, tmp_path / "run")
    _rewrite_zip(run.model_path, {"extra.txt": b"not ours"})  # TRAINED's digest no longer fits
    assert main(["evaluate", str(run.path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "model.zip" in err and "--trust" in err and run.state == "trained"
    result = execute_run(config, run.path)  # a sweep resuming it: archived, trained again
    assert result["status"] == "completed" and "model.zip" in result["repaired"][0]
    assert (tmp_path / "_aborted").is_dir()


def test_vecnormalize_statistics_round_trip_as_plain_arrays(tmp_path: Path):
    from stable_baselines3.common.vec_env import VecNormalize

    from lrpg.envs import make_vec_env

    venv = VecNormalize(make_vec_env("MountainCarContinuous-v0", n_envs=2, seed=0))
    venv.reset()
    for _ in range(20):
        venv.step(np.stack([venv.action_space.sample() for _ in range(2)]))
    save_vecnormalize(venv, tmp_path / VECNORMALIZE_FILE)
    with np.load(tmp_path / VECNORMALIZE_FILE, allow_pickle=False) as stored:
        assert all(stored[key].dtype != object for key in stored.files)
    loaded = load_vecnormalize(
        tmp_path / VECNORMALIZE_FILE, make_vec_env("MountainCarContinuous-v0", n_envs=1)
    )
    obs = np.array([[0.1, -0.02]], dtype=np.float32)
    np.testing.assert_array_equal(loaded.normalize_obs(obs), venv.normalize_obs(obs))
    assert not loaded.training and not loaded.norm_reward
    (tmp_path / VECNORMALIZE_FILE).write_bytes(b"truncated")
    with pytest.raises(ValueError, match=r"vecnormalize\.npz"):
        load_vecnormalize(tmp_path / VECNORMALIZE_FILE, make_vec_env("MountainCarContinuous-v0"))
