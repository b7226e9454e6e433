"""Checkpoints of a ``--trainer jax`` cell, so that a killed cell resumes where it stopped.

After every compiled call (``CHUNK_UPDATES`` rollouts), :func:`lrpg.experiments.jax_trainer.
train_cell` writes into each run directory of the cell that agent's slice of the training state
(every leaf of :class:`lrpg.jax.onpolicy.TrainState`: parameters, optimiser state, lexicographic
state, environment states, observations, random keys, episode windows and counters) and of the
per-update metrics so far, in the folder layout of :mod:`lrpg.experiments.checkpoint`
(``checkpoint/`` with the ``CHECKPOINT`` marker and the SHA-256 of each file, swapped in
atomically), so that :meth:`RunDir.claim` keeps it (state ``checkpoint``) instead of archiving
the interrupted run:

* ``jax_state.npz``, ``jax_metrics.npz``: the leaves in ``jax.tree.leaves`` order (random key
  arrays as their ``key_data``), ``allow_pickle=False``;
* ``state.json``: ``{"trainer": "jax", "updates_done", "cell_seeds", "num_timesteps",
  "train_seconds"}``, the last the cell's training wall time up to this checkpoint, summed over
  the processes that trained it (so that a cell trained across sessions has a total).

The training step is a pure function of the state, so a cell resumed from ``updates_done``
computes exactly the updates the uninterrupted cell computes (tested). A cell resumes only when
every run it trains has a checkpoint of the same cell (the same seeds, the same update count);
otherwise its runs train from the start.

The runs' checkpoints are written one after another, so a cell killed in between leaves the runs
already written one chunk ahead of the others. Each run therefore keeps its checkpoint before the
latest (``checkpoint.prev/``), and :func:`resume_point` resumes such a cell from the update every
run has, losing one chunk instead of the whole cell.
"""

from __future__ import annotations

import io
import itertools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lrpg.experiments.checkpoint import (
    CHECKPOINT_STATE,
    commit_checkpoint,
    complete_checkpoints,
    start_checkpoint,
)

STATE_FILE = "jax_state.npz"
METRICS_FILE = "jax_metrics.npz"


def _npz(arrays: Sequence[np.ndarray]) -> bytes:
    data = io.BytesIO()
    np.savez(data, **{f"leaf_{i:04d}": np.asarray(a) for i, a in enumerate(arrays)})
    return data.getvalue()


def _leaves(path: Path) -> list[np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return [data[name] for name in sorted(data.files)]


def write_jax_checkpoint(
    run_path: str | Path,
    state_leaves: Sequence[np.ndarray],
    metric_leaves: Sequence[np.ndarray],
    updates_done: int,
    cell_seeds: Sequence[int],
    num_timesteps: int,
    train_seconds: float | None = None,
    trained_on: Sequence[Mapping[str, Any]] | None = None,
) -> Path:
    """Write one agent's checkpoint into ``<run>/checkpoint/`` (key arrays already as data);
    ``train_seconds``: the training wall time so far, ``trained_on``: the machines so far
    (:func:`lrpg.experiments.checkpoint.trained_on_so_far`), each None where unknown."""
    from lrpg.experiments.rundir import atomic_write_bytes, atomic_write_json

    run_path = Path(run_path)
    tmp = start_checkpoint(run_path)
    atomic_write_bytes(tmp / STATE_FILE, _npz(state_leaves))
    atomic_write_bytes(tmp / METRICS_FILE, _npz(metric_leaves))
    atomic_write_json(
        tmp / CHECKPOINT_STATE,
        {
            "trainer": "jax",
            "updates_done": int(updates_done),
            "cell_seeds": [int(s) for s in cell_seeds],
            "num_timesteps": int(num_timesteps),
            "train_seconds": None if train_seconds is None else float(train_seconds),
            "trained_on": None if trained_on is None else [dict(piece) for piece in trained_on],
        },
    )
    return commit_checkpoint(
        run_path,
        [STATE_FILE, METRICS_FILE, CHECKPOINT_STATE],
        int(num_timesteps),
        keep_previous=True,
    )


def _host_leaves(state: Any) -> list[Any]:
    """The leaves of a state on the host, random key arrays as their ``key_data``."""
    import jax

    return [
        np.asarray(jax.random.key_data(leaf) if _is_key(leaf) else leaf)
        for leaf in jax.tree.leaves(state)
    ]


def _is_key(leaf: Any) -> bool:
    import jax

    return jax.dtypes.issubdtype(getattr(leaf, "dtype", None), jax.dtypes.prng_key)


def restored_state(fresh: Any, checkpoints: Sequence[dict[str, Any]]) -> Any:
    """``fresh`` (the cell's initial state) with every leaf replaced by the runs' checkpointed
    slices (:func:`resume_point`), stacked along the seed axis.

    :raises ValueError: when a checkpoint's leaves do not fit the state (another program).
    """
    import jax
    import jax.numpy as jnp

    per_run = [c["state"] for c in checkpoints]
    leaves, treedef = jax.tree.flatten(fresh)
    if any(len(saved) != len(leaves) for saved in per_run):
        raise ValueError("a JAX checkpoint does not match the cell's training state")
    restored = []
    for i, leaf in enumerate(leaves):
        stacked = np.stack([saved[i] for saved in per_run])
        if _is_key(leaf):
            value = jax.random.wrap_key_data(stacked)
            expected = jax.random.key_data(leaf).shape
        else:
            value, expected = jnp.asarray(stacked, dtype=leaf.dtype), leaf.shape
        if stacked.shape != tuple(expected):
            raise ValueError(
                f"a JAX checkpoint's leaf {i} has shape {stacked.shape}, the state {expected}"
            )
        restored.append(value)
    return jax.tree.unflatten(treedef, restored)


def restored_metrics(metrics_tree: Any, checkpoints: Sequence[dict[str, Any]]) -> Any:
    """The metrics so far of a resumed cell, a ``(updates, seeds)`` leading shape per leaf, in
    the structure ``metrics_tree`` (the compiled call's metrics output)."""
    import jax

    stacked = [
        np.stack(leaves, axis=1)
        for leaves in zip(*(c["metrics"] for c in checkpoints), strict=True)
    ]
    return jax.tree.unflatten(metrics_tree, stacked)


def write_cell_checkpoints(
    runs: Sequence[Any],
    seeds: Sequence[int],
    state: Any,
    history: list[Any],
    done: int,
    train_seconds: float | None = None,
    trained_on: Sequence[Mapping[str, Any]] | None = None,
) -> None:
    """Each run's slice of the cell's state and of the metrics so far (``history``, one tree
    per compiled call), after ``done`` updates and ``train_seconds`` of training on the
    machines ``trained_on`` (each None where unknown). The caller holds the runs' locks."""
    import jax

    leaves = _host_leaves(state)
    metrics = [np.concatenate(m) for m in zip(*(jax.tree.leaves(h) for h in history), strict=True)]
    steps = np.asarray(jax.device_get(state.num_timesteps))
    for index, run_dir in enumerate(runs):
        run_dir.check_lock()
        write_jax_checkpoint(
            run_dir.path,
            [leaf[index] for leaf in leaves],
            [m[:, index] for m in metrics],
            done,
            seeds,
            int(steps[index]),
            train_seconds,
            trained_on,
        )


def jax_checkpoint_info(run_path: str | Path, previous: bool = False) -> dict[str, Any] | None:
    """What the run's JAX checkpoint says of itself, without its arrays: ``updates_done``,
    ``cell_seeds``, ``train_seconds`` and ``trained_on`` (each None in a checkpoint written
    before it was recorded); None when it has none (or an SB3 checkpoint). ``previous``: the one
    before the latest instead (``checkpoint.prev/``, or ``checkpoint.old/`` after a swap was
    killed). For asking which cell and update a checkpoint holds without loading its arrays
    (its files are still checked against its ``CHECKPOINT`` marker, as for every read)."""
    found = _find_checkpoint(run_path, previous)
    return None if found is None else found[1]


def read_jax_checkpoint(run_path: str | Path, previous: bool = False) -> dict[str, Any] | None:
    """The run's complete JAX checkpoint: what :func:`jax_checkpoint_info` gives, with
    ``state`` and ``metrics`` (lists of arrays); None when it has none (or an SB3 checkpoint).
    ``previous``: the one before the latest instead."""
    found = _find_checkpoint(run_path, previous)
    if found is None:
        return None
    folder, info = found
    return {
        **info,
        "state": _leaves(folder / STATE_FILE),
        "metrics": _leaves(folder / METRICS_FILE),
    }


def _find_checkpoint(run_path: str | Path, previous: bool) -> tuple[Path, dict[str, Any]] | None:
    """The run's latest (``previous``: second latest) complete JAX checkpoint: its folder and
    its ``state.json`` as :func:`jax_checkpoint_info` gives it."""
    index = 1 if previous else 0
    folder = next(itertools.islice(complete_checkpoints(run_path), index, None), None)
    if folder is None or not (folder / STATE_FILE).is_file():
        return None
    info = json.loads((folder / CHECKPOINT_STATE).read_text())
    if info.get("trainer") != "jax":
        return None
    return folder, {
        "updates_done": int(info["updates_done"]),
        "cell_seeds": [int(s) for s in info["cell_seeds"]],
        "train_seconds": _seconds(info.get("train_seconds")),
        "trained_on": info.get("trained_on"),
    }


def _seconds(value: Any) -> float | None:
    return None if value is None else float(value)


def resume_point(runs: Sequence[Any], seeds: Sequence[int]) -> list[dict[str, Any]] | None:
    """Each run's checkpoint when the cell can resume (every run has one, of this cell's seeds,
    at the same update count), else None.

    When the runs' latest checkpoints differ (the cell was killed while writing them), the cell
    resumes at the earliest of them: the runs that are ahead give their previous checkpoint,
    which must be at that update.
    """
    latest = [read_jax_checkpoint(run.path) for run in runs]
    if any(c is None for c in latest):
        return None
    target = min(c["updates_done"] for c in latest if c is not None)
    checkpoints: list[dict[str, Any]] = []
    for run, checkpoint in zip(runs, latest, strict=True):
        if checkpoint is not None and checkpoint["updates_done"] != target:
            checkpoint = read_jax_checkpoint(run.path, previous=True)
        if checkpoint is None or checkpoint["updates_done"] != target:
            return None
        if checkpoint["cell_seeds"] != list(seeds):
            return None
        checkpoints.append(checkpoint)
    return checkpoints


__all__ = [
    "jax_checkpoint_info",
    "read_jax_checkpoint",
    "restored_metrics",
    "restored_state",
    "resume_point",
    "write_cell_checkpoints",
    "write_jax_checkpoint",
]
