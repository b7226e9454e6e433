"""How the evaluation episodes of committed MiniGrid sweeps ended, per method and condition:
the share that reached the goal, that ran out of time (a greedy policy looping) and that ended
early without reward (lava, a collision), over all agents' episodes; for the statements about
looping greedy policies in results/README.md::

    .venv/bin/python benchmarks/episode_outcomes.py results/table1-lavacrossing-ppo-2m

An episode reached the goal when its return is positive (MiniGrid pays only there); it timed out
when it lasted the environment's ``max_steps`` without reward; otherwise it ended early.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid environments)
import pandas as pd

from lrpg.experiments.report.loading import find_runs, load_episodes


def max_steps(env_id: str) -> int:
    """The episode limit MiniGrid sets for ``env_id`` (4 x size^2 for the paper's three)."""
    env = gym.make(env_id)
    try:
        return int(env.unwrapped.max_steps)
    finally:
        env.close()


def outcomes(episodes: pd.DataFrame) -> pd.DataFrame:
    """Shares of goal / timeout / early-end episodes per (env_id, method, condition)."""
    limits = {env_id: max_steps(env_id) for env_id in episodes["env_id"].unique()}
    limit = episodes["env_id"].map(limits)
    goal = episodes["return"] > 0
    timeout = ~goal & (episodes["length"] >= limit)
    frame = episodes.assign(goal=goal, timeout=timeout, early_end=~goal & ~timeout)
    keys = ["env_id", "method", "condition"]
    shares = frame.groupby(keys)[["goal", "timeout", "early_end"]].mean()
    shares["episodes"] = frame.groupby(keys).size()
    return shares


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweeps", nargs="+")
    args = parser.parse_args()
    shares = outcomes(load_episodes(find_runs(args.sweeps)))
    print(shares.round(2).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
