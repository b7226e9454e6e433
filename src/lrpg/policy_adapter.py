"""What an SB3 policy computes at an observation: the one adapter every layer uses.

The attacks (:mod:`lrpg.disturbances.attacks`), the robust objectives (:mod:`lrpg.objectives`)
and the algorithms (:mod:`lrpg.algorithms`) all need to "run the policy at obs": its action
distribution as a differentiable function of the observation, the probabilities or mean actions
that K_T compares, the value and K_D's Q head, and, for LR-PPO / LR-A2C, a joint pass over the
clean and the disturbed minibatch. This module is where that is written, once, against SB3's
public policy classes (:class:`~stable_baselines3.common.policies.ActorCriticPolicy` for PPO
and A2C, :class:`~stable_baselines3.sac.policies.SACPolicy` and its ``Actor`` for SAC).

**Distributions for attacks** (:func:`action_distributions`, :func:`policy_kl`). SB3's own
``policy.get_distribution(obs)`` returns the policy's *shared* ``action_dist`` object, mutated in
place at every call, so calling it inside an attack would silently change a distribution the
caller may still hold (SA-PPO computes its loss around the attack). They are rebuilt here from
the policy's networks without touching that state. Supported: Categorical, MultiCategorical,
Bernoulli, diagonal-Gaussian and gSDE action distributions of actor-critic policies, and SAC's
squashed Gaussian, represented by the Gaussian *before* the tanh (tanh is a bijection and the KL
divergence is invariant under a common bijection). A custom policy can take part by defining
``action_distributions(obs) -> list[Distribution]``.

**What K_T compares** (:func:`policy_output`, :func:`distribution_output`): probabilities for
discrete actions, (tanh-squashed) mean actions for continuous ones.

**The joint pass** (:func:`evaluate_actions_jointly`): upstream's ``evaluate_actions`` at ``x``
plus the policy's output at ``y = kernel(x)``, from one pass of the features extractor over
``[x, y]``. The maths is that of the two separate passes, row for row; only the floating-point
rounding of the batched kernels may differ (the tests bound it). On the CPU a small
convolutional network costs little more for ``2n`` rows than for ``n`` when ``n`` is small,
because its cost is mostly per call: for the paper's MiniGrid CNN at PPO's minibatch of 64 the
joint pass cuts the robust term's cost by about two thirds with ``KT(gradient="disturbed")``,
which needs the backward pass through ``pi(y)``, and by about a seventh with eq. 7's direction
(``docs/performance.md``). For large batches (A2C's 1024-row update) two passes are cheaper,
hence the row limit in :class:`lrpg.algorithms._lrpg.LexicographicMixin`. It follows SB3 2.9's
``ActorCriticPolicy.evaluate_actions`` step for step and is only used for policies that keep
upstream's implementation of the methods it replicates (:func:`supports_joint_evaluation`);
anything else, and any network with batch normalisation (whose statistics would mix ``x`` and
``y``), takes the two separate passes.

**K_D's Q head** (:func:`add_q_head`, :func:`q_head_values`): a linear head beside
``value_net`` on the value latent (the paper's Q-A2C critic).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch
from stable_baselines3.common import distributions as sb3_dist
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.distributions import (
    BernoulliDistribution,
    CategoricalDistribution,
    MultiCategoricalDistribution,
)
from stable_baselines3.common.distributions import Distribution as SB3Distribution
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import MlpExtractor
from stable_baselines3.sac.policies import SACPolicy
from torch import nn
from torch.distributions import Bernoulli, Categorical, Distribution, Independent, Normal
from torch.nn import functional as F

__all__ = [
    "JointEvaluation",
    "action_distributions",
    "add_q_head",
    "as_policy",
    "detached",
    "distribution_output",
    "evaluate_actions_jointly",
    "kl_between",
    "minibatch_output",
    "policy_kl",
    "policy_output",
    "q_head_values",
    "state_value",
    "supports_joint_evaluation",
]

# ---------------------------------------------------------------- distributions (attacks, KL)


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


# ---------------------------------------------------------------- what K_T compares


def distribution_output(distribution: SB3Distribution) -> torch.Tensor:
    """What K_T compares for an SB3 action distribution, shape ``(batch, k)``.

    Discrete, multi-discrete and binary actions: the probabilities (concatenated over the
    sub-spaces). Continuous actions: the mean action, i.e. ``distribution.mode()``, which is
    tanh-squashed for squashed distributions.
    """
    if isinstance(distribution, CategoricalDistribution | BernoulliDistribution):
        return distribution.distribution.probs
    if isinstance(distribution, MultiCategoricalDistribution):
        return torch.cat([d.probs for d in distribution.distribution], dim=1)
    return distribution.mode()


def _categorical_probs(policy: ActorCriticPolicy, obs: torch.Tensor) -> torch.Tensor:
    """``policy.get_distribution(obs).distribution.probs`` for a Categorical policy, cheaper.

    The same operations in the same order as SB3's ``get_distribution`` (actor path only:
    features, ``forward_actor``, ``action_net``) and torch's ``Categorical`` (``logits -
    logsumexp``, then ``softmax``), so the result is bit-for-bit the same; what is skipped is the
    distribution objects and their argument validation, a measurable share of a small network's
    forward pass (``docs/performance.md``). ``policy.action_dist`` is left untouched (it keeps
    the distribution of the policy's last own forward pass).
    """
    features = BaseModel.extract_features(policy, obs, policy.pi_features_extractor)
    logits = policy.action_net(policy.mlp_extractor.forward_actor(features))
    return F.softmax(logits - logits.logsumexp(dim=-1, keepdim=True), dim=-1)


def policy_output(policy: Any, obs: torch.Tensor) -> torch.Tensor:
    """What K_T compares: the probabilities or mean actions of ``policy`` at ``obs``.

    Works with SB3's actor-critic policies (anything with ``get_distribution``) and with SAC's
    ``Actor`` (anything with ``get_action_dist_params``; the mean is tanh-squashed as SAC's
    actions are). SB3 actor-critic policies
    with a Categorical distribution and upstream's ``get_distribution`` take a shorter path
    with the same result (:func:`_categorical_probs`).
    """
    if (
        isinstance(policy, ActorCriticPolicy)
        and isinstance(policy.action_dist, CategoricalDistribution)
        and type(policy).get_distribution is ActorCriticPolicy.get_distribution
        and type(policy)._get_action_dist_from_latent
        is ActorCriticPolicy._get_action_dist_from_latent
    ):
        return _categorical_probs(policy, obs)
    if hasattr(policy, "get_distribution"):
        return distribution_output(policy.get_distribution(obs))
    if hasattr(policy, "get_action_dist_params"):
        mean_actions, _, _ = policy.get_action_dist_params(obs)
        return torch.tanh(mean_actions)
    raise ValueError(
        f"policy of type {type(policy).__name__} has neither get_distribution nor get_action_dist_params; "
        "K_T needs an SB3 actor-critic policy (PPO, A2C) or SAC's actor"
    )


# ---------------------------------------------------------------- the joint pass over [x, y]


class JointEvaluation(NamedTuple):
    """The policy at the clean minibatch ``x`` and at the disturbed ``y``, all with their graph."""

    values: torch.Tensor
    """``V(x)``, shape ``(n, 1)``, as upstream's ``evaluate_actions`` returns it."""
    log_prob: torch.Tensor
    """Log-probabilities of the minibatch's actions at ``x``."""
    entropy: torch.Tensor | None
    """Entropy of ``pi(. | x)`` (``None`` when the distribution has no closed form)."""
    out_x: torch.Tensor
    """What K_T compares at ``x`` (:func:`lrpg.objectives.distribution_output`)."""
    out_y: torch.Tensor
    """The same at ``y``."""
    latent_vf: torch.Tensor
    """The critic's latent at ``x`` (input of ``value_net`` and of K_D's Q head)."""


def _has_batch_norm(policy: nn.Module) -> bool:
    return any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in policy.modules())


def supports_joint_evaluation(policy: Any) -> bool:
    """True when :func:`evaluate_actions_jointly` computes exactly what ``policy``'s own methods do.

    That is an SB3 :class:`ActorCriticPolicy` whose ``evaluate_actions``, ``extract_features``
    and ``_get_action_dist_from_latent`` are upstream's, with an :class:`MlpExtractor` (or a
    subclass keeping its ``forward``) and no batch normalisation.
    """
    if not isinstance(policy, ActorCriticPolicy):
        return False
    cls = type(policy)
    upstream = (
        cls.evaluate_actions is ActorCriticPolicy.evaluate_actions
        and cls.extract_features is ActorCriticPolicy.extract_features
        and cls._get_action_dist_from_latent is ActorCriticPolicy._get_action_dist_from_latent
        and isinstance(policy.mlp_extractor, MlpExtractor)
        and type(policy.mlp_extractor).forward is MlpExtractor.forward
    )
    return upstream and not _has_batch_norm(policy)


def evaluate_actions_jointly(
    policy: ActorCriticPolicy, obs: torch.Tensor, disturbed: torch.Tensor, actions: torch.Tensor
) -> JointEvaluation:
    """Upstream's ``policy.evaluate_actions(obs, actions)`` plus the policy's output at ``disturbed``.

    The actor's features extractor and MLP run once on ``cat([obs, disturbed])``; the critic runs
    on ``obs`` only (its features are the first half of the shared features, or its own extractor's
    on ``obs``). ``policy.action_dist`` is left holding the distribution at ``obs``, as after
    upstream's call. The caller checks :func:`supports_joint_evaluation` first.

    :param policy: an SB3 actor-critic policy.
    :param obs: the minibatch ``x``, shape ``(n, *obs_shape)``.
    :param disturbed: ``y``, the same shape (no gradient is taken with respect to it).
    :param actions: the minibatch's actions, as for ``evaluate_actions``.
    """
    if not isinstance(obs, torch.Tensor) or not isinstance(disturbed, torch.Tensor):
        raise ValueError("evaluate_actions_jointly needs tensor observations (no dict spaces)")
    if disturbed.shape != obs.shape:
        raise ValueError(
            f"disturbed observations have shape {tuple(disturbed.shape)}, expected {tuple(obs.shape)}"
        )
    n = obs.shape[0]
    # one floating dtype for both halves: integer observations (uint8 images) must not round
    # the noisy ones; preprocessing gives the same features for x as from its own dtype
    dtype = disturbed.dtype if disturbed.is_floating_point() else torch.float32
    if obs.is_floating_point():
        dtype = torch.promote_types(obs.dtype, dtype)
    both = torch.cat([obs.to(dtype), disturbed.to(dtype)])
    if policy.share_features_extractor:
        pi_features = BaseModel.extract_features(policy, both, policy.features_extractor)
        vf_features = pi_features[:n]
    else:
        pi_features = BaseModel.extract_features(policy, both, policy.pi_features_extractor)
        vf_features = BaseModel.extract_features(policy, obs, policy.vf_features_extractor)
    latent_pi = policy.mlp_extractor.forward_actor(pi_features)
    latent_vf = policy.mlp_extractor.forward_critic(vf_features)
    if isinstance(policy.action_dist, CategoricalDistribution):
        # one action_net pass over both halves; the distribution at x is built as upstream's
        # _get_action_dist_from_latent builds it, pi(y) is a plain softmax (no distribution object)
        logits = policy.action_net(latent_pi)
        out_y = F.softmax(logits[n:], dim=-1)
        distribution = policy.action_dist.proba_distribution(action_logits=logits[:n])
    else:
        # y first, so that policy.action_dist ends up holding the distribution at x
        out_y = distribution_output(policy._get_action_dist_from_latent(latent_pi[n:]))
        distribution = policy._get_action_dist_from_latent(latent_pi[:n])
    log_prob = distribution.log_prob(actions)
    values = policy.value_net(latent_vf)
    entropy = distribution.entropy()
    return JointEvaluation(
        values=values,
        log_prob=log_prob,
        entropy=entropy,
        out_x=distribution_output(distribution),
        out_y=out_y,
        latent_vf=latent_vf,
    )


# ---------------------------------------------------------------- the minibatch pass and the Q head


def minibatch_output(policy: Any, obs: torch.Tensor) -> torch.Tensor:
    """``pi(x)`` (or the mean actions) of the minibatch, with its graph.

    SB3's actor-critic policies keep the distribution of their last forward pass in
    ``policy.action_dist``; right after ``evaluate_actions`` it is the minibatch's, with its
    graph, so it is read rather than computed again. A policy that does not keep it (a custom
    ``evaluate_actions``) gets its own forward pass.
    """
    dist = getattr(policy, "action_dist", None)
    if dist is not None and getattr(dist, "distribution", None) is not None:
        out = distribution_output(dist)
        if out.shape[0] == obs.shape[0] and out.requires_grad:
            return out
    return policy_output(policy, obs)


def add_q_head(policy: Any, n_actions: int, learning_rate: float) -> None:
    """Give an SB3 actor-critic policy a Q head ``Q(x, .)`` on its value latent (the Q-A2C critic).

    The head is a linear layer beside ``value_net`` (same input, ``n_actions`` outputs). The
    optimiser is rebuilt so that it trains the head too; this happens before any optimiser step.
    """
    policy.q_net = nn.Linear(policy.mlp_extractor.latent_dim_vf, n_actions).to(policy.device)
    policy.optimizer = policy.optimizer_class(
        policy.parameters(), lr=learning_rate, **policy.optimizer_kwargs
    )


def q_head_values(policy: Any, obs: torch.Tensor) -> torch.Tensor:
    """``Q(x, .)`` of shape ``(batch, n_actions)`` from the head added by :func:`add_q_head`."""
    features = BaseModel.extract_features(policy, obs, policy.vf_features_extractor)
    latent_vf = policy.mlp_extractor.forward_critic(features)
    return policy.q_net(latent_vf)
