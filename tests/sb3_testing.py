"""Helpers shared by the algorithm tests: parameter comparisons and snapshots of SB3 models.

Importable from any test module (``pythonpath = ["tests"]`` in the pytest settings).
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from lrpg.toy_envs import LavaCorridor


def lava_env(n_envs: int = 2, seed: int = 0) -> VecEnv:
    """The LavaCorridor probe environment, vectorised and seeded."""
    return make_vec_env(LavaCorridor, n_envs=n_envs, seed=seed)


def policy_state(model: Any) -> dict[str, th.Tensor]:
    """A detached copy of ``model.policy``'s state dict."""
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def states_equal(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    """True when two state dicts have the same keys and bit-for-bit equal tensors."""
    return a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)


def assert_same_params(a: Any, b: Any) -> None:
    """Assert that two models' policies are bit-for-bit equal, naming the first differing tensor."""
    sa, sb = policy_state(a), policy_state(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        assert th.equal(sa[key], sb[key]), key


class RolloutSnapshots(BaseCallback):
    """Policy state dicts at the start of every rollout, i.e. after each ``train()`` call."""

    def __init__(self) -> None:
        super().__init__()
        self.states: list[dict[str, th.Tensor]] = []

    def _on_rollout_start(self) -> None:
        self.states.append(policy_state(self.model))

    def _on_step(self) -> bool:
        return True
