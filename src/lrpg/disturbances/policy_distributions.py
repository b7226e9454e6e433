"""Action distributions of SB3 policies as plain ``torch.distributions`` objects.

Attacks need ``pi(. | x)`` as a differentiable function of the observation. SB3's own
``policy.get_distribution(obs)`` returns the policy's *shared* ``action_dist`` object, mutated in
place at every call, so calling it inside an attack would silently change a distribution the
caller may still hold (SA-PPO computes its loss around the attack). This module rebuilds the
same distributions from the policy's networks without touching that state.

Supported: :class:`~stable_baselines3.common.policies.ActorCriticPolicy` (PPO, A2C and
subclasses) with Categorical, MultiCategorical, Bernoulli, diagonal-Gaussian and gSDE action
distributions, and :class:`~stable_baselines3.sac.policies.SACPolicy`, whose squashed Gaussian
is represented by the Gaussian *before* the tanh: tanh is a bijection, and the KL divergence is
invariant under a common bijection, so ``KL(tanh N1 || tanh N2) = KL(N1 || N2)``.

A custom policy can take part by defining ``action_distributions(obs) -> list[Distribution]``.
"""

from __future__ import annotations

from typing import Any

import torch
from stable_baselines3.common import distributions as sb3_dist
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.sac.policies import SACPolicy
from torch.distributions import Bernoulli, Categorical, Distribution, Independent, Normal


def as_policy(policy: Any) -> Any:
    """Accept an SB3 algorithm or a policy; return the policy (``model.policy`` for models)."""
    if policy is None:
        raise ValueError("this attack needs the policy: pass policy=model.policy")
    if isinstance(policy, BaseAlgorithm):
        return policy.policy
    return policy


def _gsde_normal(
    dist: sb3_dist.StateDependentNoiseDistribution,
    mean_actions: torch.Tensor,
    log_std: torch.Tensor,
    latent_sde: torch.Tensor,
) -> Normal:
    """The Normal that ``StateDependentNoiseDistribution.proba_distribution`` builds."""
    latent = latent_sde if dist.learn_features else latent_sde.detach()
    variance = torch.mm(latent**2, dist.get_std(log_std) ** 2)
    return Normal(mean_actions, torch.sqrt(variance + dist.epsilon))


def _actor_critic_distributions(policy: ActorCriticPolicy, obs: torch.Tensor) -> list[Distribution]:
    pre = preprocess_obs(obs, policy.observation_space, normalize_images=policy.normalize_images)
    latent_pi = policy.mlp_extractor.forward_actor(policy.pi_features_extractor(pre))
    out = policy.action_net(latent_pi)
    dist = policy.action_dist
    if isinstance(dist, sb3_dist.StateDependentNoiseDistribution):
        return [Independent(_gsde_normal(dist, out, policy.log_std, latent_pi), 1)]
    if isinstance(dist, sb3_dist.DiagGaussianDistribution):
        return [Independent(Normal(out, torch.ones_like(out) * policy.log_std.exp()), 1)]
    if isinstance(dist, sb3_dist.CategoricalDistribution):
        return [Categorical(logits=out, validate_args=False)]
    if isinstance(dist, sb3_dist.MultiCategoricalDistribution):
        splits = torch.split(out, list(dist.action_dims), dim=1)
        return [Categorical(logits=s, validate_args=False) for s in splits]
    if isinstance(dist, sb3_dist.BernoulliDistribution):
        return [Independent(Bernoulli(logits=out), 1)]
    raise ValueError(f"unsupported SB3 action distribution {type(dist).__name__}")


def _sac_distributions(policy: SACPolicy, obs: torch.Tensor) -> list[Distribution]:
    actor = policy.actor
    mean_actions, log_std, kwargs = actor.get_action_dist_params(obs)
    if actor.use_sde:
        normal = _gsde_normal(actor.action_dist, mean_actions, log_std, kwargs["latent_sde"])
    else:
        normal = Normal(mean_actions, torch.ones_like(mean_actions) * log_std.exp())
    # pre-tanh Gaussian: KL is invariant under the common bijection tanh (module docstring)
    return [Independent(normal, 1)]


def action_distributions(policy: Any, obs: torch.Tensor) -> list[Distribution]:
    """``pi(. | obs)`` as a list of independent torch distributions, batched over ``obs``.

    Each element has batch shape ``(n,)`` (event dimensions already folded in), so the KL of
    the joint distribution is the sum of the elements' KLs.

    :raises ValueError: for policies without an action distribution (DQN, TD3, DDPG).
    """
    policy = as_policy(policy)
    custom = getattr(policy, "action_distributions", None)
    if callable(custom):
        return list(custom(obs))
    if isinstance(policy, ActorCriticPolicy):
        return _actor_critic_distributions(policy, obs)
    if isinstance(policy, SACPolicy):
        return _sac_distributions(policy, obs)
    raise ValueError(
        f"policy {type(policy).__name__} has no action distribution; KL attacks need an "
        "ActorCriticPolicy (PPO, A2C), a SACPolicy, or a policy with action_distributions(obs)"
    )


def policy_kl(policy: Any, obs: torch.Tensor, obs_other: torch.Tensor) -> torch.Tensor:
    """Per-sample ``KL(pi(. | obs) || pi(. | obs_other))``, shape ``(n,)``.

    Gradients flow through both arguments; detach ``obs``'s side yourself when it is fixed.
    """
    clean = action_distributions(policy, obs)
    other = action_distributions(policy, obs_other)
    return kl_between(clean, other)


def _kl(p: Distribution, q: Distribution) -> torch.Tensor:
    if isinstance(p, Categorical) and isinstance(q, Categorical):
        # sum_u p_u (log p_u - log q_u): torch's version also masks zero probabilities, which
        # finite logits never produce; this is ~2x faster inside the attack's loop
        return (p.probs * (p.logits - q.logits)).sum(-1)
    return torch.distributions.kl_divergence(p, q)


def kl_between(p: list[Distribution], q: list[Distribution]) -> torch.Tensor:
    """Sum of the element-wise KLs of two lists from :func:`action_distributions`."""
    total = _kl(p[0], q[0])
    for p_i, q_i in zip(p[1:], q[1:], strict=True):
        total = total + _kl(p_i, q_i)
    return total


def detached(dists: list[Distribution]) -> list[Distribution]:
    """Copies of ``dists`` whose parameters are detached (a fixed reference ``pi(. | x)``)."""
    out: list[Distribution] = []
    for d in dists:
        inner = d.base_dist if isinstance(d, Independent) else d
        if isinstance(inner, Normal):
            new: Distribution = Normal(inner.loc.detach(), inner.scale.detach())
        elif isinstance(inner, Categorical):
            new = Categorical(logits=inner.logits.detach(), validate_args=False)
        elif isinstance(inner, Bernoulli):
            new = Bernoulli(logits=inner.logits.detach())
        else:
            raise ValueError(f"cannot detach distribution {type(inner).__name__}")
        if isinstance(d, Independent):
            new = Independent(new, d.reinterpreted_batch_ndims)
        out.append(new)
    return out


def state_value(policy: Any, obs: torch.Tensor, obs_clean: torch.Tensor) -> torch.Tensor:
    """The critic's estimate of acting on ``obs`` (a possibly perturbed view), shape ``(n,)``.

    ActorCriticPolicy: ``V(obs)``, the quantity SA-PPO's critic attack minimises. SACPolicy:
    ``min_i Q_i(obs_clean, mu(obs))``, the value of the deterministic action taken at the
    perturbed view in the true state (Pattanaik et al. 2018, as in SA-DDPG's critic attack).
    """
    policy = as_policy(policy)
    if isinstance(policy, ActorCriticPolicy):
        return policy.predict_values(obs).reshape(-1)
    if isinstance(policy, SACPolicy):
        action = policy.actor(obs, deterministic=True)
        q_values = policy.critic(obs_clean, action)
        return torch.min(torch.cat(q_values, dim=1), dim=1).values
    raise ValueError(
        f"policy {type(policy).__name__} has no critic usable by CriticAttack; expected an "
        "ActorCriticPolicy (PPO, A2C) or a SACPolicy"
    )
