"""Tests of the joint pass over ``[x, y]`` (lrpg.policy_adapter.evaluate_actions_jointly) and its use in LR-PPO / LR-A2C.

The joint pass must compute what upstream's ``evaluate_actions(x)`` and a separate pass at ``y``
compute, to rounding, values and gradients, and it must be used exactly when it applies: after
the warm-up, for small minibatches, for policies that keep upstream's forward pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from lrpg.algorithms.a2c import LRA2C
from lrpg.algorithms.ppo import LRPPO
from lrpg.disturbances import UniformNoise
from lrpg.nets import minigrid_policy_kwargs
from lrpg.objectives import KD, KT
from lrpg.policy_adapter import (
    evaluate_actions_jointly,
    policy_output,
    q_head_values,
    supports_joint_evaluation,
)
from sb3_testing import lava_env, policy_state

SMALL = dict(n_steps=32, batch_size=32, n_epochs=2, seed=3, device="cpu")


class MiniGridLikeEnv:
    """Spaces of a 7x7 symbolic MiniGrid view, for building a CNN policy without an environment."""

    observation_space = spaces.Box(0.0, 10.0, (3, 7, 7), np.float32)
    action_space = spaces.Discrete(3)


def make_policy(kind: str) -> ActorCriticPolicy:
    th.manual_seed(0)
    lr = lambda _: 1e-3  # noqa: E731
    if kind == "cnn":
        env = MiniGridLikeEnv()
        return ActorCriticPolicy(
            env.observation_space, env.action_space, lr, **minigrid_policy_kwargs()
        )
    if kind == "continuous":
        box = spaces.Box(-1.0, 1.0, (4,), np.float32)
        return ActorCriticPolicy(box, spaces.Box(-2.0, 2.0, (2,), np.float32), lr, net_arch=[16])
    obs_space = spaces.Box(-1.0, 1.0, (9,), np.float32)
    share = kind != "separate_extractors"
    return ActorCriticPolicy(
        obs_space, spaces.Discrete(3), lr, net_arch=[16], share_features_extractor=share
    )


def batch(policy: ActorCriticPolicy, n: int, seed: int) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    gen = th.Generator().manual_seed(seed)
    shape = policy.observation_space.shape
    x = th.rand((n, *shape), generator=gen) * (9.0 if len(shape) == 3 else 1.0)
    y = x + th.rand(x.shape, generator=gen) - 0.5
    if isinstance(policy.action_space, spaces.Discrete):
        actions = th.randint(0, int(policy.action_space.n), (n,), generator=gen)
    else:
        actions = th.rand((n, 2), generator=gen) * 2.0 - 1.0
    return x, y, actions


def grads(policy: nn.Module, loss: th.Tensor) -> dict[str, th.Tensor]:
    policy.zero_grad()
    loss.backward()
    return {k: p.grad.clone() for k, p in policy.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("kind", ["mlp", "separate_extractors", "cnn", "continuous"])
def test_joint_pass_equals_the_two_separate_passes(kind: str) -> None:
    policy = make_policy(kind)
    assert supports_joint_evaluation(policy)
    x, y, actions = batch(policy, 64, seed=1)

    values, log_prob, entropy = policy.evaluate_actions(x, actions)
    out_x, out_y = policy_output(policy, x), policy_output(policy, y)
    separate = [values, log_prob, entropy, out_x, out_y]
    weights = [
        th.randn(t.shape, generator=th.Generator().manual_seed(i)) for i, t in enumerate(separate)
    ]
    loss_separate = sum((w * t).sum() for w, t in zip(weights, separate, strict=True))
    grads_separate = grads(policy, loss_separate)

    joint = evaluate_actions_jointly(policy, x, y, actions)
    together = [joint.values, joint.log_prob, joint.entropy, joint.out_x, joint.out_y]
    for a, b in zip(separate, together, strict=True):
        assert a.shape == b.shape
        assert th.allclose(a, b, rtol=1e-5, atol=1e-6)
    loss_joint = sum((w * t).sum() for w, t in zip(weights, together, strict=True))
    grads_joint = grads(policy, loss_joint)
    assert grads_joint.keys() == grads_separate.keys()
    for key in grads_joint:
        assert th.allclose(grads_joint[key], grads_separate[key], rtol=1e-4, atol=1e-5), key
    # the policy's last distribution is the one at x, as after upstream's evaluate_actions
    assert th.allclose(policy_output_of_last(policy), joint.out_x)


def policy_output_of_last(policy: ActorCriticPolicy) -> th.Tensor:
    dist = policy.action_dist
    return dist.distribution.probs if hasattr(dist.distribution, "probs") else dist.mode()


def test_integer_image_observations_keep_the_noisy_half_unrounded() -> None:
    """uint8 images (SB3 divides them by 255): x stays uint8 in the buffer, y = x + noise is
    float; the joint pass must not cast y back to uint8."""
    space = spaces.Box(0, 255, (3, 8, 8), np.uint8)
    th.manual_seed(0)
    policy = ActorCriticPolicy(space, spaces.Discrete(3), lambda _: 1e-3, net_arch=[16])
    gen = th.Generator().manual_seed(0)
    x = th.randint(0, 256, (16, 3, 8, 8), generator=gen, dtype=th.uint8)
    y = UniformNoise(20.0)(x, generator=gen)
    assert y.dtype == th.float32 and not th.equal(y, y.round())
    actions = th.randint(0, 3, (16,), generator=gen)
    joint = evaluate_actions_jointly(policy, x, y, actions)
    values, log_prob, _ = policy.evaluate_actions(x, actions)
    assert th.allclose(joint.values, values, atol=1e-6)
    assert th.allclose(joint.log_prob, log_prob, atol=1e-6)
    assert th.allclose(joint.out_y, policy_output(policy, y), atol=1e-6)


def test_joint_critic_latent_gives_the_q_head_values() -> None:
    model = LRPPO("MlpPolicy", lava_env(), robustness=KD(UniformNoise(0.5)), **SMALL)
    x, y, actions = batch(model.policy, 16, seed=2)
    joint = evaluate_actions_jointly(model.policy, x, y, actions)
    assert th.allclose(model.policy.q_net(joint.latent_vf), q_head_values(model.policy, x))


def test_bad_shapes_are_refused() -> None:
    policy = make_policy("mlp")
    x, y, actions = batch(policy, 8, seed=0)
    with pytest.raises(ValueError, match="shape"):
        evaluate_actions_jointly(policy, x, y[:4], actions)


class BatchNormExtractor(BaseFeaturesExtractor):
    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, 8)
        self.net = nn.Sequential(nn.Linear(int(observation_space.shape[0]), 8), nn.BatchNorm1d(8))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.net(obs)


class CustomEvaluatePolicy(ActorCriticPolicy):
    def evaluate_actions(self, obs: Any, actions: th.Tensor) -> Any:
        return super().evaluate_actions(obs, actions)


def test_policies_that_differ_from_upstream_take_two_passes() -> None:
    obs_space = spaces.Box(-1.0, 1.0, (9,), np.float32)
    lr = lambda _: 1e-3  # noqa: E731
    batch_norm = ActorCriticPolicy(
        obs_space, spaces.Discrete(3), lr, features_extractor_class=BatchNormExtractor
    )
    custom = CustomEvaluatePolicy(obs_space, spaces.Discrete(3), lr)
    assert not supports_joint_evaluation(batch_norm)
    assert not supports_joint_evaluation(custom)
    assert not supports_joint_evaluation(nn.Linear(2, 2))


class JointPassSpy:
    """Counts ``lrpg_evaluate`` calls that took the joint pass (which alone returns the critic's
    latent) and those that did not."""

    def __init__(self, model: Any) -> None:
        self.joint = self.upstream = 0
        original = model.lrpg_evaluate

        def spy(rollout_data: Any, actions: th.Tensor) -> Any:
            out = original(rollout_data, actions)
            if out.latent_vf is not None:
                self.joint += 1
            else:
                self.upstream += 1
            return out

        model.lrpg_evaluate = spy


def test_lr_ppo_takes_the_joint_pass_after_the_warm_up_only() -> None:
    # 10 updates (at 64, 128, ..., 640 steps) of 2 epochs x 2 minibatches; warm-up 1/2: the
    # first 5 updates are upstream's, the robust term is on for the last 5
    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 0.5},
        **SMALL,
    )
    spy = JointPassSpy(model)
    model.learn(640)
    assert (spy.upstream, spy.joint) == (5 * 4, 5 * 4)


@pytest.mark.parametrize("limit", [0, 31])
def test_minibatches_above_the_limit_take_two_passes(limit: int) -> None:
    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 0.0},
        **SMALL,
    )
    model.joint_pass_max_batch = limit
    spy = JointPassSpy(model)
    model.learn(128)
    assert spy.joint == 0 and spy.upstream == 2 * 2 * 2


@pytest.mark.parametrize(
    ("algo", "robustness"),
    [
        (LRPPO, KT(UniformNoise(0.5))),
        (LRPPO, KT(UniformNoise(0.5), gradient="disturbed")),
        (LRPPO, KD(UniformNoise(0.5))),
        (LRA2C, KT(UniformNoise(0.5), gradient="disturbed")),
    ],
    ids=["ppo-kt-paper", "ppo-kt-clean", "ppo-kd", "a2c-kt-clean"],
)
def test_joint_and_two_pass_training_agree_to_rounding(algo: type, robustness: Any) -> None:
    """Same seed, same noise draws: the two implementations give the same training run up to
    floating-point rounding (256 steps: 4 PPO updates of 4 minibatches, 8 A2C updates)."""
    kw = dict(SMALL) if algo is LRPPO else dict(n_steps=16, seed=3, device="cpu")
    states, logs = [], []
    for limit in (128, 0):
        model = algo(
            "MlpPolicy",
            lava_env(),
            robustness=robustness,
            lexicographic={"warmup_fraction": 0.0},
            **kw,
        )
        model.joint_pass_max_batch = limit
        spy = JointPassSpy(model)
        model.learn(256)
        assert (spy.joint > 0) == (limit > 0)
        states.append(policy_state(model))
        logs.append(dict(model.logger.name_to_value))
    for key in states[0]:
        assert th.allclose(states[0][key], states[1][key], rtol=1e-4, atol=1e-5), key
    assert logs[0]["train/robust_loss"] == pytest.approx(logs[1]["train/robust_loss"], rel=1e-4)
    assert logs[0]["train/lambda"] == pytest.approx(logs[1]["train/lambda"], abs=1e-6)


def test_joint_pass_is_not_used_by_upstream_ppo_or_without_robustness() -> None:
    model = LRPPO("MlpPolicy", lava_env(), lexicographic={"warmup_fraction": 0.0}, **SMALL)
    spy = JointPassSpy(model)
    model.learn(64)
    assert spy.joint == 0 and spy.upstream == 2 * 2
    assert not hasattr(PPO, "lrpg_evaluate")
