"""Attacks: they stay in the ball, beat random search, and leave the policy untouched."""

from __future__ import annotations

import time

import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid environments)
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from minigrid.wrappers import ImgObsWrapper
from stable_baselines3 import DQN, PPO, SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import ActorCriticPolicy
from torch.distributions import Categorical, Normal, kl_divergence

from lrpg.disturbances import CriticAttack, KLAttack, RandomAttack, action_distributions, policy_kl

BOX16 = gym.spaces.Box(-10.0, 10.0, (16,), np.float32)


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def hand_built_policy(action_space: gym.Space, dim: int = 16) -> ActorCriticPolicy:
    """A linear policy (no hidden layer) with hand-set weights W[a, j] = cos(a + 2 j)."""
    space = gym.spaces.Box(-10.0, 10.0, (dim,), np.float32)
    policy = ActorCriticPolicy(space, action_space, lambda _: 1e-3, net_arch=[])
    with torch.no_grad():
        rows = policy.action_net.weight.shape[0]
        a = torch.arange(rows, dtype=torch.float32)[:, None]
        j = torch.arange(dim, dtype=torch.float32)[None, :]
        policy.action_net.weight.copy_(torch.cos(a + 2 * j))
        policy.action_net.bias.zero_()
        if hasattr(policy, "log_std"):
            policy.log_std.fill_(-0.5)
    return policy


def sphere_points(x: torch.Tensor, eps: float, norm: str, g: torch.Generator) -> torch.Tensor:
    """x + a random perturbation of norm exactly eps (a random corner of the cube for Linf)."""
    d = torch.randn(x.shape, generator=g)
    if norm == "linf":
        return x + d.sign() * eps
    return x + d / d.flatten(1).norm(dim=1).reshape(-1, *([1] * (x.dim() - 1))) * eps


def best_of_random(policy, x: torch.Tensor, eps: float, norm: str, n: int = 20) -> torch.Tensor:
    g = gen(12345)
    with torch.no_grad():
        kls = [policy_kl(policy, x, sphere_points(x, eps, norm, g)) for _ in range(n)]
    return torch.stack(kls).amax(dim=0)


def assert_beats_random_search(
    policy, x: torch.Tensor, eps: float, norm: str, min_fraction: float = 1.0, **kwargs
) -> float:
    """Pass bar: the attack's mean KL over the states is at least 1.5x the mean of the per-state
    best of 20 random perturbations of the same size (on the sphere / at cube corners, where
    random KLs are largest), and the attack is at least as high state by state on
    ``min_fraction`` of the states. Returns that fraction."""
    adv = KLAttack(eps, norm=norm, **kwargs).perturb(x, policy=policy, generator=gen(1))
    with torch.no_grad():
        kl_attack = policy_kl(policy, x, adv)
    kl_random = best_of_random(policy, x, eps, norm)
    fraction = (kl_attack >= kl_random).float().mean().item()
    assert kl_attack.mean() >= 1.5 * kl_random.mean()
    assert fraction >= min_fraction, f"{norm} eps={eps}: attack >= random on {fraction:.3f}"
    return fraction


def ball_norm(delta: torch.Tensor, norm: str) -> torch.Tensor:
    flat = delta.flatten(1)
    return flat.norm(dim=1) if norm == "l2" else flat.abs().amax(dim=1)


@pytest.mark.parametrize("norm", ["l2", "linf"])
@pytest.mark.parametrize("space", [gym.spaces.Discrete(4), gym.spaces.Box(-1, 1, (3,))])
def test_kl_attack_beats_random_search_on_hand_built_policy(norm: str, space) -> None:
    """A linear policy in 16 dimensions. Its softmax KL is convex in the perturbation, so it has
    local maxima on the sphere, and a 10-step local search loses to 20 random draws on a few
    states at large eps: the state-by-state bar is 95% (measured: 97-100%)."""
    policy = hand_built_policy(space)
    x = torch.randn(256, 16, generator=gen(0))
    for eps in (0.1, 0.5):
        assert_beats_random_search(policy, x, eps if norm == "l2" else eps / 4, norm, 0.95)


def test_restarts_recover_the_states_a_single_start_loses() -> None:
    policy = hand_built_policy(gym.spaces.Discrete(4))
    x = torch.randn(256, 16, generator=gen(0))
    single = assert_beats_random_search(policy, x, 2.0, "l2", 0.75)
    several = assert_beats_random_search(policy, x, 2.0, "l2", 0.75, restarts=8)
    assert several > single


@pytest.fixture(scope="module")
def trained_minigrid_ppo() -> tuple[PPO, torch.Tensor]:
    """PPO trained for 4096 steps (~2 s) on LavaGap's flattened symbolic image (147 dims),
    and 256 observations visited by it."""
    torch.manual_seed(0)

    def make() -> gym.Env:
        env = gym.wrappers.FlattenObservation(ImgObsWrapper(gym.make("MiniGrid-LavaGapS6-v0")))
        space = gym.spaces.Box(0.0, 10.0, (147,), np.float32)
        return gym.wrappers.TransformObservation(env, lambda o: o.astype(np.float32), space)

    venv = make_vec_env(make, n_envs=4, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=4, seed=0, device="cpu")
    model.learn(4096)
    obs, visited = venv.reset(), []
    for _ in range(64):
        visited.append(obs)
        obs = venv.step(model.predict(obs, deterministic=True)[0])[0]
    return model, torch.as_tensor(np.concatenate(visited))


@pytest.mark.parametrize("norm, eps", [("l2", 0.5), ("l2", 2.0), ("linf", 0.1), ("linf", 0.5)])
def test_kl_attack_beats_random_search_on_trained_policy(trained_minigrid_ppo, norm, eps) -> None:
    model, x = trained_minigrid_ppo
    assert_beats_random_search(model.policy, x, eps, norm)


@settings(max_examples=30, deadline=None)
@given(
    eps=st.floats(1e-3, 5.0),
    norm=st.sampled_from(["l2", "linf"]),
    method=st.sampled_from(["sgld", "pgd"]),
    batch=st.integers(1, 8),
    seed=st.integers(0, 2**31),
)
def test_attacks_never_leave_the_ball(eps, norm, method, batch, seed) -> None:
    policy = hand_built_policy(gym.spaces.Discrete(3))
    x = torch.randn(batch, 16, generator=gen(seed)) * 3
    attacks = [
        KLAttack(eps, norm=norm, method=method, step_size=eps),  # big steps stress projection
        CriticAttack(eps, norm=norm, method=method),
        RandomAttack(eps, norm=norm),
    ]
    for attack in attacks:
        y = attack.perturb(x, policy=policy, generator=gen(seed + 1))
        assert y.shape == x.shape and y.dtype == x.dtype
        # up to the float32 rounding of x + delta: a few ulps of |x| per coordinate
        rounding = 4 * torch.finfo(x.dtype).eps * x.abs().max().item() * 16**0.5
        assert (ball_norm(y - x, norm) <= eps * (1 + 1e-5) + rounding).all()


def test_attack_leaves_no_gradients_and_restores_training_mode() -> None:
    policy = hand_built_policy(gym.spaces.Discrete(3))
    policy.set_training_mode(True)
    before = [p.detach().clone() for p in policy.parameters()]
    x = torch.randn(32, 16, generator=gen())
    y = KLAttack(1.0).perturb(x, policy=policy, generator=gen())
    assert not y.requires_grad and y.grad_fn is None
    assert all(p.grad is None for p in policy.parameters())
    assert all(torch.equal(a, p) for a, p in zip(before, policy.parameters(), strict=True))
    assert policy.training
    policy.set_training_mode(False)
    CriticAttack(1.0).perturb(x, policy=policy)
    assert not policy.training and all(p.grad is None for p in policy.parameters())


def test_attack_does_not_disturb_a_distribution_the_caller_holds() -> None:
    """SB3's get_distribution returns a shared, mutable object: the attack must not touch it."""
    policy = hand_built_policy(gym.spaces.Discrete(3))
    x = torch.randn(8, 16, generator=gen())
    held = policy.get_distribution(x)
    logits = held.distribution.logits.clone()
    KLAttack(2.0).perturb(x, policy=policy, generator=gen())
    assert torch.equal(held.distribution.logits, logits)


def test_attack_is_deterministic_given_a_generator_and_accepts_models() -> None:
    model = PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu")
    x = torch.randn(16, 4, generator=gen())
    a = KLAttack(0.3).perturb(x, policy=model, generator=gen(4))
    b = KLAttack(0.3).perturb(x, policy=model.policy, generator=gen(4))
    assert torch.equal(a, b)


def test_action_distributions_match_sb3() -> None:
    x = torch.randn(8, 16, generator=gen())
    for space in (
        gym.spaces.Discrete(4),
        gym.spaces.Box(-1, 1, (3,)),
        gym.spaces.MultiDiscrete([2, 3]),
    ):
        policy = hand_built_policy(space)
        ours = action_distributions(policy, x)
        actions = policy.get_distribution(x).sample()
        log_prob_sb3 = policy.get_distribution(x).log_prob(actions)
        if isinstance(space, gym.spaces.MultiDiscrete):
            log_prob = sum(d.log_prob(a) for d, a in zip(ours, actions.unbind(1), strict=True))
        else:
            log_prob = ours[0].log_prob(actions)
        torch.testing.assert_close(log_prob, log_prob_sb3)


def test_sac_kl_is_the_kl_of_the_gaussians_before_tanh() -> None:
    model = SAC("MlpPolicy", "Pendulum-v1", seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    x = torch.randn(6, 3, generator=gen())
    y = x + 0.5 * torch.randn(6, 3, generator=gen(1))
    with torch.no_grad():
        mean_x, log_std_x, _ = model.actor.get_action_dist_params(x)
        mean_y, log_std_y, _ = model.actor.get_action_dist_params(y)
        expected = kl_divergence(
            Normal(mean_x, log_std_x.exp()), Normal(mean_y, log_std_y.exp())
        ).sum(1)
        torch.testing.assert_close(policy_kl(model.policy, x, y), expected)
    adv = KLAttack(0.5).perturb(x, policy=model.policy, generator=gen())
    assert (ball_norm(adv - x, "l2") <= 0.5 + 1e-6).all()
    with torch.no_grad():
        assert (policy_kl(model.policy, x, adv) > 0).all()
    CriticAttack(0.5).perturb(x, policy=model.policy)  # runs through Q(x, mu(x~))


@pytest.mark.parametrize("norm", ["l2", "linf"])
def test_critic_attack_lowers_the_value_below_random_perturbations(
    trained_minigrid_ppo, norm
) -> None:
    """Pass bar: on every visited state, V(x~) is at most the lowest V of 20 random views."""
    model, x = trained_minigrid_ppo
    eps = 1.0 if norm == "l2" else 0.2
    values = model.policy.predict_values
    with torch.no_grad():
        v_attack = values(CriticAttack(eps, norm=norm).perturb(x, policy=model, generator=gen()))
        v_random = torch.stack(
            [values(sphere_points(x, eps, norm, gen(s))) for s in range(20)]
        ).amin(dim=0)
        v_clean = values(x)
    assert (v_attack <= v_random).all()
    assert (v_attack < v_clean).all()


def test_random_attack_is_uniform_in_the_l2_ball() -> None:
    """The radius of a uniform point in a d-ball has CDF (r / eps)^d: mean d / (d + 1) eps."""
    d, eps = 5, 2.0
    x = torch.zeros(40_000, d)
    r = ball_norm(RandomAttack(eps).perturb(x, generator=gen()) - x, "l2")
    assert r.mean().item() == pytest.approx(d / (d + 1) * eps, rel=5e-3)
    assert (r <= eps + 1e-6).all()
    assert (r < eps * 0.5).float().mean().item() == pytest.approx(0.5**d, abs=3e-3)
    y = RandomAttack(eps, norm="linf").perturb(x, generator=gen())
    assert y.abs().max() <= eps and y.std().item() == pytest.approx(eps / 3**0.5, rel=5e-3)


def test_batched_attack_is_fast() -> None:
    """SA-PPO attacks each minibatch: 256 observations, 10 SGLD steps, a 64x64 MLP."""
    model = PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu")
    x = torch.randn(256, 4, generator=gen())
    start = time.perf_counter()
    KLAttack(0.5).perturb(x, policy=model.policy, generator=gen())
    assert time.perf_counter() - start < 0.5  # ~10 ms on an idle core


@pytest.mark.parametrize("bad", [0.0, -0.5, float("nan")])
def test_bad_eps_raises(bad) -> None:
    for cls in (KLAttack, CriticAttack, RandomAttack):
        with pytest.raises(ValueError, match="eps"):
            cls(bad)


def test_bad_norm_method_steps_raise() -> None:
    with pytest.raises(ValueError, match="norm"):
        KLAttack(1.0, norm="l1")
    with pytest.raises(ValueError, match="method"):
        KLAttack(1.0, method="adam")
    with pytest.raises(ValueError, match="steps"):
        KLAttack(1.0, steps=0)
    with pytest.raises(ValueError, match="step_size"):
        KLAttack(1.0, step_size=-1.0)


def test_attack_on_policy_without_distribution_raises() -> None:
    dqn = DQN("MlpPolicy", "CartPole-v1", device="cpu")
    with pytest.raises(ValueError, match="no action distribution"):
        KLAttack(0.5).perturb(torch.zeros(2, 4), policy=dqn.policy)
    with pytest.raises(ValueError, match="needs the policy"):
        KLAttack(0.5).perturb(torch.zeros(2, 4))
    with pytest.raises(ValueError, match="critic"):
        CriticAttack(0.5).perturb(torch.zeros(2, 4), policy=dqn.policy)


@pytest.mark.parametrize("norm", ["l2", "linf"])
def test_per_sample_radii(norm: str) -> None:
    """perturb_radii: sample i stays in its own ball; equal radii reproduce perturb exactly."""
    policy = hand_built_policy(gym.spaces.Discrete(3))
    x = torch.randn(30, 16, generator=gen())
    radii = torch.tensor([0.5, 1.0, 2.0]).repeat(10)
    attack = KLAttack(1.0, norm=norm)
    y = attack.perturb_radii(x, radii, policy=policy, generator=gen(2))
    assert (ball_norm(y - x, norm) <= radii * (1 + 1e-5)).all()
    assert (ball_norm(y - x, norm) > 0.9 * radii).all()  # the KL maximum is on the boundary
    same = attack.perturb_radii(x, torch.full((30,), 1.0), policy=policy, generator=gen(2))
    assert torch.equal(same, attack.perturb(x, policy=policy, generator=gen(2)))
    assert (
        KLAttack(0.5).merge_key()
        == KLAttack(2.0).merge_key()
        != KLAttack(1.0, norm="linf").merge_key()
    )
    with pytest.raises(ValueError, match="radii"):
        attack.perturb_radii(x, torch.zeros(30), policy=policy)


class _OneDNNRecorder:
    """A linear categorical policy that records oneDNN's flag at every evaluation."""

    def __init__(self, fail: bool = False) -> None:
        self.weight = torch.randn(16, 3, generator=gen())
        self.seen: list[bool] = []
        self.fail = fail

    def action_distributions(self, obs: torch.Tensor) -> list[Categorical]:
        self.seen.append(torch.backends.mkldnn.enabled)
        if self.fail and len(self.seen) > 1:
            raise RuntimeError("boom")
        return [Categorical(logits=obs @ self.weight)]


@pytest.mark.parametrize("batch", [1, 5, 64])
def test_attacks_leave_the_global_onednn_flag_alone(batch: int) -> None:
    """No global torch flag is flipped inside an attack (not thread-safe): the policy is always
    evaluated under the caller's setting, whatever the batch size."""
    x = torch.randn(batch, 16, generator=gen())
    for enabled in (True, False):
        with torch.backends.mkldnn.flags(enabled=enabled):
            policy = _OneDNNRecorder()
            KLAttack(1.0, steps=3).perturb(x, policy=policy, generator=gen())
            assert len(policy.seen) == 5 and set(policy.seen) == {enabled}  # reference + 4
