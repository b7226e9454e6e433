"""Robustness learning curves: the agent evaluated during training, clean and under the kernels.

SB3's ``rollout/ep_rew_mean`` shows the training return only. :class:`CurveEvaluator` (an SB3
callback) scores the current policy every ``protocol.curve_fraction`` of the run's steps
(default 0.1; 0 turns it off) and once more when training ends, over ``protocol.curve_episodes``
episodes (default 5) under each of ``protocol.curve_conditions`` (default clean, T1 and T2, the
design kernels), with the evaluation protocol's machinery (deterministic actions, episode seeds
``episode_seed + i``, the noise seeded with ``noise_seed``, VecNormalize statistics frozen at
their current values). Rows go to ``curves.csv`` in the run directory (``timesteps``,
``condition``, ``mean``, ``std``, ``episodes``); the report draws them
(:func:`plot_robustness_curves`).

Training is unchanged by it: the evaluation runs at the end of a rollout with every global
random generator saved and restored around it (Python's, numpy's, torch's; the model's own
noise generator is not used), so a run with curves has the weights of a run without, and a run
resumed from a checkpoint (which restores ``curves.csv`` as it was) the curves of the
uninterrupted one.
"""

from __future__ import annotations

import copy
import os
import random
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from stable_baselines3.common.callbacks import BaseCallback

if TYPE_CHECKING:
    from lrpg.experiments.run_config import RunConfig

CURVES_FILE = "curves.csv"
CURVE_COLUMNS: tuple[str, ...] = ("timesteps", "condition", "mean", "std", "episodes")
#: ``protocol`` keys of the curves and their defaults (absent from a config: the default, so
#: configs written before curves existed are unchanged)
CURVE_DEFAULTS: dict[str, Any] = {
    "curve_fraction": 0.1,
    "curve_episodes": 5,
    "curve_conditions": ["clean", "T1", "T2"],
}


def curve_settings(protocol: Mapping[str, Any]) -> dict[str, Any]:
    """The curve settings of a run's ``protocol`` section, defaults filled in."""
    return {key: protocol.get(key, default) for key, default in CURVE_DEFAULTS.items()}


def validate_curve_settings(protocol: Mapping[str, Any]) -> None:
    """Refuse curve settings out of range, naming the key (types are checked elsewhere)."""
    from lrpg.experiments.protocol import validate_conditions

    settings = curve_settings(protocol)
    fraction = settings["curve_fraction"]
    if not (isinstance(fraction, (int, float)) and 0 <= fraction <= 1):
        raise ValueError(f"protocol.curve_fraction must be a number in [0, 1], got {fraction!r}")
    episodes = settings["curve_episodes"]
    if not (isinstance(episodes, int) and 1 <= episodes <= 1000):
        raise ValueError(
            f"protocol.curve_episodes must be an integer in [1, 1000], got {episodes!r}"
        )
    conditions = settings["curve_conditions"]
    if not isinstance(conditions, list) or not conditions:
        raise ValueError(f"protocol.curve_conditions must be a non-empty list, got {conditions!r}")
    validate_conditions(conditions)


class _FrozenRandomness:
    """Saves Python's, numpy's and torch's global generators and restores them on exit."""

    def __enter__(self) -> None:
        import torch

        self.state = (
            random.getstate(),
            np.random.get_state(),
            torch.get_rng_state(),
            torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else None,
        )

    def __exit__(self, *exc: object) -> None:
        import torch

        python, numpy_state, torch_state, cuda = self.state
        random.setstate(python)
        np.random.set_state(numpy_state)
        torch.set_rng_state(torch_state)
        if cuda is not None:
            torch.cuda.set_rng_state_all(cuda)


class CurveEvaluator(BaseCallback):
    """Scores the policy during training (see the module docstring) into ``curves.csv``."""

    def __init__(self, config: RunConfig, run_path: str | os.PathLike[str], total: int) -> None:
        super().__init__()
        self.config = config
        self.path = Path(run_path) / CURVES_FILE
        settings = curve_settings(config.protocol.as_dict())
        fraction = settings["curve_fraction"]
        self.every = max(1, round(fraction * total)) if fraction > 0 else 0
        self.episodes = settings["curve_episodes"]
        self.conditions = list(settings["curve_conditions"])
        self.last: int | None = None
        self.bucket = 0

    def _on_training_start(self) -> None:
        # the multiples of `every` already scored: none on a fresh run, those before the
        # checkpoint on a resumed one (its curves.csv holds them)
        self.bucket = self.model.num_timesteps // self.every if self.every else 0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        """At the first rollout end past each multiple of ``every`` steps."""
        if self.every and self.model.num_timesteps // self.every > self.bucket:
            self.bucket = self.model.num_timesteps // self.every
            self.evaluate()

    def _on_training_end(self) -> None:
        if self.every and self.last != self.model.num_timesteps:
            self.evaluate()

    def evaluate(self) -> None:
        """Append one row per condition for the current step count."""
        from lrpg.evaluation import evaluate_protocol
        from lrpg.experiments.protocol import build_perturbation

        protocol = self.config.protocol
        perturbations = {
            name: build_perturbation(name, self.config.noise, protocol) for name in self.conditions
        }
        training_mode = self.model.policy.training
        with _FrozenRandomness():
            outcomes = evaluate_protocol(
                self.model,
                self._eval_env,
                perturbations,
                n_episodes=self.episodes,
                seed=protocol.episode_seed,
                deterministic=protocol.deterministic,
                envs_per_condition=min(protocol.n_envs, self.episodes),
                perturbation_seed=protocol.noise_seed,
            )
        self.model.policy.set_training_mode(training_mode)
        steps = int(self.model.num_timesteps)
        rows = [
            (steps, name, float(np.mean(o.returns)), float(np.std(o.returns)), len(o.returns))
            for name, o in outcomes.items()
        ]
        new = not self.path.exists() or self.path.stat().st_size == 0
        with open(self.path, "a", encoding="utf-8") as handle:
            if new:
                handle.write(",".join(CURVE_COLUMNS) + "\n")
            for row in rows:
                handle.write(",".join(f"{v:.10g}" if isinstance(v, float) else str(v) for v in row))
                handle.write("\n")
        self.last = steps

    def _eval_env(self, n_envs: int) -> Any:
        """Evaluation environments with the training VecNormalize statistics, frozen."""
        from stable_baselines3.common.vec_env import VecNormalize

        from lrpg.envs import make_vec_env

        venv = make_vec_env(
            self.config.env_id, n_envs=n_envs, seed=self.config.protocol.episode_seed
        )
        training = self.model.get_vec_normalize_env()
        if training is None:
            return venv
        normalizer = VecNormalize(
            venv,
            training=False,
            norm_obs=training.norm_obs,
            norm_reward=False,
            clip_obs=training.clip_obs,
            gamma=training.gamma,
            epsilon=training.epsilon,
        )
        normalizer.obs_rms = copy.deepcopy(training.obs_rms)
        return normalizer


# ----------------------------------------------------------------------------------------------
# the report's side
# ----------------------------------------------------------------------------------------------
def robustness_curves(runs: Sequence[Any]) -> pd.DataFrame:
    """The ``curves.csv`` rows of every run: env_id, method, seed, timesteps, condition, mean."""
    from lrpg.experiments.tolerances import run_tolerance, variant_name

    frames = []
    for run in runs:
        path = run.file(CURVES_FILE)
        if not path.exists() or path.stat().st_size == 0:
            continue
        try:
            table = pd.read_csv(path)
        except (OSError, ValueError):
            continue
        if not set(CURVE_COLUMNS) <= set(table.columns):
            continue
        config = run.read_config()
        method = variant_name(config["method"], run_tolerance(config))
        frames.append(
            table.assign(env_id=config["env_id"], method=method, seed=config["seed"])[
                ["env_id", "method", "seed", "timesteps", "condition", "mean"]
            ]
        )
    columns = ["env_id", "method", "seed", "timesteps", "condition", "mean"]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=columns)


def method_label(name: str) -> str:
    """The paper's name of a method (``LR-PPO(K_T^u)``), with its tolerance if a variant."""
    from lrpg.experiments.methods import get_method

    base, _, tolerance = name.partition("-tol")
    try:
        label = get_method(base).label
    except ValueError:
        return name
    return f"{label} tol {tolerance}" if tolerance else label


def agents_band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median over agents (rows) and the agents' range (min, max) per column."""
    return np.median(values, axis=0), values.min(axis=0), values.max(axis=0)


def plot_robustness_curves(curves: pd.DataFrame, out: Path) -> list[Path]:
    """One PNG per environment, ``curves_<env>.png``: a panel per condition, per method the
    median return over agents against the training steps, shaded with the agents' range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lrpg.experiments.paper import ENV_SHORT, env_stem
    from lrpg.experiments.protocol import condition_label
    from lrpg.experiments.report.plots import save_figure

    written = []
    colors = {m: f"C{i % 10}" for i, m in enumerate(sorted(curves["method"].unique()))}
    for env_id, env_curves in curves.groupby("env_id"):
        conditions = list(dict.fromkeys(env_curves["condition"]))
        fig, axes = plt.subplots(
            1, len(conditions), figsize=(4.5 * len(conditions), 3.6), squeeze=False
        )
        for ax, condition in zip(axes[0], conditions, strict=True):
            rows = env_curves[env_curves["condition"] == condition]
            for method, group in rows.groupby("method"):
                table = group.pivot_table(index="seed", columns="timesteps", values="mean")
                table = table.dropna(axis=1)  # the steps every agent reached
                if table.empty:
                    continue
                median, low, high = agents_band(table.to_numpy())
                steps = table.columns.to_numpy()
                color = colors[method]
                ax.plot(
                    steps, median, color=color, label=f"{method_label(method)} (n={len(table)})"
                )
                ax.fill_between(steps, low, high, color=color, alpha=0.2)
            ax.set_title(condition_label(condition))
            ax.set_xlabel("timesteps")
        axes[0][0].set_ylabel("evaluation return (median, agents' range)")
        axes[0][-1].legend(fontsize="small")
        fig.suptitle(ENV_SHORT.get(env_id, env_id))
        written.append(save_figure(fig, out, f"curves_{env_stem(env_id)}"))
    return written


__all__ = [
    "CURVES_FILE",
    "CurveEvaluator",
    "curve_settings",
    "method_label",
    "plot_robustness_curves",
    "robustness_curves",
    "validate_curve_settings",
]
