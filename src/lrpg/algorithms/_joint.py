"""One forward pass of an SB3 actor-critic policy over the clean and the disturbed minibatch.

After the warm-up, every LR-PPO / LR-A2C minibatch needs the policy at the observations ``x``
(upstream's ``evaluate_actions``: values, log-probabilities, entropy) and at ``y = kernel(x)``
(K_T's and K_D's ``pi(y)``). :func:`evaluate_actions_jointly` computes both from one pass of the
features extractor over the concatenated batch ``[x, y]``. The maths is that of the two separate
passes, row for row; only the floating-point rounding of the batched kernels may differ (the
tests bound it). On the CPU a small convolutional network costs little more for ``2n`` rows
than for ``n`` when ``n`` is small, because its cost is mostly per call: for the paper's
MiniGrid CNN at PPO's minibatch of 64 the joint pass cuts the robust term's cost by about two
thirds with ``KT(target="clean")``, which needs the backward pass through ``pi(y)``, and by
about a seventh with eq. 7's direction, whose pass on ``y`` needs no gradient
(``docs/performance.md``). For large batches (A2C's 1024-row update) two passes are cheaper,
hence the row limit in :class:`lrpg.algorithms._lrpg.LexicographicMixin`.

The joint pass follows SB3 2.9's ``ActorCriticPolicy.evaluate_actions`` step for step and is only
used for policies that keep upstream's implementation of the methods it replicates
(:func:`supports_joint_evaluation`); anything else, and any network with batch normalisation
(whose statistics would mix ``x`` and ``y``), takes the two separate passes.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch as th
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.torch_layers import MlpExtractor
from torch import nn
from torch.nn import functional as F

from lrpg.objectives import distribution_output

__all__ = ["JointEvaluation", "evaluate_actions_jointly", "supports_joint_evaluation"]


class JointEvaluation(NamedTuple):
    """The policy at the clean minibatch ``x`` and at the disturbed ``y``, all with their graph."""

    values: th.Tensor
    """``V(x)``, shape ``(n, 1)``, as upstream's ``evaluate_actions`` returns it."""
    log_prob: th.Tensor
    """Log-probabilities of the minibatch's actions at ``x``."""
    entropy: th.Tensor | None
    """Entropy of ``pi(. | x)`` (``None`` when the distribution has no closed form)."""
    out_x: th.Tensor
    """What K_T compares at ``x`` (:func:`lrpg.objectives.distribution_output`)."""
    out_y: th.Tensor
    """The same at ``y``."""
    latent_vf: th.Tensor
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
    policy: ActorCriticPolicy, obs: th.Tensor, disturbed: th.Tensor, actions: th.Tensor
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
    if not isinstance(obs, th.Tensor) or not isinstance(disturbed, th.Tensor):
        raise ValueError("evaluate_actions_jointly needs tensor observations (no dict spaces)")
    if disturbed.shape != obs.shape:
        raise ValueError(
            f"disturbed observations have shape {tuple(disturbed.shape)}, expected {tuple(obs.shape)}"
        )
    n = obs.shape[0]
    # one floating dtype for both halves: integer observations (uint8 images) must not round
    # the noisy ones; preprocessing gives the same features for x as from its own dtype
    dtype = disturbed.dtype if disturbed.is_floating_point() else th.float32
    if obs.is_floating_point():
        dtype = th.promote_types(obs.dtype, dtype)
    both = th.cat([obs.to(dtype), disturbed.to(dtype)])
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
