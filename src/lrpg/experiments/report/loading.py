"""The report's input: the complete runs of sweep directories, their episodes and training logs."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from lrpg.experiments.methods import get_method
from lrpg.experiments.rundir import PROGRESS_FILE, RunDir, runs_under
from lrpg.experiments.tolerances import run_tolerance, variant_name


def find_runs(sweep_dirs: Iterable[str | os.PathLike[str]]) -> list[RunDir]:
    """Complete runs (``DONE`` present) under the given sweep or run directories
    (:func:`~lrpg.experiments.rundir.runs_under`)."""
    return runs_under(sweep_dirs, ("done",))


def incomplete_runs(sweep_dirs: Iterable[str | os.PathLike[str]]) -> list[RunDir]:
    """The runs under the given directories that the report leaves out: a ``config.yaml`` but
    no ``DONE`` marker (in training, interrupted, or trained and not yet evaluated), so that a
    report of a folder still in training can say what it does not show."""
    states = ("new", "partial", "trained")
    return [run for run in runs_under(sweep_dirs, states) if run.config_path.exists()]


def load_episodes(runs: Sequence[RunDir]) -> pd.DataFrame:
    """One row per evaluation episode: env_id, method, column, algo, seed, condition,
    episode, return, length, tolerance.

    ``tolerance`` is the lexicographic tolerance the run's config sets explicitly (NaN when it
    sets none); such a run's ``method`` is its variant, ``<method>-tol<t>``."""
    rows: list[dict[str, Any]] = []
    for run in runs:
        evaluation = run.read_evaluation()
        info = evaluation["run"]
        column = get_method(info["method"]).column
        tolerance = run_tolerance(run.read_config()) if run.config_path.exists() else None
        for condition, data in evaluation["conditions"].items():
            for episode, (ret, length) in enumerate(
                zip(data["returns"], data["lengths"], strict=True)
            ):
                rows.append(
                    {
                        "env_id": info["env_id"],
                        "method": variant_name(info["method"], tolerance),
                        "column": column,
                        "algo": info["algo"],
                        "seed": info["seed"],
                        "condition": condition,
                        "episode": episode,
                        "return": float(ret),
                        "length": int(length),
                        "tolerance": float("nan") if tolerance is None else tolerance,
                    }
                )
    columns = [
        "env_id",
        "method",
        "column",
        "algo",
        "seed",
        "condition",
        "episode",
        "return",
        "length",
        "tolerance",
    ]
    return pd.DataFrame(rows, columns=columns)


def learning_curves(runs: Sequence[RunDir]) -> pd.DataFrame:
    """Training curves from each run's ``progress.csv``: env_id, method (the variant name of a
    tolerance sweep's run, ``<method>-tol<t>``, so tolerances are not pooled), seed, timesteps,
    return (SB3's ``rollout/ep_rew_mean``)."""
    frames = []
    for run in runs:
        path = run.file(PROGRESS_FILE)
        if not path.exists() or path.stat().st_size == 0:
            continue
        progress = pd.read_csv(path)
        if "rollout/ep_rew_mean" not in progress or "time/total_timesteps" not in progress:
            continue
        progress = progress[["time/total_timesteps", "rollout/ep_rew_mean"]].dropna()
        config = run.read_config()
        frames.append(
            pd.DataFrame(
                {
                    "env_id": config["env_id"],
                    "method": variant_name(config["method"], run_tolerance(config)),
                    "seed": config["seed"],
                    "timesteps": progress["time/total_timesteps"].to_numpy(),
                    "return": progress["rollout/ep_rew_mean"].to_numpy(),
                }
            )
        )
    return (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=["env_id", "method", "seed", "timesteps", "return"])
    )


def constraint_traces(runs: Sequence[RunDir]) -> pd.DataFrame:
    """The lexicographic constraint of each LRPG run, per update, from its ``progress.csv``:
    env_id, method, seed, timesteps, return (``rollout/ep_rew_mean``, the K1 estimate), k1_hat
    (``train/k1_hat``), threshold (``k1_hat - tolerance * |k1_hat|``, the bound the return must
    stay above once the warm-up is over) and lam (``train/lambda``). Rows before the first
    reference (no k1_hat yet) are left out; runs without these columns (no LRPG) give none."""
    from lrpg.lexicographic import LexicographicConfig

    columns = ["env_id", "method", "seed", "timesteps", "return", "k1_hat", "threshold", "lam"]
    frames = []
    needed = ["time/total_timesteps", "rollout/ep_rew_mean", "train/k1_hat", "train/lambda"]
    for run in runs:
        path = run.file(PROGRESS_FILE)
        if not path.exists() or path.stat().st_size == 0:
            continue
        progress = pd.read_csv(path)
        if any(column not in progress for column in needed):
            continue
        progress = progress[needed].dropna()
        config = run.read_config()
        options = config.get("method_options", {}).get("lexicographic", {}) or {}
        tolerance = LexicographicConfig(**options).tolerance
        k1_hat = progress["train/k1_hat"].to_numpy()
        frames.append(
            pd.DataFrame(
                {
                    "env_id": config["env_id"],
                    "method": variant_name(config["method"], run_tolerance(config)),
                    "seed": config["seed"],
                    "timesteps": progress["time/total_timesteps"].to_numpy(),
                    "return": progress["rollout/ep_rew_mean"].to_numpy(),
                    "k1_hat": k1_hat,
                    "threshold": k1_hat - tolerance * np.abs(k1_hat),
                    "lam": progress["train/lambda"].to_numpy(),
                }
            )
        )
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=columns)
