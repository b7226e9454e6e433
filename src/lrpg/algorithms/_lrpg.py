"""What LR-A2C and LR-PPO share: the lexicographic state, the warm-up, the Q head, logging, saving.

The algorithm classes copy SB3's ``train()`` and add one marked block after the upstream loss::

    extra = self._extra_loss(rollout_data, actions, policy_loss)
    if extra is not None:
        loss = extra.k1_weight * (policy_loss + self.ent_coef * entropy_loss) + self.vf_coef * value_loss + extra.term

:class:`LexicographicMixin` provides ``_extra_loss``. It returns ``None`` whenever the loss must
be upstream's (no robustness; during the warm-up unless a Q head is being fitted), so the
parameters are then bit-for-bit those of the SB3 class. Subclasses replace ``_extra_loss`` to
add another term (SA-PPO's KL regulariser does).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.type_aliases import RolloutBufferSamples
from stable_baselines3.common.utils import safe_mean
from torch import nn
from torch.nn import functional as F

from lrpg.algorithms._joint import (
    JointEvaluation,
    evaluate_actions_jointly,
    supports_joint_evaluation,
)
from lrpg.lexicographic import LexicographicConfig, LexicographicState
from lrpg.objectives import KD, KT, distribution_output, disturb

#: Data attributes that are rebuilt by ``_setup_model`` and never written to the ``.zip``.
LRPG_EXCLUDED_SAVE_PARAMS = [
    "_lrpg_generator",
    "_lrpg_logs",
    "_lrpg_joint",
    "_lrpg_joint_supported",
]


class ExtraLoss(NamedTuple):
    """What ``_extra_loss`` adds to one minibatch's loss (eq. 8).

    The combined loss is ``k1_weight * (policy_loss + ent_coef * entropy_loss) +
    vf_coef * value_loss + term``: ``k1_weight`` is eq. 8's ``beta1 + lambda * beta2`` (or 1 with
    the normalised weighting) and ``term`` the already weighted extra loss (robust term, Q-head
    regression, or a subclass's regulariser).
    """

    term: th.Tensor
    k1_weight: float = 1.0


class LexicographicMixin:
    """Shared LRPG machinery for SB3 on-policy algorithms (mixed in before ``PPO`` / ``A2C``).

    Attributes saved with the model: ``robustness`` (the objective and its kernel, pickled),
    ``lexicographic`` (the :class:`LexicographicConfig`) and ``lexicographic_state`` (lambda and
    the K1 window). Rebuilt on load: the noise generator (re-seeded from ``seed``).
    """

    robustness: KT | KD | None
    lexicographic: LexicographicConfig
    lexicographic_state: LexicographicState

    #: Minibatches of at most this many rows evaluate the policy on ``x`` and ``y = kernel(x)``
    #: in one pass over ``[x, y]`` once the robust term is on (:mod:`lrpg.algorithms._joint`);
    #: larger ones take two passes. Measured on the CPU with the paper's MiniGrid CNN
    #: (``docs/performance.md``): the joint pass is cheaper up to about 128 rows (PPO's minibatch
    #: of 64) and dearer from about 256 (A2C's 1024-row update). Set it to 0 on a class or an
    #: instance to always take two passes; the results agree to rounding.
    joint_pass_max_batch: int = 128

    # attributes provided by the SB3 algorithm this class is mixed into
    policy: Any
    action_space: spaces.Space
    device: th.device
    seed: int | None
    num_timesteps: int
    _total_timesteps: int
    vf_coef: float
    logger: Any
    ep_info_buffer: Any
    lr_schedule: Any

    def _init_lrpg(
        self, robustness: KT | KD | None, lexicographic: LexicographicConfig | dict | None
    ) -> None:
        """Validate and store the LRPG settings (call in ``__init__`` before ``_setup_model``)."""
        if robustness is not None and not isinstance(robustness, KT | KD):
            raise ValueError(
                f"robustness must be KT(kernel), KD(kernel) or None, got {type(robustness).__name__}"
            )
        self.robustness = robustness
        self.lexicographic = LexicographicConfig.from_value(lexicographic)
        self.lexicographic_state = LexicographicState(self.lexicographic)
        self._lrpg_logs: dict[str, list[float | th.Tensor]] = {}

    def _setup_lrpg(self) -> None:
        """Build what is not saved: the kernel's generator and, for K_D, the Q head."""
        generator = th.Generator(device=self.device)
        if self.seed is None:
            generator.seed()
        else:
            generator.manual_seed(int(self.seed))
        self._lrpg_generator = generator
        self._lrpg_logs = {}
        if isinstance(self.robustness, KD):
            KD.check_action_space(self.action_space)
            if not hasattr(self.policy, "q_net"):
                add_q_head(self.policy, int(self.action_space.n), self.lr_schedule(1))
        self._lrpg_joint: JointEvaluation | None = None
        self._lrpg_joint_supported = supports_joint_evaluation(self.policy)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + LRPG_EXCLUDED_SAVE_PARAMS  # type: ignore[misc]

    @property
    def robust_active(self) -> bool:
        """True once the warm-up (``warmup_fraction`` of this ``learn`` call's total steps) is over."""
        total = getattr(self, "_total_timesteps", 0)
        return self.lexicographic_state.robust_active(self.num_timesteps, total)

    def _log(self, key: str, value: float | th.Tensor) -> None:
        """Keep ``value`` for this ``train()``'s mean; a tensor stays a tensor until recording.

        Tensors (e.g. the robust loss of each minibatch, detached) are read back in one
        operation by :meth:`_lrpg_record_logs`, not one host read per minibatch.
        """
        if isinstance(value, th.Tensor):
            self._lrpg_logs.setdefault(key, []).append(value.detach())
        else:
            self._lrpg_logs.setdefault(key, []).append(float(value))

    def _lrpg_begin_train(self) -> None:
        """Start of ``train()``: clear the logs; with ``k1_estimate="return"``, one step of eq. 1."""
        self._lrpg_logs = {}
        if self.robustness is None or self.lexicographic.k1_estimate != "return":
            return
        returns = [info["r"] for info in self.ep_info_buffer] if self.ep_info_buffer else []
        if returns:
            k1 = float(safe_mean(returns))
            self.lexicographic_state.step(k1, active=self.robust_active)
            self._log("k1", k1)

    def _evaluate_actions(
        self, rollout_data: RolloutBufferSamples, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        """Upstream's ``policy.evaluate_actions`` on the minibatch, or one pass over ``[x, y]``.

        Once the robust term is on, ``y = kernel(x)`` is drawn here and, for minibatches of at
        most :attr:`joint_pass_max_batch` rows and policies that keep upstream's forward pass,
        the policy is evaluated on ``x`` and ``y`` together; :meth:`_extra_loss` then takes
        ``pi(x)`` and ``pi(y)`` from that pass. Otherwise (no robustness, the warm-up, larger
        batches, custom policies) this is exactly upstream's call.
        """
        self._lrpg_joint = None
        obs = rollout_data.observations
        if self._joint_pass_applies(obs):
            assert self.robustness is not None
            disturbed = disturb(self.robustness.kernel, obs, self.policy, self._lrpg_generator)
            joint = evaluate_actions_jointly(self.policy, obs, disturbed, actions)
            self._lrpg_joint = joint
            return joint.values, joint.log_prob, joint.entropy
        return self.policy.evaluate_actions(obs, actions)

    def _joint_pass_applies(self, obs: Any) -> bool:
        return (
            self.robustness is not None
            and self._lrpg_joint_supported
            and isinstance(obs, th.Tensor)
            and obs.shape[0] <= self.joint_pass_max_batch
            and self.robust_active
        )

    def _extra_loss(
        self, rollout_data: RolloutBufferSamples, actions: th.Tensor, policy_loss: th.Tensor
    ) -> ExtraLoss | None:
        """The LRPG part of one minibatch's loss, or ``None`` to keep upstream's loss exactly.

        With ``k1_estimate="surrogate"`` the K1 estimate is ``-policy_loss`` of this minibatch;
        the weights use lambda *before* this step's update (eqs. 1 and 8 update theta and lambda
        simultaneously). During the warm-up lambda is frozen and only ``k1_hat``'s window fills.
        With K_D the Q head is regressed on the same returns as V (``vf_coef * MSE``) from the
        start, so that it is trained when the robust term switches on.

        :param rollout_data: the minibatch.
        :param actions: the minibatch actions as used by ``evaluate_actions`` (long for Discrete).
        :param policy_loss: upstream's policy loss on the minibatch (its value is K1's surrogate).
        """
        if self.robustness is None:
            return None
        active = self.robust_active
        joint, self._lrpg_joint = self._lrpg_joint, None  # set by _evaluate_actions, used once
        clean_output = (
            self._clean_output(rollout_data.observations) if active and joint is None else None
        )
        state = self.lexicographic_state
        k1_weight, robust_weight = state.weights()
        if self.lexicographic.k1_estimate == "surrogate":
            k1 = -policy_loss.item()
            state.step(k1, active=active)
            self._log("k1", k1)

        terms: list[th.Tensor] = []
        q_values = None
        if isinstance(self.robustness, KD):
            if joint is not None:  # Q(x, .) from the joint pass's critic latent
                q_values = self.policy.q_net(joint.latent_vf)
            else:
                q_values = q_head_values(self.policy, rollout_data.observations)
            q_taken = q_values.gather(1, actions.long().reshape(-1, 1)).flatten()
            q_loss = F.mse_loss(rollout_data.returns, q_taken)
            terms.append(self.vf_coef * q_loss)
            self._log("q_loss", q_loss)

        if not active:
            self._log("robust_weight", 0.0)
            return ExtraLoss(term=terms[0]) if terms else None

        if joint is not None:
            if isinstance(self.robustness, KD):
                assert q_values is not None
                robust = self.robustness.loss_from_outputs(joint.out_x, joint.out_y, q_values)
            else:
                robust = self.robustness.loss_from_outputs(joint.out_x, joint.out_y)
        elif isinstance(self.robustness, KD):
            assert q_values is not None
            robust = self.robustness.loss(
                self.policy,
                rollout_data.observations,
                q_values.detach(),
                generator=self._lrpg_generator,
                clean_probs=clean_output,
            )
        else:
            robust = self.robustness.loss(
                self.policy,
                rollout_data.observations,
                generator=self._lrpg_generator,
                clean_output=clean_output,
            )
        terms.append(robust_weight * robust.loss)
        self._log("robust_loss", robust.loss)
        self._log("robust_weight", robust_weight)
        return ExtraLoss(
            term=th.stack(terms).sum() if len(terms) > 1 else terms[0], k1_weight=k1_weight
        )

    def _clean_output(self, obs: th.Tensor) -> th.Tensor | None:
        """``pi(x)`` (or the mean actions) of the minibatch, from upstream's own forward pass.

        SB3's actor-critic policies keep the distribution of their last forward pass in
        ``policy.action_dist``; right after ``evaluate_actions`` it is the minibatch's, with its
        graph, so K_T and K_D need not evaluate ``pi(x)`` again (this halves their extra cost for
        ``target="paper"``). ``None`` when that distribution is not the minibatch's (then the
        objective runs its own forward pass).
        """
        dist = getattr(self.policy, "action_dist", None)
        if dist is None or getattr(dist, "distribution", None) is None:
            return None
        out = distribution_output(dist)
        if out.shape[0] != obs.shape[0] or not out.requires_grad:
            return None
        return out

    def _lrpg_record_logs(self) -> None:
        """End of ``train()``: ``train/lambda``, ``train/k1``, ``train/k1_hat``, ``train/robust_*``."""
        if self.robustness is None:
            return
        state = self.lexicographic_state
        self.logger.record("train/lambda", state.lam)
        if state.k1_hat is not None:
            self.logger.record("train/k1_hat", state.k1_hat)
        for key, values in self._lrpg_logs.items():
            self.logger.record(f"train/{key}", float(np.mean(_as_floats(values))))


def _as_floats(values: list[float | th.Tensor]) -> list[float]:
    """The logged values as floats; scalar tensors are read back together (one stack)."""
    if not any(isinstance(v, th.Tensor) for v in values):
        return values  # type: ignore[return-value]
    if all(isinstance(v, th.Tensor) for v in values):
        return th.stack(values).tolist()  # type: ignore[arg-type]
    return [v.item() if isinstance(v, th.Tensor) else v for v in values]


def add_q_head(policy: Any, n_actions: int, learning_rate: float) -> None:
    """Give an SB3 actor-critic policy a Q head ``Q(x, .)`` on its value latent (the Q-A2C critic).

    The head is a linear layer beside ``value_net`` (same input, ``n_actions`` outputs). The
    optimiser is rebuilt so that it trains the head too; this happens before any optimiser step.
    """
    policy.q_net = nn.Linear(policy.mlp_extractor.latent_dim_vf, n_actions).to(policy.device)
    policy.optimizer = policy.optimizer_class(
        policy.parameters(), lr=learning_rate, **policy.optimizer_kwargs
    )


def q_head_values(policy: Any, obs: th.Tensor) -> th.Tensor:
    """``Q(x, .)`` of shape ``(batch, n_actions)`` from the head added by :func:`add_q_head`."""
    features = BaseModel.extract_features(policy, obs, policy.vf_features_extractor)
    latent_vf = policy.mlp_extractor.forward_critic(features)
    return policy.q_net(latent_vf)
