"""Periodic checkpoints of a run, and resuming a killed run from the last one, exactly.

A checkpoint is taken at a rollout boundary: right after ``train()`` returns, before the next
``collect_rollouts``. Nothing of SB3's learning loop is in flight there (the rollout buffer is
refilled from scratch, gSDE noise is redrawn at the start of the next rollout), so a run resumed
from it with ``learn(total - num_timesteps, reset_num_timesteps=False)`` takes exactly the steps
the uninterrupted run takes, provided everything below is restored:

* the weights and the optimisers' state (``model.zip``, read back with
  ``torch.load(weights_only=True)``, :func:`lrpg.experiments.artifacts.load_weights`);
* the counters, the lexicographic state, SB3's episode buffers (K1 is read from
  ``ep_info_buffer``), the logger's pending values and every random generator: Python's,
  numpy's, torch's (CPU and CUDA), the model's ``_lrpg_generator`` (the kernel's noise) and its
  action space's (``state.json``);
* ``_last_obs``, ``_last_episode_starts`` (and SAC's ``_last_original_obs``) and, for SAC, the
  filled part of the replay buffer (``arrays.npz``, ``allow_pickle=False``);
* the environments: the VecEnv wrappers' state (VecNormalize's statistics and running returns,
  DummyVecEnv's pending reset seeds) and each copy's wrappers and simulator, as a plain-data
  snapshot (:func:`encode`) in ``envs.json``;
* ``progress.csv`` and the Monitor CSVs as they were (``logs/``), so that the learning curves
  continue where they stopped.

Nothing is unpickled. The environment snapshot is a JSON tree of numbers, strings, lists, dicts,
numpy arrays (dtype and bytes), numpy generators (their ``bit_generator.state``) and objects of
an allow-list of plain-data classes (MiniGrid's grid and world objects, SB3's
``RunningMeanStd``), rebuilt with ``cls.__new__`` and their attributes. A simulator holding any
other object (LunarLander's and BipedalWalker's Box2D worlds) is rebuilt instead by replaying
its current episode: the training environments carry an
:class:`~lrpg.experiments.replay.EpisodeReplay` that records how the episode was reset and the
actions since, and the resume resets a fresh copy the same way and takes the same actions
(exact: LunarLander rebuilds its whole state at each reset, and BipedalWalker, which keeps one
Box2D world across episodes, runs each training episode in a new copy of the environment;
``state.json`` lists the replayed simulators as ``envs_replayed``; its ``train_seconds`` is the
training wall time up to the checkpoint, summed over the processes that trained the run). Only
an environment with neither (not built by the experiments) is reset at the resume (seeded from
the run's seed and the step count): the continuation is then a correct run, not the
uninterrupted one, and ``state.json`` says so (``envs_restored: false``).

The ``CHECKPOINT`` marker is written last and records the SHA-256 of every file; a checkpoint
whose files do not match it is ignored (the run then starts afresh, as before checkpoints
existed). A checkpoint is written to ``checkpoint.tmp/`` and swapped into ``checkpoint/``
(the previous one kept as ``checkpoint.old/`` until the swap is complete; a JAX cell's runs
keep it as ``checkpoint.prev/``, :mod:`lrpg.experiments.jax_checkpoint`).
"""

from __future__ import annotations

import base64
import contextlib
import importlib
import json
import os
import random
import shutil
import time
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lrpg.experiments.artifacts import apply_training_state, file_digest, training_state
from lrpg.experiments.replay import replay_layer

CHECKPOINT_DIR = "checkpoint"
#: the checkpoint before the latest, where one is kept (``commit_checkpoint(keep_previous=True)``)
PREVIOUS_CHECKPOINT_DIR = "checkpoint.prev"
CHECKPOINT_MARKER = "CHECKPOINT"
#: the default of ``hyperparams.checkpoint_fraction``: a checkpoint at least every 10% of steps
DEFAULT_CHECKPOINT_FRACTION = 0.1
#: files of a checkpoint (``logs/`` holds copies of progress.csv and monitor/*.csv besides)
CHECKPOINT_MODEL = "model.zip"
CHECKPOINT_STATE = "state.json"
CHECKPOINT_ARRAYS = "arrays.npz"
CHECKPOINT_ENVS = "envs.json"
CHECKPOINT_LOGS = "logs"

#: modules whose classes the environment snapshot may rebuild (plain data, no behaviour on
#: construction: ``cls.__new__(cls)`` and the stored attributes)
ALLOWED_MODULES: tuple[str, ...] = (
    "minigrid.core.grid",
    "minigrid.core.world_object",
    "stable_baselines3.common.running_mean_std",
)
#: numpy bit generators a snapshot may rebuild
BIT_GENERATORS: tuple[str, ...] = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")
#: attributes that are configuration, identical in an environment rebuilt from the config (or
#: rewritten before they are read, DummyVecEnv's step buffers), and never snapshot
STATIC_ATTRIBUTES: frozenset[str] = frozenset(
    {
        "env",
        "venv",
        "envs",
        "observation_space",
        "action_space",
        "_observation_space",
        "_action_space",
        "spec",
        "_spec",
        "_cached_spec",
        "metadata",
        "_metadata",
        "class_attributes",
        "render_mode",
        "results_writer",
        "_saved_kwargs",
        "_ezpickle_args",
        "_ezpickle_kwargs",
        "mission_space",
        "window",
        "clock",
        "screen",
        "buf_obs",
        "buf_dones",
        "buf_rews",
        "buf_infos",
        "keys",
        "actions",
    }
)


class NotSnapshotable(ValueError):
    """An environment holds state that the plain-data snapshot cannot represent."""


# ----------------------------------------------------------------------------------------------
# plain-data encoding (JSON) of environment state
# ----------------------------------------------------------------------------------------------
def encode(value: Any, memo: dict[int, int] | None = None, where: str = "state") -> Any:
    """``value`` as a JSON tree; shared objects are stored once and referenced (``__ref__``).

    :raises NotSnapshotable: naming the attribute path of a value of another type.
    """
    memo = {} if memo is None else memo
    if value is None or isinstance(value, (bool, int, float, str)):
        if isinstance(value, float) and not np.isfinite(value):
            return {"__float__": repr(value)}
        return value
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biufc":
            raise NotSnapshotable(f"{where}: an array of dtype {value.dtype}")
        data = np.ascontiguousarray(value)
        return {
            "__array__": data.dtype.str,
            "shape": list(data.shape),
            "data": base64.b64encode(data.tobytes()).decode("ascii"),
        }
    if isinstance(value, np.generic):
        return {"__scalar__": value.dtype.str, "value": encode(value.item(), memo, where)}
    if isinstance(value, np.random.Generator):
        name = type(value.bit_generator).__name__
        if name not in BIT_GENERATORS:
            raise NotSnapshotable(f"{where}: a numpy generator on {name}")
        return {"__generator__": name, "state": value.bit_generator.state}
    if isinstance(value, (list, tuple, deque)):
        kind = {list: "__list__", tuple: "__tuple__"}.get(type(value), "__deque__")
        items = [encode(item, memo, f"{where}[{i}]") for i, item in enumerate(value)]
        if kind == "__deque__":
            return {kind: items, "maxlen": value.maxlen}
        return {kind: items}
    if isinstance(value, dict):
        if all(isinstance(key, str) for key in value):
            return {"__dict__": {k: encode(v, memo, f"{where}.{k}") for k, v in value.items()}}
        return {
            "__items__": [
                [encode(k, memo, where), encode(v, memo, f"{where}[{k!r}]")]
                for k, v in value.items()
            ]
        }
    cls = type(value)
    if cls.__module__ in ALLOWED_MODULES and hasattr(value, "__dict__"):
        if id(value) in memo:
            return {"__ref__": memo[id(value)]}
        memo[id(value)] = len(memo)
        return {
            "__object__": f"{cls.__module__}:{cls.__qualname__}",
            "id": memo[id(value)],
            "state": {k: encode(v, memo, f"{where}.{k}") for k, v in vars(value).items()},
        }
    raise NotSnapshotable(f"{where}: a {cls.__module__}.{cls.__qualname__}")


def decode(tree: Any, memo: dict[int, Any] | None = None) -> Any:
    """The value :func:`encode` encoded; only allow-listed classes are instantiated.

    :raises ValueError: an unknown tag, a class outside :data:`ALLOWED_MODULES`, a bad array.
    """
    memo = {} if memo is None else memo
    if tree is None or isinstance(tree, (bool, int, float, str)):
        return tree
    if isinstance(tree, list):
        raise ValueError(f"untagged list in a snapshot: {tree[:3]!r}")
    if not isinstance(tree, dict) or len(tree) == 0:
        raise ValueError(f"not a snapshot node: {tree!r}")
    if "__float__" in tree:
        return float(tree["__float__"])
    if "__array__" in tree:
        dtype = np.dtype(tree["__array__"])
        if dtype.kind not in "biufc":
            raise ValueError(f"array of dtype {dtype} in a snapshot")
        raw = base64.b64decode(tree["data"], validate=True)
        return np.frombuffer(raw, dtype=dtype).reshape(tree["shape"]).copy()
    if "__scalar__" in tree:
        return np.dtype(tree["__scalar__"]).type(decode(tree["value"], memo))
    if "__generator__" in tree:
        name = tree["__generator__"]
        if name not in BIT_GENERATORS:
            raise ValueError(f"numpy bit generator {name!r}; expected one of {BIT_GENERATORS}")
        bit_generator = getattr(np.random, name)()
        bit_generator.state = tree["state"]
        return np.random.Generator(bit_generator)
    for kind, build in (("__list__", list), ("__tuple__", tuple)):
        if kind in tree:
            return build(decode(item, memo) for item in tree[kind])
    if "__deque__" in tree:
        return deque((decode(item, memo) for item in tree["__deque__"]), maxlen=tree["maxlen"])
    if "__dict__" in tree:
        return {key: decode(value, memo) for key, value in tree["__dict__"].items()}
    if "__items__" in tree:
        return {decode(k, memo): decode(v, memo) for k, v in tree["__items__"]}
    if "__ref__" in tree:
        return memo[tree["__ref__"]]
    if "__object__" in tree:
        module, _, qualname = str(tree["__object__"]).partition(":")
        if module not in ALLOWED_MODULES:
            raise ValueError(
                f"class {tree['__object__']!r} in a snapshot; only classes of {ALLOWED_MODULES} "
                "are rebuilt"
            )
        cls = getattr(importlib.import_module(module), qualname, None)
        if not isinstance(cls, type) or cls.__module__ != module:
            raise ValueError(f"{tree['__object__']!r} is not a class of {module}")
        obj = cls.__new__(cls)
        memo[tree["id"]] = obj
        obj.__dict__.update({k: decode(v, memo) for k, v in tree["state"].items()})
        return obj
    raise ValueError(f"unknown snapshot node with keys {sorted(tree)}")


def _layer_state(layer: Any, where: str, memo: dict[int, int]) -> dict[str, Any]:
    """One wrapper's (or simulator's) mutable attributes, encoded."""
    import gymnasium as gym

    state = {}
    for key, value in vars(layer).items():
        if key in STATIC_ATTRIBUTES or isinstance(value, (type, gym.Space)) or callable(value):
            continue
        state[key] = encode(value, memo, f"{where}.{key}")
    return state


def _chain(env: Any) -> list[Any]:
    """A gymnasium environment's wrappers, outermost first, down to the simulator."""
    layers = [env]
    while hasattr(layers[-1], "env"):
        layers.append(layers[-1].env)
    return layers


def _vec_chain(venv: Any) -> list[Any]:
    """A VecEnv's wrappers, outermost first, down to the DummyVecEnv."""
    layers = [venv]
    while hasattr(layers[-1], "venv"):
        layers.append(layers[-1].venv)
    if not hasattr(layers[-1], "envs"):
        raise NotSnapshotable(
            f"{type(layers[-1]).__name__} keeps its environments in other processes; only "
            "DummyVecEnv training environments are checkpointed"
        )
    return layers


def _names(layers: list[Any]) -> list[str]:
    return [f"{type(layer).__module__}.{type(layer).__qualname__}" for layer in layers]


def snapshot_vec_env(venv: Any) -> dict[str, Any]:
    """The state of a training VecEnv and of each environment in it, as plain data.

    An environment whose state cannot be represented gets ``None`` (and the reason) instead.
    """
    layers = _vec_chain(venv)
    vec = [_layer_state(layer, type(layer).__name__, {}) for layer in layers]
    envs: list[Any] = []
    reasons: list[str | None] = []
    for i, env in enumerate(layers[-1].envs):
        chain = _chain(env)
        try:
            memo: dict[int, int] = {}
            envs.append(
                {
                    "classes": _names(chain),
                    "layers": [_layer_state(layer, f"envs[{i}]", memo) for layer in chain],
                }
            )
            reasons.append(None)
        except NotSnapshotable as error:
            replay = replay_layer(chain)
            if replay is None:
                envs.append(None)
                reasons.append(str(error))
                continue
            # the wrappers down to the EpisodeReplay as data; below it, rebuilt by replaying
            memo = {}
            outer = chain[: replay + 1]
            envs.append(
                {
                    "classes": _names(chain),
                    "layers": [_layer_state(layer, f"envs[{i}]", memo) for layer in outer],
                    "replayed": True,
                }
            )
            reasons.append(None)
    return {"vec_classes": _names(layers), "vec": vec, "envs": envs, "not_restored": reasons}


def restore_vec_env(venv: Any, snapshot: Mapping[str, Any], where: str) -> bool:
    """Put a :func:`snapshot_vec_env` back into a VecEnv built from the same config.

    :returns: whether every environment was restored (False: some are reset by the caller).
    :raises ValueError: naming ``where``, when the snapshot does not fit ``venv``.
    """
    layers = _vec_chain(venv)
    if _names(layers) != snapshot["vec_classes"] or len(layers[-1].envs) != len(snapshot["envs"]):
        raise ValueError(
            f"{where}: the checkpoint's environments ({snapshot['vec_classes']}, "
            f"{len(snapshot['envs'])} copies) are not this run's ({_names(layers)}, "
            f"{len(layers[-1].envs)})"
        )
    for layer, state in zip(layers, snapshot["vec"], strict=True):
        vars(layer).update({key: decode(value) for key, value in state.items()})
    complete = True
    for env, stored in zip(layers[-1].envs, snapshot["envs"], strict=True):
        if stored is None:
            complete = False
            continue
        chain = _chain(env)
        if _names(chain) != stored["classes"]:
            raise ValueError(
                f"{where}: an environment's wrappers {stored['classes']} are not this run's "
                f"{_names(chain)}"
            )
        memo: dict[int, Any] = {}
        replayed = stored.get("replayed", False)
        outer = chain[: len(stored["layers"])] if replayed else chain
        for layer, state in zip(outer, stored["layers"], strict=True):
            vars(layer).update({key: decode(value, memo) for key, value in state.items()})
        if replayed:
            outer[-1].replay()
    return complete


# ----------------------------------------------------------------------------------------------
# random generators
# ----------------------------------------------------------------------------------------------
def _bytes(tensor: Any) -> str:
    return base64.b64encode(tensor.cpu().numpy().tobytes()).decode("ascii")


def _tensor(text: str) -> Any:
    import torch

    return torch.from_numpy(np.frombuffer(base64.b64decode(text), dtype=np.uint8).copy())


def rng_state(model: Any) -> dict[str, Any]:
    """Every generator a training step draws from, as JSON data."""
    import torch

    version, internal, gauss = random.getstate()
    name, keys, pos, has_gauss, cached = np.random.get_state()
    state: dict[str, Any] = {
        "python": [version, list(internal), gauss],
        "numpy": [name, keys.tolist(), int(pos), int(has_gauss), float(cached)],
        "torch": _bytes(torch.get_rng_state()),
        "cuda": [_bytes(s) for s in torch.cuda.get_rng_state_all()]
        if torch.cuda.is_available() and torch.cuda.is_initialized()
        else [],
    }
    generator = getattr(model, "_lrpg_generator", None)
    if generator is not None:
        state["lrpg_generator"] = _bytes(generator.get_state())
    space_rng = getattr(model.action_space, "_np_random", None)
    if space_rng is not None:
        state["action_space"] = encode(space_rng)
    return state


def restore_rng_state(model: Any, state: Mapping[str, Any]) -> None:
    """Put :func:`rng_state` back (after the model was built: building draws from them)."""
    import torch

    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(_tensor(state["torch"]))
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([_tensor(s) for s in state["cuda"]])
    if "lrpg_generator" in state and hasattr(model, "_lrpg_generator"):
        model._lrpg_generator.set_state(_tensor(state["lrpg_generator"]))
    if "action_space" in state:
        model.action_space._np_random = decode(state["action_space"])


# ----------------------------------------------------------------------------------------------
# writing and reading a checkpoint
# ----------------------------------------------------------------------------------------------
def _number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _logger_state(model: Any) -> dict[str, Any]:
    """The values recorded since the last dump (``train/*`` of the last update), plain numbers."""
    logger = model.logger
    values = {k: encode(v) for k, v in logger.name_to_value.items() if _number(v)}
    excluded = {
        k: list(v) if isinstance(v, tuple) else v
        for k, v in logger.name_to_excluded.items()
        if k in values
    }
    counts = {k: int(v) for k, v in logger.name_to_count.items() if k in values}
    return {"values": values, "excluded": excluded, "counts": counts}


def _log_files(run_path: Path) -> list[str]:
    """The run's CSV logs that a resumed run continues: progress.csv, curves.csv and
    monitor/*.csv."""
    from lrpg.experiments.curves import CURVES_FILE
    from lrpg.experiments.rundir import MONITOR_DIR, PROGRESS_FILE

    names = [name for name in (PROGRESS_FILE, CURVES_FILE) if (run_path / name).is_file()]
    monitor = run_path / MONITOR_DIR
    if monitor.is_dir():
        names += sorted(f"{MONITOR_DIR}/{p.name}" for p in monitor.glob("*.csv"))
    return names


def write_checkpoint(
    model: Any,
    run_path: str | os.PathLike[str],
    train_seconds: float | None = None,
    trained_on: Sequence[Mapping[str, Any]] | None = None,
) -> Path:
    """Write a checkpoint of ``model`` (at a rollout boundary) into ``<run>/checkpoint/``;
    ``train_seconds``: the training wall time so far, None where unknown; ``trained_on``: the
    machines that trained it so far (:func:`trained_on_so_far`), None where unknown."""
    from lrpg.experiments.rundir import atomic_write_bytes, atomic_write_json

    run_path = Path(run_path)
    tmp = start_checkpoint(run_path)
    wrapped_train = model.__dict__.pop("train", None)  # the Checkpointer's hook: not saved
    try:
        model.save(tmp / CHECKPOINT_MODEL)
    finally:
        if wrapped_train is not None:
            model.train = wrapped_train
    env_snapshot = snapshot_vec_env(model.get_env())
    arrays: dict[str, np.ndarray] = {
        "last_obs": np.asarray(model._last_obs),
        "last_episode_starts": np.asarray(model._last_episode_starts),
    }
    if getattr(model, "_last_original_obs", None) is not None:
        arrays["last_original_obs"] = np.asarray(model._last_original_obs)
    buffer = getattr(model, "replay_buffer", None)
    if buffer is not None:
        filled = buffer.buffer_size if buffer.full else buffer.pos
        for name in ("observations", "next_observations", "actions", "rewards", "dones"):
            if getattr(buffer, name, None) is not None:
                arrays[f"replay_{name}"] = getattr(buffer, name)[:filled]
        if getattr(buffer, "timeouts", None) is not None:
            arrays["replay_timeouts"] = buffer.timeouts[:filled]
    import io

    data = io.BytesIO()
    np.savez(data, **arrays)
    atomic_write_bytes(tmp / CHECKPOINT_ARRAYS, data.getvalue())
    atomic_write_json(tmp / CHECKPOINT_ENVS, env_snapshot)
    logs = _log_files(run_path)
    for name in logs:
        (tmp / CHECKPOINT_LOGS / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run_path / name, tmp / CHECKPOINT_LOGS / name)
    last_episode = getattr(model, "_lrpg_last_episode", None)
    state = {
        "training": training_state(model),
        "episode_num": int(getattr(model, "_episode_num", 0)),
        "ep_info_buffer": encode(model.ep_info_buffer),
        "ep_success_buffer": encode(model.ep_success_buffer),
        "lrpg_last_episode_is_latest": bool(
            model.ep_info_buffer and last_episode is model.ep_info_buffer[-1]
        ),
        "replay_buffer": None
        if buffer is None
        else {"pos": int(buffer.pos), "full": bool(buffer.full)},
        "rng": rng_state(model),
        "logger": _logger_state(model),
        "logs": logs,
        "envs_restored": all(env is not None for env in env_snapshot["envs"]),
        "envs_not_restored_because": sorted({r for r in env_snapshot["not_restored"] if r}),
        # simulators rebuilt by replaying their episode (exact where the simulator rebuilds its
        # whole state at each reset, as LunarLander does; see lrpg.experiments.replay)
        "envs_replayed": sorted(
            {env["classes"][-1] for env in env_snapshot["envs"] if env and env.get("replayed")}
        ),
        "train_seconds": None if train_seconds is None else float(train_seconds),
        "trained_on": None if trained_on is None else [dict(piece) for piece in trained_on],
    }
    atomic_write_json(tmp / CHECKPOINT_STATE, state)
    files = [CHECKPOINT_MODEL, CHECKPOINT_ARRAYS, CHECKPOINT_ENVS, CHECKPOINT_STATE]
    files += [f"{CHECKPOINT_LOGS}/{name}" for name in logs]
    return commit_checkpoint(run_path, files, int(model.num_timesteps))


def start_checkpoint(run_path: Path) -> Path:
    """A fresh, empty ``<run>/checkpoint.tmp/`` to write a checkpoint's files into."""
    tmp = run_path / f"{CHECKPOINT_DIR}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    return tmp


def commit_checkpoint(
    run_path: Path, files: list[str], num_timesteps: int, keep_previous: bool = False
) -> Path:
    """Seal ``checkpoint.tmp/`` (its ``files`` written) with the ``CHECKPOINT`` marker and swap it
    into ``checkpoint/``, the previous one kept as ``checkpoint.old/`` until the swap is done.

    ``keep_previous``: keep the replaced checkpoint as ``checkpoint.prev/`` (the JAX trainer's,
    so that a cell killed while its runs' checkpoints were being written can resume all of them
    at the update they share; :func:`lrpg.experiments.jax_checkpoint.resume_point`).
    """
    from lrpg.experiments.rundir import atomic_write_json, fsync_dir

    final = run_path / CHECKPOINT_DIR
    tmp = run_path / f"{CHECKPOINT_DIR}.tmp"
    old = run_path / f"{CHECKPOINT_DIR}.old"
    atomic_write_json(
        tmp / CHECKPOINT_MARKER,
        {
            "num_timesteps": int(num_timesteps),
            "files": {name: file_digest(tmp / name) for name in files},
        },
    )
    fsync_dir(tmp)
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    fsync_dir(run_path)
    if keep_previous and old.is_dir():
        previous = run_path / PREVIOUS_CHECKPOINT_DIR
        shutil.rmtree(previous, ignore_errors=True)
        os.replace(old, previous)
        fsync_dir(run_path)
    shutil.rmtree(old, ignore_errors=True)
    return final


def checkpoint_problems(path: str | os.PathLike[str]) -> list[str]:
    """What is wrong with a checkpoint folder (empty: complete and matching its marker)."""
    path = Path(path)
    try:
        marker = json.loads((path / CHECKPOINT_MARKER).read_text())
        files = marker["files"]
        if not isinstance(files, dict) or not isinstance(marker["num_timesteps"], int):
            raise ValueError("not a checkpoint marker")
    except (OSError, ValueError, KeyError, TypeError) as error:
        return [f"{CHECKPOINT_MARKER} is missing or unreadable ({error})"]
    problems = []
    for name, digest in sorted(files.items()):
        target = path / name
        if ".." in Path(name).parts or not target.is_file():
            problems.append(f"{name} is missing")
        elif file_digest(target) != digest:
            problems.append(f"{name} does not match the SHA-256 in {CHECKPOINT_MARKER}")
    return problems


def complete_checkpoints(run_path: str | os.PathLike[str]) -> Iterator[Path]:
    """The run's complete checkpoint folders, newest first, each verified (its files' SHA-256
    against its marker) only when the caller asks for it: ``checkpoint/``, then
    ``checkpoint.old/`` (there only while a swap is in progress, or was killed in it: the one
    ``checkpoint/`` replaced, or the latest if the new one is not in place yet), then
    ``checkpoint.prev/`` (where kept); none when neither of the first two is complete.

    Lazy so that a caller wanting only the latest (:func:`latest_checkpoint`) does not hash the
    previous one too."""
    names = (CHECKPOINT_DIR, f"{CHECKPOINT_DIR}.old", PREVIOUS_CHECKPOINT_DIR)
    found_latest = False
    for folder in (Path(run_path) / name for name in names):
        if not folder.is_dir() or checkpoint_problems(folder):
            continue
        if not found_latest and folder.name == PREVIOUS_CHECKPOINT_DIR:
            return  # a previous checkpoint serves only beside a latest one
        found_latest = True
        yield folder


def latest_checkpoint(run_path: str | os.PathLike[str]) -> Path | None:
    """The run's complete checkpoint (``checkpoint/``, else ``checkpoint.old/`` when a swap was
    interrupted), or None; the older folders are not read."""
    return next(complete_checkpoints(run_path), None)


def remove_checkpoints(run_path: str | os.PathLike[str]) -> None:
    """Delete the run's checkpoints (once the trained model is in place and marked)."""
    for name in (
        CHECKPOINT_DIR,
        f"{CHECKPOINT_DIR}.old",
        f"{CHECKPOINT_DIR}.tmp",
        PREVIOUS_CHECKPOINT_DIR,
    ):
        shutil.rmtree(Path(run_path) / name, ignore_errors=True)


def restore_logs(checkpoint: Path, run_path: Path, model: Any) -> None:
    """Give a resumed run's progress.csv and Monitor CSVs the content they had at the
    checkpoint; the writers (already open, truncated) append from there."""
    from stable_baselines3.common.logger import CSVOutputFormat

    from lrpg.experiments.rundir import PROGRESS_FILE, atomic_write_bytes

    state = json.loads((checkpoint / CHECKPOINT_STATE).read_text())
    saved = {name: (checkpoint / CHECKPOINT_LOGS / name).read_text() for name in state["logs"]}
    if PROGRESS_FILE in saved:
        for output in model.logger.output_formats:
            if isinstance(output, CSVOutputFormat):
                text = saved[PROGRESS_FILE]
                output.file.seek(0)
                output.file.truncate()
                output.file.write(text)
                output.file.flush()
                header = text.split("\n", 1)[0]
                output.keys = header.split(",") if header else []
    from lrpg.experiments.curves import CURVES_FILE

    if CURVES_FILE in saved:  # appended to by CurveEvaluator, which opens it each time
        atomic_write_bytes(run_path / CURVES_FILE, saved[CURVES_FILE].encode("utf-8"))
    else:
        (run_path / CURVES_FILE).unlink(missing_ok=True)
    for env in _vec_chain(model.get_env())[-1].envs:
        monitor = next((layer for layer in _chain(env) if hasattr(layer, "results_writer")), None)
        writer = getattr(monitor, "results_writer", None)
        if writer is None:
            continue
        name = os.path.relpath(writer.file_handler.name, run_path)
        if name in saved:
            writer.file_handler.seek(0)
            writer.file_handler.truncate()
            writer.file_handler.write(saved[name])
            writer.file_handler.flush()


def train_seconds_so_far(earlier_seconds: float | None, started: float) -> float | None:
    """A run's training wall time so far: ``earlier_seconds`` (the processes before this one)
    plus this process's since ``started`` (a ``time.perf_counter()`` reading); None when the
    earlier time is unknown (a resume from a checkpoint that predates the record)."""
    if earlier_seconds is None:
        return None
    return earlier_seconds + time.perf_counter() - started


def checkpoint_train_seconds(checkpoint: str | os.PathLike[str]) -> float | None:
    """The training wall time a checkpoint (SB3's or JAX's) records, summed over the processes
    that trained the run up to it; None for a checkpoint written before it was recorded.

    :raises ValueError: when its ``state.json`` cannot be read.
    """
    seconds = _checkpoint_state(checkpoint).get("train_seconds")
    return None if seconds is None else float(seconds)


def _checkpoint_state(checkpoint: str | os.PathLike[str]) -> dict[str, Any]:
    """A checkpoint's ``state.json``; :raises ValueError: when it cannot be read."""
    path = Path(checkpoint) / CHECKPOINT_STATE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{str(path)!r}: unreadable checkpoint state ({error})") from None


def trained_on_so_far(
    earlier: Sequence[Mapping[str, Any]] | None, from_step: int
) -> list[dict[str, Any]]:
    """The machines that trained a run, in pieces ``{"from_step": the first step it trained,
    "machine": rundir.machine_description()}``: the ``earlier`` pieces (the processes before
    this one: empty for a fresh run; None when it resumed from a checkpoint that predates the
    record, so that steps 0 to ``from_step`` read ``"machine": None``, unknown), then this
    process's from ``from_step``, unless it is the same machine as the last piece's.

    Float results differ between CPUs (instruction sets), so a run resumed on another machine
    type is reproducible only piece by piece: the ``TRAINED`` marker says which.
    """
    from lrpg.experiments.rundir import machine_description

    here = machine_description()
    if earlier is None:
        pieces = [{"from_step": 0, "machine": None}] if from_step > 0 else []
    else:
        pieces = [dict(piece) for piece in earlier]
    if pieces and pieces[-1]["machine"] == here:
        return pieces
    return [*pieces, {"from_step": int(from_step), "machine": here}]


def checkpoint_trained_on(checkpoint: str | os.PathLike[str]) -> list[dict[str, Any]] | None:
    """The machines a checkpoint (SB3's or JAX's) records as having trained the run up to it
    (:func:`trained_on_so_far`); None for a checkpoint written before they were recorded.

    :raises ValueError: when its ``state.json`` cannot be read.
    """
    pieces = _checkpoint_state(checkpoint).get("trained_on")
    return None if pieces is None else [dict(piece) for piece in pieces]


def load_checkpoint(model: Any, checkpoint: str | os.PathLike[str], seed: int) -> int:
    """Restore a checkpoint into ``model`` (built from the run's config on its training env).

    :returns: the step count to resume from.
    :raises ValueError: naming the file that cannot be read or does not fit the model.
    """
    from lrpg.experiments.artifacts import load_weights

    checkpoint = Path(checkpoint)
    state_path = checkpoint / CHECKPOINT_STATE
    try:
        state = json.loads(state_path.read_text())
        envs = json.loads((checkpoint / CHECKPOINT_ENVS).read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{str(checkpoint)!r}: unreadable checkpoint ({error})") from None
    load_weights(model, checkpoint / CHECKPOINT_MODEL)
    apply_training_state(model, state["training"], state_path)
    model._episode_num = state["episode_num"]
    try:
        with np.load(checkpoint / CHECKPOINT_ARRAYS, allow_pickle=False) as stored:
            arrays = {key: stored[key] for key in stored.files}
        model.ep_info_buffer = decode(state["ep_info_buffer"])
        model.ep_success_buffer = decode(state["ep_success_buffer"])
    except (OSError, ValueError, KeyError) as error:
        raise ValueError(f"{str(checkpoint)!r}: unreadable checkpoint ({error})") from None
    if hasattr(model, "_lrpg_last_episode"):
        latest = state["lrpg_last_episode_is_latest"] and model.ep_info_buffer
        model._lrpg_last_episode = model.ep_info_buffer[-1] if latest else None
    venv = model.get_env()
    restored = restore_vec_env(venv, envs, str(checkpoint / CHECKPOINT_ENVS))
    model._last_obs = arrays["last_obs"]
    model._last_episode_starts = arrays["last_episode_starts"]
    if "last_original_obs" in arrays:
        model._last_original_obs = arrays["last_original_obs"]
    if state["replay_buffer"] is not None:
        buffer = model.replay_buffer
        for key, value in arrays.items():
            if key.startswith("replay_"):
                getattr(buffer, key[len("replay_") :])[: len(value)] = value
        buffer.pos, buffer.full = state["replay_buffer"]["pos"], state["replay_buffer"]["full"]
    if not restored:
        # environments that could not be snapshot start new episodes, seeded from the run
        venv.seed(seed + int(model.num_timesteps))
        obs = venv.reset()
        model._last_obs = obs
        model._last_episode_starts = np.ones((venv.num_envs,), dtype=bool)
        if hasattr(model, "_last_original_obs") and state["replay_buffer"] is not None:
            original = getattr(venv, "get_original_obs", None)
            model._last_original_obs = original() if original is not None else obs
    logged = state["logger"]
    model.logger.name_to_value.update({k: decode(v) for k, v in logged["values"].items()})
    model.logger.name_to_count.update(logged["counts"])
    model.logger.name_to_excluded.update(
        {k: tuple(v) if isinstance(v, list) else v for k, v in logged["excluded"].items()}
    )
    restore_rng_state(model, state["rng"])
    return int(model.num_timesteps)


class Checkpointer:
    """Writes a checkpoint at the first rollout boundary past every ``fraction`` of the run's
    steps (not at the end: the trained model is saved then), by wrapping ``model.train``.

    ``before_write`` is called first (the run lock's check: a process that lost the run's lock
    writes nothing). ``earlier_seconds`` is the training time of the processes before this one
    (0 for a fresh run, None where unknown); each checkpoint records it plus this process's
    time since :meth:`install` (:meth:`train_seconds`), and ``trained_on`` (the machines so
    far, :func:`trained_on_so_far`; None where unknown).
    """

    def __init__(
        self,
        model: Any,
        run_path: str | os.PathLike[str],
        total_timesteps: int,
        fraction: float,
        before_write: Any = None,
        earlier_seconds: float | None = 0.0,
        trained_on: Sequence[Mapping[str, Any]] | None = None,
    ) -> None:
        self.model = model
        self.trained_on = trained_on
        self.run_path = Path(run_path)
        self.total = int(total_timesteps)
        self.every = max(1, round(fraction * total_timesteps)) if fraction > 0 else 0
        self.before_write = before_write
        self.earlier_seconds = earlier_seconds
        self.started = time.perf_counter()
        self.written: list[int] = []

    def train_seconds(self) -> float | None:
        """The run's training wall time so far (:func:`train_seconds_so_far`), this process's
        counted from :meth:`install`."""
        return train_seconds_so_far(self.earlier_seconds, self.started)

    def next_due(self) -> int | None:
        if not self.every:
            return None
        return (self.model.num_timesteps // self.every + 1) * self.every

    def install(self) -> None:
        self.started = time.perf_counter()
        if not self.every:
            return
        train = self.model.train
        due = self.next_due()

        def train_and_checkpoint(*args: Any, **kwargs: Any) -> None:
            nonlocal due
            train(*args, **kwargs)
            steps = self.model.num_timesteps
            if due is not None and due <= steps < self.total:
                if self.before_write is not None:
                    self.before_write()
                write_checkpoint(self.model, self.run_path, self.train_seconds(), self.trained_on)
                self.written.append(steps)
                due = self.next_due()

        self.model.train = train_and_checkpoint

    def uninstall(self) -> None:
        with contextlib.suppress(AttributeError):
            del self.model.train


__all__ = [
    "Checkpointer",
    "checkpoint_problems",
    "checkpoint_train_seconds",
    "checkpoint_trained_on",
    "complete_checkpoints",
    "train_seconds_so_far",
    "trained_on_so_far",
    "decode",
    "encode",
    "latest_checkpoint",
    "load_checkpoint",
    "remove_checkpoints",
    "restore_vec_env",
    "snapshot_vec_env",
    "write_checkpoint",
]
