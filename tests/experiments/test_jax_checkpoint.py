"""JAX cell checkpoints (:mod:`lrpg.experiments.jax_checkpoint`): where a cell resumes, above
all when it was killed while its runs' checkpoints were being written one after another.

The checkpoints here are written with made-up leaves (numpy only); the resumption of a real
trained cell is tested end to end in ``test_jax_trainer.py``."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import lrpg.experiments.checkpoint as checkpoint_module
import lrpg.experiments.jax_checkpoint as jax_checkpoint_module
from lrpg.experiments.checkpoint import (
    CHECKPOINT_DIR,
    PREVIOUS_CHECKPOINT_DIR,
    commit_checkpoint,
    latest_checkpoint,
    remove_checkpoints,
    start_checkpoint,
)
from lrpg.experiments.jax_checkpoint import (
    jax_checkpoint_info,
    read_jax_checkpoint,
    resume_point,
    write_jax_checkpoint,
)

SEEDS = [0, 1, 2]


def _runs(root: Path) -> list[SimpleNamespace]:
    runs = [SimpleNamespace(path=root / f"s{seed}") for seed in SEEDS]
    for run in runs:
        run.path.mkdir(parents=True)
    return runs


def _write(run: SimpleNamespace, seed: int, updates: int, seeds: list[int] = SEEDS) -> None:
    """A checkpoint whose leaves say which run and update wrote them."""
    write_jax_checkpoint(
        run.path,
        [np.full(3, 100.0 * seed + updates), np.arange(updates)],
        [np.full((updates, 2), float(seed))],
        updates_done=updates,
        cell_seeds=seeds,
        num_timesteps=256 * updates,
        train_seconds=10.0 * updates,
    )


def _updates(checkpoints: list[dict] | None) -> list[int] | None:
    return None if checkpoints is None else [c["updates_done"] for c in checkpoints]


def test_a_cell_resumes_at_the_update_all_its_runs_wrote(tmp_path):
    runs = _runs(tmp_path)
    for updates in (1, 2):
        for seed, run in zip(SEEDS, runs, strict=True):
            _write(run, seed, updates)
    checkpoints = resume_point(runs, SEEDS)
    assert _updates(checkpoints) == [2, 2, 2]
    for seed, checkpoint in zip(SEEDS, checkpoints, strict=True):
        assert checkpoint["state"][0].tolist() == [100.0 * seed + 2] * 3
        assert checkpoint["metrics"][0].shape == (2, 2)
        assert checkpoint["train_seconds"] == 20.0


def test_a_cell_killed_while_writing_its_checkpoints_resumes_one_chunk_back(tmp_path):
    """Runs s0 and s1 wrote update 2, s2 was killed before it could: all three resume at update
    1, s0 and s1 from their previous checkpoints, with the leaves they had at update 1."""
    runs = _runs(tmp_path)
    for seed, run in zip(SEEDS, runs, strict=True):
        _write(run, seed, 1)
    for seed, run in zip(SEEDS[:2], runs[:2], strict=True):
        _write(run, seed, 2)
    assert read_jax_checkpoint(runs[0].path)["updates_done"] == 2
    checkpoints = resume_point(runs, SEEDS)
    assert _updates(checkpoints) == [1, 1, 1]
    for seed, checkpoint in zip(SEEDS, checkpoints, strict=True):
        assert checkpoint["state"][0].tolist() == [100.0 * seed + 1] * 3
        assert checkpoint["state"][1].tolist() == [0]
        assert checkpoint["metrics"][0].shape == (1, 2)


def test_a_run_killed_inside_its_swap_gives_the_checkpoint_it_replaced(tmp_path):
    """s0 was killed after its new checkpoint (update 3) took ``checkpoint/``'s place and
    before the replaced one (2) became ``checkpoint.prev/`` (still holding 1): the cell resumes
    at 2 from ``checkpoint.old/``. Had the swap stopped before the new one was in place (no
    ``checkpoint/``), ``checkpoint.old/`` is s0's latest and the cell resumes at 2 too."""
    runs = _runs(tmp_path)
    _write(runs[0], 0, 1)
    first = tmp_path / "update-1"
    shutil.copytree(runs[0].path / CHECKPOINT_DIR, first)
    for seed, run in zip(SEEDS, runs, strict=True):
        _write(run, seed, 2)
    _write(runs[0], 0, 3)
    s0 = runs[0].path
    (s0 / PREVIOUS_CHECKPOINT_DIR).rename(s0 / f"{CHECKPOINT_DIR}.old")
    shutil.copytree(first, s0 / PREVIOUS_CHECKPOINT_DIR)
    assert read_jax_checkpoint(s0)["updates_done"] == 3
    assert read_jax_checkpoint(s0, previous=True)["updates_done"] == 2
    checkpoints = resume_point(runs, SEEDS)
    assert _updates(checkpoints) == [2, 2, 2]
    assert checkpoints[0]["state"][0].tolist() == [2.0] * 3

    shutil.rmtree(s0 / CHECKPOINT_DIR)  # killed before the new one was in place
    assert read_jax_checkpoint(s0)["updates_done"] == 2
    assert read_jax_checkpoint(s0, previous=True)["updates_done"] == 1
    assert _updates(resume_point(runs, SEEDS)) == [2, 2, 2]


def test_a_cell_does_not_resume_from_checkpoints_that_share_no_update(tmp_path):
    """Two chunks apart (s0's previous checkpoint is at update 2, the others' latest at 1), a
    run without a checkpoint, or another cell's seeds: the cell trains from the start."""
    runs = _runs(tmp_path / "apart")
    for seed, run in zip(SEEDS, runs, strict=True):
        _write(run, seed, 1)
    _write(runs[0], 0, 2)
    _write(runs[0], 0, 3)
    assert resume_point(runs, SEEDS) is None

    missing = _runs(tmp_path / "missing")
    for seed, run in zip(SEEDS[:2], missing[:2], strict=True):
        _write(run, seed, 1)
    assert resume_point(missing, SEEDS) is None

    other = _runs(tmp_path / "other")
    for seed, run in zip(SEEDS, other, strict=True):
        _write(run, seed, 1, seeds=[0, 1, 5])
    assert resume_point(other, SEEDS) is None
    # the runs behind hold another cell's checkpoint: the previous one must be this cell's too
    behind = _runs(tmp_path / "behind")
    for seed, run in zip(SEEDS, behind, strict=True):
        _write(run, seed, 1, seeds=[0, 1, 5] if seed == 2 else SEEDS)
    _write(behind[0], 0, 2)
    assert resume_point(behind, SEEDS) is None


def test_a_damaged_checkpoint_is_not_resumed_from(tmp_path):
    """A previous checkpoint whose file does not match its marker is not used; nor is a
    previous one standing alone, without a latest (the run then has no checkpoint, as
    :func:`lrpg.experiments.checkpoint.latest_checkpoint` says)."""
    runs = _runs(tmp_path)
    for seed, run in zip(SEEDS, runs, strict=True):
        _write(run, seed, 1)
    _write(runs[0], 0, 2)
    (runs[0].path / PREVIOUS_CHECKPOINT_DIR / "jax_state.npz").write_bytes(b"not the file")
    assert read_jax_checkpoint(runs[0].path, previous=True) is None
    assert resume_point(runs, SEEDS) is None

    _write(runs[1], 1, 2)
    (runs[1].path / CHECKPOINT_DIR / "jax_state.npz").write_bytes(b"not the file")
    assert latest_checkpoint(runs[1].path) is None
    assert read_jax_checkpoint(runs[1].path) is None
    assert read_jax_checkpoint(runs[1].path, previous=True) is None


def test_the_latest_checkpoint_is_found_without_reading_the_previous_one(tmp_path, monkeypatch):
    """Asking for the latest checkpoint hashes only the folder it returns: the previous one is
    verified only when it is asked for (resuming a killed cell)."""
    (run,) = _runs(tmp_path)[:1]
    _write(run, 0, 1)
    _write(run, 0, 2)
    hashed: list[str] = []
    real_digest = checkpoint_module.file_digest

    def recording_digest(path):
        hashed.append(Path(path).parent.name)
        return real_digest(path)

    monkeypatch.setattr(checkpoint_module, "file_digest", recording_digest)
    assert latest_checkpoint(run.path) == run.path / CHECKPOINT_DIR
    assert read_jax_checkpoint(run.path)["updates_done"] == 2
    assert hashed and set(hashed) == {CHECKPOINT_DIR}
    assert read_jax_checkpoint(run.path, previous=True)["updates_done"] == 1
    assert PREVIOUS_CHECKPOINT_DIR in hashed


def test_a_checkpoints_info_is_its_record_without_its_arrays(tmp_path, monkeypatch):
    """jax_checkpoint_info gives what read_jax_checkpoint gives but the arrays, latest and
    previous, without opening the arrays' files; None where read_jax_checkpoint finds none."""
    runs = _runs(tmp_path)
    _write(runs[0], 0, 1)
    _write(runs[0], 0, 2)

    def no_arrays(path):
        raise AssertionError(f"{path} was loaded")

    for previous, updates in ((False, 2), (True, 1)):
        full = read_jax_checkpoint(runs[0].path, previous=previous)
        record = {k: v for k, v in full.items() if k not in ("state", "metrics")}
        assert record == {
            "updates_done": updates,
            "cell_seeds": SEEDS,
            "train_seconds": 10.0 * updates,
            "trained_on": None,
        }
        with monkeypatch.context() as patched:
            patched.setattr(jax_checkpoint_module, "_leaves", no_arrays)
            assert jax_checkpoint_info(runs[0].path, previous=previous) == record
    assert jax_checkpoint_info(runs[1].path) is None  # no checkpoint
    _write(runs[1], 1, 1)
    assert jax_checkpoint_info(runs[1].path, previous=True) is None  # nothing before the first
    (runs[1].path / CHECKPOINT_DIR / "jax_state.npz").write_bytes(b"not the file")
    assert jax_checkpoint_info(runs[1].path) is None  # damaged


def test_only_jax_checkpoints_keep_the_previous_one_and_removal_takes_it(tmp_path):
    run = tmp_path / "sb3"
    run.mkdir()
    for steps in (1, 2):
        folder = start_checkpoint(run)
        (folder / "state.json").write_text("{}")
        commit_checkpoint(run, ["state.json"], steps)
    assert (run / CHECKPOINT_DIR).is_dir() and not (run / PREVIOUS_CHECKPOINT_DIR).exists()

    (jax_run,) = _runs(tmp_path / "jax")[:1]
    _write(jax_run, 0, 1)
    assert not (jax_run.path / PREVIOUS_CHECKPOINT_DIR).exists()  # nothing before the first
    _write(jax_run, 0, 2)
    assert read_jax_checkpoint(jax_run.path, previous=True)["updates_done"] == 1
    remove_checkpoints(jax_run.path)
    assert sorted(p.name for p in jax_run.path.iterdir()) == []
