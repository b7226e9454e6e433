"""Tests of K_T (eqs. 6-7) and K_D (Section 6): hand-worked values and gradient paths."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.distributions import CategoricalDistribution, DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.sac.policies import Actor

from lrpg.disturbances.base import Perturbation
from lrpg.objectives import KD, KT
from lrpg.policy_adapter import distribution_output, policy_output


class Shift(Perturbation):
    """Deterministic kernel y = x + delta."""

    def __init__(self, delta: float) -> None:
        self.delta = delta

    def perturb(self, obs, policy=None, generator=None):  # type: ignore[no-untyped-def]
        return obs + self.delta


class RandomShift(Perturbation):
    def perturb(self, obs, policy=None, generator=None):  # type: ignore[no-untyped-def]
        return obs + th.rand(obs.shape, generator=generator) - 0.5


class LinearPolicy:
    """pi(x) = softmax(x @ W): small enough to work out by hand."""

    def __init__(self, weight: th.Tensor) -> None:
        self.weight = weight

    def get_distribution(self, obs: th.Tensor) -> CategoricalDistribution:
        return CategoricalDistribution(self.weight.shape[1]).proba_distribution(obs @ self.weight)


def test_kt_hand_worked_value_and_paper_gradient() -> None:
    # x = 0: logits (0, 0) -> pi(x) = (1/2, 1/2); y = ln 3 (one feature): logits (ln 3, 0) -> (3/4, 1/4).
    w = th.tensor([[1.0, 0.0]], requires_grad=True)
    policy = LinearPolicy(w)
    x = th.zeros(1, 1)
    result = KT(Shift(float(np.log(3.0)))).loss(policy, x)
    assert result.loss.item() == pytest.approx(0.5 * (0.25**2 + 0.25**2))
    assert result.value == pytest.approx(0.0625)
    assert result.diagnostics["mean_abs_diff"] == pytest.approx(0.25)
    result.loss.backward()
    # paper: gradient only through pi(x), and pi(x) does not depend on w at x = 0.
    assert th.equal(w.grad, th.zeros_like(w))


def test_kt_gradient_paths_on_outputs() -> None:
    out_x = th.tensor([[0.5, 0.5], [1.0, 0.0]], requires_grad=True)
    out_y = th.tensor([[0.75, 0.25], [0.0, 1.0]], requires_grad=True)
    kt = KT(Shift(0.0), target="paper")
    kt.loss_from_outputs(out_x, out_y).loss.backward()
    assert th.allclose(out_x.grad, (out_x - out_y).detach() / 2)  # mean over a batch of 2
    assert out_y.grad is None
    out_x.grad = None
    KT(Shift(0.0), target="clean").loss_from_outputs(out_x, out_y).loss.backward()
    assert out_x.grad is None
    assert th.allclose(out_y.grad, (out_y - out_x).detach() / 2)


def test_kt_on_sb3_policy_matches_manual_computation() -> None:
    th.manual_seed(0)
    space = gym.spaces.Box(-5, 5, (3,), np.float32)
    policy = ActorCriticPolicy(space, gym.spaces.Discrete(4), lambda _: 1e-3)
    x = th.randn(16, 3)
    gen = th.Generator().manual_seed(7)
    result = KT(RandomShift()).loss(policy, x, generator=gen)
    gen = th.Generator().manual_seed(7)
    y = RandomShift()(x, generator=gen)
    p_x = policy.get_distribution(x).distribution.probs
    p_y = policy.get_distribution(y).distribution.probs
    manual = 0.5 * ((p_x - p_y) ** 2).sum(dim=1).mean()
    assert result.loss.item() == pytest.approx(manual.item(), rel=1e-6)
    assert KT(Shift(0.0)).loss(policy, x).value == 0.0


def test_kt_continuous_uses_mean_actions_and_tanh_for_sac() -> None:
    th.manual_seed(0)
    obs_space = gym.spaces.Box(-5, 5, (3,), np.float32)
    act_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    ppo_policy = ActorCriticPolicy(obs_space, act_space, lambda _: 1e-3)
    x = th.randn(8, 3)
    dist = ppo_policy.get_distribution(x)
    assert isinstance(dist, DiagGaussianDistribution)
    assert th.equal(distribution_output(dist), dist.distribution.mean)
    # SB3 reuses one distribution object per policy: read the means before the next forward pass.
    mu_x = dist.distribution.mean.detach().clone()
    mu_y = ppo_policy.get_distribution(x + 1.0).distribution.mean.detach().clone()
    result = KT(Shift(1.0)).loss(ppo_policy, x)
    assert result.value == pytest.approx(
        (0.5 * ((mu_x - mu_y) ** 2).sum(1)).mean().item(), rel=1e-6
    )

    from stable_baselines3.common.torch_layers import FlattenExtractor

    extractor = FlattenExtractor(obs_space)
    actor = Actor(obs_space, act_space, [16], extractor, features_dim=3)
    out = policy_output(actor, x)
    assert th.allclose(
        out, actor(x, deterministic=True)
    )  # SAC's deterministic action is tanh(mean)
    assert out.abs().max() < 1.0


def test_policy_output_rejects_unknown_policy() -> None:
    with pytest.raises(ValueError, match="actor-critic policy"):
        policy_output(object(), th.zeros(1, 1))


def test_kt_kd_validation() -> None:
    with pytest.raises(ValueError, match="target must be"):
        KT(Shift(0.0), target="noisy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kernel must be"):
        KT(lambda x: x)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gradient must be"):
        KD(Shift(0.0), gradient="x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Discrete"):
        KD.check_action_space(gym.spaces.Box(-1, 1, (2,)))
    KD.check_action_space(gym.spaces.Discrete(3))
    with pytest.raises(ValueError, match="same"):
        KD(Shift(0.0)).disadvantage(th.ones(2, 3), th.ones(2, 3), th.ones(2, 2))
    with pytest.raises(ValueError, match="torch.Tensor"):
        KT(Shift(0.0)).loss(LinearPolicy(th.ones(1, 2)), {"a": th.zeros(1, 1)})  # type: ignore[arg-type]


def test_kd_hand_worked_and_gradient_paths() -> None:
    probs_x = th.tensor([[1.0, 0.0]], requires_grad=True)
    probs_y = th.tensor([[0.5, 0.5]], requires_grad=True)
    q = th.tensor([[1.0, 0.0]], requires_grad=True)
    kd = KD(Shift(0.0))
    result = kd.loss_from_outputs(probs_x, probs_y, q)
    assert result.value == pytest.approx(0.125)  # D = 1 - 0.5
    assert result.diagnostics["mean_abs_disadvantage"] == pytest.approx(0.5)
    result.loss.backward()
    assert probs_x.grad is None and q.grad is None  # Q is a constant, pi(x) too by default
    assert th.allclose(probs_y.grad, th.tensor([[-0.5, 0.0]]))  # dL/dpi(y) = -D * Q
    probs_y.grad = None
    KD(Shift(0.0), gradient="clean").loss_from_outputs(probs_x, probs_y, q).loss.backward()
    assert probs_y.grad is None and th.allclose(probs_x.grad, th.tensor([[0.5, 0.0]]))
    probs_x.grad = None
    KD(Shift(0.0), gradient="both").loss_from_outputs(probs_x, probs_y, q).loss.backward()
    assert probs_x.grad is not None and probs_y.grad is not None


def test_kd_on_linear_policy() -> None:
    w = th.tensor([[1.0, 0.0]], requires_grad=True)
    q = th.tensor([[2.0, 0.0]])
    result = KD(Shift(float(np.log(3.0)))).loss(LinearPolicy(w), th.zeros(1, 1), q)
    # pi(x) = (1/2, 1/2), pi(y) = (3/4, 1/4): D = (1/2 - 3/4) * 2 = -1/2
    assert result.value == pytest.approx(0.125)
    result.loss.backward()
    assert w.grad is not None and w.grad.abs().sum() > 0  # gradient reaches pi(y)


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 8), st.integers(2, 5), st.integers(0, 2**31 - 1))
def test_kt_is_bounded_for_probabilities(batch: int, n_actions: int, seed: int) -> None:
    gen = th.Generator().manual_seed(seed)
    p = th.softmax(th.randn(batch, n_actions, generator=gen) * 3, dim=1)
    q = th.softmax(th.randn(batch, n_actions, generator=gen) * 3, dim=1)
    value = KT(Shift(0.0)).loss_from_outputs(p, q).value
    assert 0.0 <= value <= 1.0  # 1/2 ||p - q||^2 <= 1/2 * 2
    assert KT(Shift(0.0)).loss_from_outputs(p, p).value == 0.0


@pytest.mark.parametrize("target", ["paper", "clean"])
def test_kt_reuses_a_given_clean_output(target: str) -> None:
    th.manual_seed(0)
    space = gym.spaces.Box(-5, 5, (3,), np.float32)
    policy = ActorCriticPolicy(space, gym.spaces.Discrete(4), lambda _: 1e-3)
    x = th.randn(16, 3)
    kt = KT(RandomShift(), target=target)
    fresh = kt.loss(policy, x, generator=th.Generator().manual_seed(1))
    clean = policy.get_distribution(x).distribution.probs
    reused = kt.loss(policy, x, generator=th.Generator().manual_seed(1), clean_output=clean)
    assert reused.value == pytest.approx(fresh.value, rel=1e-6)
    # the gradient side only is built with autograd
    assert reused.loss.requires_grad
    with pytest.raises(ValueError, match="batch size 16, expected 8"):
        kt.loss(policy, x[:8], clean_output=clean)
    kd = KD(RandomShift())
    q = th.randn(16, 4)
    fresh_d = kd.loss(policy, x, q, generator=th.Generator().manual_seed(2))
    reused_d = kd.loss(policy, x, q, generator=th.Generator().manual_seed(2), clean_probs=clean)
    assert reused_d.value == pytest.approx(fresh_d.value, rel=1e-6)


def test_module_doctests() -> None:
    import doctest

    import lrpg.objectives

    result = doctest.testmod(lrpg.objectives, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 8), st.integers(2, 5), st.floats(-100, 100), st.integers(0, 2**31 - 1))
def test_kd_is_invariant_to_a_constant_shift_of_q(
    batch: int, n_actions: int, shift: float, seed: int
) -> None:
    # sum_u (pi(x,u) - pi(y,u)) (Q(x,u) + c) = D: both policies sum to 1, so only advantages matter.
    gen = th.Generator().manual_seed(seed)
    p = th.softmax(th.randn(batch, n_actions, generator=gen).double(), dim=1)
    q = th.softmax(th.randn(batch, n_actions, generator=gen).double(), dim=1)
    values = th.randn(batch, n_actions, generator=gen).double()
    kd = KD(Shift(0.0))
    d = kd.disadvantage(p, q, values)
    assert th.allclose(kd.disadvantage(p, q, values + shift), d, atol=1e-9)
    assert th.equal(kd.disadvantage(p, p, values), th.zeros(batch, dtype=th.float64))


def test_models_pickled_with_the_old_target_word_load_with_its_gradient_side() -> None:
    """Objects saved before the rename hold ``target``; unpickling gives the same side."""
    for target, gradient in (("paper", "clean"), ("clean", "disturbed")):
        old = KT.__new__(KT)
        old.__setstate__({"kernel": Shift(0.0), "target": target})
        assert old.gradient == gradient and not hasattr(old, "target")
    with pytest.warns(FutureWarning, match="gradient='disturbed'"):
        assert KT(Shift(0.0), target="clean").gradient == "disturbed"
    with pytest.raises(ValueError, match="disagree"):
        KT(Shift(0.0), gradient="clean", target="clean")
