"""What each committed agent's policy does: its mean action probabilities over states it visits
itself, for statements such as "the A2C agents never move forward" in results/README.md::

    .venv/bin/python benchmarks/action_probabilities.py results/table1-dynobs-a2c-authors-hyperparameters

Each run's model is read back with :func:`lrpg.experiments.train.load_model` (no unpickling) on
its training environment (``n_envs`` copies), reset, and rolled out with sampled actions for
``--steps`` steps; the printed row is the policy's probability of each action averaged over the
visited states of every copy. Needs a discrete action space (MiniGrid's).
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
import torch
from minigrid.core.actions import Actions

from lrpg.experiments.report.loading import find_runs
from lrpg.experiments.rundir import RunDir
from lrpg.experiments.train import load_model


def mean_action_probabilities(run: RunDir, steps: int) -> np.ndarray:
    """The policy's action probabilities averaged over ``steps`` steps of its own rollout."""
    model = load_model(run.read_config(), run)
    env = model.get_env()
    obs = env.reset()
    visited = []
    for _ in range(steps):
        with torch.no_grad():
            distribution = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0])
        visited.append(distribution.distribution.probs.numpy())
        action, _ = model.predict(obs, deterministic=False)
        obs, _, _, _ = env.step(action)
    env.close()
    return np.concatenate(visited).mean(axis=0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    parser.add_argument(
        "--steps", type=int, default=100, help="rollout steps per run (default 100)"
    )
    args = parser.parse_args()
    rows = {}
    for run in find_runs(args.sweeps):
        probabilities = mean_action_probabilities(run, args.steps)
        names = [Actions(a).name for a in range(len(probabilities))]
        rows[run.path.name] = pd.Series(probabilities, index=names)
    print(pd.DataFrame(rows).T.round(3).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
