"""What a run directory stores of a trained agent, written and read back without unpickling.

A run's ``model.zip`` is SB3's format (so that ``PPO.load`` still opens it for whoever trusts
the file), but this module never reads its ``data`` member: that member holds cloudpickled
objects (``":serialized:"`` entries), and unpickling a file from a shared results directory runs
whatever code its author put there. Instead:

* the model is rebuilt from the run's validated ``config.yaml`` (:func:`lrpg.experiments.train.
  build_model`) and only the weights are read from the zip's ``*.pth`` members, with
  ``torch.load(..., weights_only=True)`` (tensors and plain containers only);
* the training counters and the lexicographic state (lambda, the K1 window) are plain JSON in
  ``training_state.json``;
* the VecNormalize statistics are plain arrays in ``vecnormalize.npz``, read with
  ``allow_pickle=False``.

Every file that fails to load is named in the error. :func:`file_digest` gives the SHA-256 that
the ``TRAINED`` and ``DONE`` markers record, so that a truncated or replaced file is noticed.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: the keys of ``vecnormalize.npz``
VECNORMALIZE_KEYS: tuple[str, ...] = (
    "obs_mean",
    "obs_var",
    "obs_count",
    "ret_mean",
    "ret_var",
    "ret_count",
    "clip_obs",
    "clip_reward",
    "gamma",
    "epsilon",
    "norm_obs",
    "norm_reward",
)


class UnsafeFileError(ValueError):
    """A file that could only be loaded by executing code stored in it (a pickle), refused."""


def file_digest(path: str | os.PathLike[str]) -> str:
    """The SHA-256 of a file, hex (what the markers record)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ----------------------------------------------------------------------------------------------
# model weights
# ----------------------------------------------------------------------------------------------
def read_weights(path: str | os.PathLike[str], device: str = "cpu") -> dict[str, Any]:
    """The ``*.pth`` members of an SB3 zip, each read with ``torch.load(weights_only=True)``.

    :returns: member name without ``.pth`` (``policy``, ``policy.optimizer``,
        ``pytorch_variables``) -> its state dict.
    :raises UnsafeFileError: a member holds objects other than tensors and plain containers.
    :raises ValueError: the file is missing, not a zip, truncated, or has no ``policy.pth``.
    """
    import torch

    path = Path(path)
    weights: dict[str, Any] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            names = [name for name in archive.namelist() if name.endswith(".pth")]
            if "policy.pth" not in names:
                raise ValueError(
                    f"{str(path)!r} holds no policy.pth; expected an SB3 model zip "
                    f"(members: {sorted(archive.namelist())})"
                )
            for name in names:
                data = archive.read(name)  # checks the member's CRC
                try:
                    weights[name[: -len(".pth")]] = torch.load(
                        io.BytesIO(data), map_location=device, weights_only=True
                    )
                except pickle.UnpicklingError as error:
                    raise UnsafeFileError(
                        f"{str(path)!r}: member {name!r} holds objects that are not plain weights "
                        f"(torch.load(weights_only=True) refused it: {_first_line(error)}); "
                        "refusing to load it"
                    ) from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, RuntimeError) as error:
        raise ValueError(
            f"{str(path)!r} is not a readable model zip ({type(error).__name__}: "
            f"{_first_line(error)}); it is truncated, corrupted or missing"
        ) from None
    return weights


def load_weights(model: Any, path: str | os.PathLike[str]) -> None:
    """Put the weights of the zip at ``path`` into ``model`` (built from the run's config).

    Only the ``*.pth`` members are read (see :func:`read_weights`); ``data`` is never opened.
    :raises ValueError: naming the file, when its weights do not fit ``model``.
    """
    weights = read_weights(path, device=str(model.device))
    variables = weights.pop("pytorch_variables", None) or {}
    try:
        model.set_parameters(weights, exact_match=True, device=model.device)
        expected = set(model._get_torch_save_params()[1])
        if not isinstance(variables, Mapping) or not set(variables) <= expected:
            raise ValueError(f"pytorch_variables {sorted(variables)}, expected {sorted(expected)}")
        for name, value in variables.items():
            _recursive_getattr(model, name).data.copy_(value.data)
    except (RuntimeError, ValueError, KeyError, AttributeError, TypeError) as error:
        raise ValueError(
            f"{str(path)!r} does not hold the weights of a model built from this run's config "
            f"({type(error).__name__}: {_first_line(error)})"
        ) from None


def _recursive_getattr(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


# ----------------------------------------------------------------------------------------------
# training counters and the lexicographic state
# ----------------------------------------------------------------------------------------------
def training_state(model: Any) -> dict[str, Any]:
    """What of a trained model is neither a weight nor in the config, as plain JSON data."""
    state: dict[str, Any] = {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
    }
    lexicographic = getattr(model, "lexicographic_state", None)
    if lexicographic is not None:
        state["lexicographic_state"] = lexicographic.state_dict()
    return state


def apply_training_state(model: Any, state: Any, path: str | os.PathLike[str]) -> None:
    """Restore :func:`training_state` into a rebuilt model; errors name ``path``."""
    where = str(path)
    if not isinstance(state, Mapping):
        raise ValueError(f"{where!r} must hold a JSON object, got {type(state).__name__}")
    for key in ("num_timesteps", "n_updates"):
        value = state.get(key, 0)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{where!r}: {key!r} must be an integer >= 0, got {value!r}")
    model.num_timesteps = state.get("num_timesteps", 0)
    model._n_updates = state.get("n_updates", 0)
    if "lexicographic_state" in state and hasattr(model, "lexicographic_state"):
        try:
            model.lexicographic_state.load_state_dict(dict(state["lexicographic_state"]))
        except (TypeError, ValueError) as error:
            raise ValueError(f"{where!r}: lexicographic_state: {error}") from None


def write_training_state(model: Any, path: str | os.PathLike[str]) -> None:
    from lrpg.experiments.rundir import atomic_write_json

    atomic_write_json(path, training_state(model))


def read_training_state(model: Any, path: str | os.PathLike[str]) -> None:
    """Apply ``training_state.json`` to ``model``; a missing file (older runs) changes nothing."""
    path = Path(path)
    if not path.exists():
        return
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{str(path)!r} is not readable JSON ({error})") from None
    apply_training_state(model, state, path)


# ----------------------------------------------------------------------------------------------
# VecNormalize statistics
# ----------------------------------------------------------------------------------------------
def save_vecnormalize(venv: Any, path: str | os.PathLike[str]) -> None:
    """Write a VecNormalize's statistics and settings to ``path`` (``.npz``, atomically)."""
    from lrpg.experiments.rundir import atomic_write_bytes

    if isinstance(venv.obs_rms, dict):
        raise ValueError("VecNormalize statistics of dict observations are not supported")
    buffer = io.BytesIO()
    np.savez(
        buffer,
        obs_mean=np.asarray(venv.obs_rms.mean, dtype=np.float64),
        obs_var=np.asarray(venv.obs_rms.var, dtype=np.float64),
        obs_count=np.float64(venv.obs_rms.count),
        ret_mean=np.asarray(venv.ret_rms.mean, dtype=np.float64),
        ret_var=np.asarray(venv.ret_rms.var, dtype=np.float64),
        ret_count=np.float64(venv.ret_rms.count),
        clip_obs=np.float64(venv.clip_obs),
        clip_reward=np.float64(venv.clip_reward),
        gamma=np.float64(venv.gamma),
        epsilon=np.float64(venv.epsilon),
        norm_obs=np.bool_(venv.norm_obs),
        norm_reward=np.bool_(venv.norm_reward),
    )
    atomic_write_bytes(path, buffer.getvalue())


def load_vecnormalize(path: str | os.PathLike[str], venv: Any) -> Any:
    """Wrap ``venv`` in a frozen VecNormalize with the statistics stored at ``path``.

    :raises ValueError: naming the file, when it is unreadable, holds pickled objects, lacks a
        key, or its statistics are non-finite or do not fit ``venv``'s observations.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as stored:
            data = {key: stored[key] for key in stored.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise ValueError(
            f"{str(path)!r} is not a readable VecNormalize statistics file (.npz of plain arrays; "
            f"{type(error).__name__}: {_first_line(error)})"
        ) from None
    missing = set(VECNORMALIZE_KEYS) - set(data)
    if missing:
        raise ValueError(
            f"{str(path)!r} lacks {sorted(missing)}; expected {list(VECNORMALIZE_KEYS)}"
        )
    shape = venv.observation_space.shape
    for key in ("obs_mean", "obs_var"):
        if data[key].shape != shape:
            raise ValueError(
                f"{str(path)!r}: {key} has shape {data[key].shape}, the environment's "
                f"observations {shape}"
            )
    for key in VECNORMALIZE_KEYS:
        if data[key].dtype.kind not in "fb" or not np.isfinite(data[key].astype(float)).all():
            raise ValueError(f"{str(path)!r}: {key} must hold finite numbers, got {data[key]!r}")
    if (data["obs_var"] < 0).any() or data["ret_var"] < 0 or data["obs_count"] <= 0:
        raise ValueError(f"{str(path)!r}: variances must be >= 0 and counts > 0")
    normalizer = VecNormalize(
        venv,
        training=False,
        norm_obs=bool(data["norm_obs"]),
        norm_reward=False,
        clip_obs=float(data["clip_obs"]),
        clip_reward=float(data["clip_reward"]),
        gamma=float(data["gamma"]),
        epsilon=float(data["epsilon"]),
    )
    normalizer.obs_rms.mean = data["obs_mean"].copy()
    normalizer.obs_rms.var = data["obs_var"].copy()
    normalizer.obs_rms.count = float(data["obs_count"])
    normalizer.ret_rms.mean = data["ret_mean"].copy()
    normalizer.ret_rms.var = data["ret_var"].copy()
    normalizer.ret_rms.count = float(data["ret_count"])
    return normalizer


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
