"""The shorter Categorical path of ``policy_output`` and the on-demand ``RobustLoss`` fields.

``policy_output`` skips SB3's distribution objects for Categorical actor-critic policies; it must
give bit-for-bit the probabilities of ``get_distribution(obs).distribution.probs``, with and
without gradient, and the same gradients.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy

from lrpg.disturbances.base import Perturbation
from lrpg.nets import MiniGridCNN
from lrpg.objectives import KT
from lrpg.policy_adapter import policy_output


class Shift(Perturbation):
    def perturb(self, obs, policy=None, generator=None):  # type: ignore[no-untyped-def]
        return obs + 0.5


def _mlp_policy(n_obs: int, n_actions: int, seed: int) -> ActorCriticPolicy:
    th.manual_seed(seed)
    space = gym.spaces.Box(-5, 5, (n_obs,), np.float32)
    return ActorCriticPolicy(
        space, gym.spaces.Discrete(n_actions), lambda _: 1e-3, net_arch=[16, 16]
    )


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 6), st.integers(2, 6), st.integers(1, 33), st.integers(0, 2**31 - 1))
def test_categorical_path_is_bit_identical(
    n_obs: int, n_actions: int, batch: int, seed: int
) -> None:
    policy = _mlp_policy(n_obs, n_actions, seed % 1000)
    obs = th.randn(batch, n_obs, generator=th.Generator().manual_seed(seed)) * 4
    expected = policy.get_distribution(obs).distribution.probs
    assert th.equal(policy_output(policy, obs), expected)
    with th.no_grad():
        assert th.equal(policy_output(policy, obs), expected.detach())


def test_categorical_path_on_the_minigrid_cnn_same_values_and_gradients() -> None:
    th.manual_seed(0)
    space = gym.spaces.Box(0, 10, (3, 7, 7), np.float32)
    policy = ActorCriticCnnPolicy(
        space,
        gym.spaces.Discrete(3),
        lambda _: 1e-3,
        features_extractor_class=MiniGridCNN,
        features_extractor_kwargs={"features_dim": 64},
        net_arch=[],
        normalize_images=False,
    )
    obs = th.randint(0, 10, (64, 3, 7, 7)).float() + th.rand(64, 3, 7, 7) * 4 - 2
    weights = th.rand(64, 3)

    fast = policy_output(policy, obs)
    (fast * weights).sum().backward()
    fast_grads = [p.grad.clone() for p in policy.parameters() if p.grad is not None]
    policy.zero_grad()
    slow = policy.get_distribution(obs).distribution.probs
    (slow * weights).sum().backward()
    slow_grads = [p.grad.clone() for p in policy.parameters() if p.grad is not None]

    assert th.equal(fast, slow)
    assert len(fast_grads) == len(slow_grads) > 0
    assert all(th.equal(a, b) for a, b in zip(fast_grads, slow_grads, strict=True))


def test_categorical_path_leaves_action_dist_alone() -> None:
    policy = _mlp_policy(3, 4, 0)
    x = th.randn(8, 3)
    policy.evaluate_actions(x, th.zeros(8, dtype=th.long))
    before = policy.action_dist.distribution
    policy_output(policy, x + 1.0)
    assert policy.action_dist.distribution is before


def test_overridden_get_distribution_is_respected() -> None:
    class Uniform(ActorCriticPolicy):
        def get_distribution(self, obs):  # type: ignore[no-untyped-def]
            return self.action_dist.proba_distribution(th.zeros(obs.shape[0], 4))

    th.manual_seed(0)
    space = gym.spaces.Box(-5, 5, (3,), np.float32)
    policy = Uniform(space, gym.spaces.Discrete(4), lambda _: 1e-3)
    assert th.equal(policy_output(policy, th.randn(5, 3)), th.full((5, 4), 0.25))


def test_robust_loss_value_and_diagnostics_on_demand() -> None:
    out_x = th.tensor([[1.0, 0.0], [0.5, 0.5]], requires_grad=True)
    out_y = th.tensor([[0.5, 0.5], [0.5, 0.5]])
    result = KT(Shift()).loss_from_outputs(out_x, out_y)
    # per sample 1/2 * (0.25 + 0.25) = 0.25 and 0: mean 0.125; total variation 0.5 and 0: 0.25
    assert result.value == pytest.approx(0.125)
    assert result.diagnostics == {"mean_abs_diff": pytest.approx(0.25)}
    assert result.diagnostics is result.diagnostics  # computed once
    result.loss.backward()
    assert result.diagnostics["mean_abs_diff"] == pytest.approx(0.25)  # still readable
