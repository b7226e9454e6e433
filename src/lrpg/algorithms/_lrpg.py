"""What LR-A2C, LR-PPO and LR-SAC share: the LRPG step, the warm-up, the Q head, logging, saving.

The on-policy classes copy SB3's ``train()`` and change three marked lines, as sb3-contrib
marks its changes::

    # --- LRPG --- the policy at x (upstream's evaluate_actions) and, once robustness is on, at y
    evaluation = self.lrpg_evaluate(rollout_data, actions)
    values, log_prob, entropy = evaluation.values, evaluation.log_prob, evaluation.entropy
    ...
    # --- LRPG --- eq. 8 (upstream's loss exactly when robustness is off or in the warm-up)
    loss = self.lrpg_loss(rollout_data, actions, evaluation, policy_loss, entropy_loss, value_loss)
    ...
    self.policy.optimizer.step()
    # --- LRPG --- eq. 1 moves only with an optimiser step that was applied
    self.lrpg_step_applied(policy_loss)

plus :meth:`LexicographicMixin.lrpg_begin_update` at the start of ``train()`` and
:meth:`LexicographicMixin.lrpg_record_logs` at its end. The LRPG step reads top to bottom in
:meth:`LexicographicMixin.lrpg_terms`: K1 -> lambda -> weights -> the two losses. Whenever the
loss must be upstream's (no robustness; the warm-up unless a Q head is being fitted), the
parameters are bit-for-bit those of the SB3 class. Subclasses replace :meth:`lrpg_terms` to add
another term (SA-PPO's KL regulariser does).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import RolloutBufferSamples
from stable_baselines3.common.vec_env import VecCheckNan, VecEnvWrapper
from torch.nn import functional as F

from lrpg.lexicographic import LexicographicConfig, LexicographicState
from lrpg.objectives import KD, KT, disturb
from lrpg.policy_adapter import (
    add_q_head,
    evaluate_actions_jointly,
    minibatch_output,
    policy_output,
    q_head_values,
    supports_joint_evaluation,
)

#: Data attributes that are rebuilt by ``_setup_model`` and never written to the ``.zip``.
LRPG_EXCLUDED_SAVE_PARAMS = [
    "_lrpg_generator",
    "_lrpg_logs",
    "_lrpg_joint_supported",
    "_lrpg_last_episode",
]


class ExtraLoss(NamedTuple):
    """What :meth:`LexicographicMixin.lrpg_terms` adds to one minibatch's loss (eq. 8).

    The combined loss is ``k1_weight * (policy_loss + ent_coef * entropy_loss) +
    vf_coef * value_loss + term``: ``k1_weight`` is eq. 8's ``beta1 + lambda * beta2`` (or 1 with
    the normalised weighting) and ``term`` the already weighted extra loss (robust term, Q-head
    regression, or a subclass's regulariser).
    """

    term: th.Tensor
    k1_weight: float = 1.0


class PolicyEvaluation(NamedTuple):
    """The policy on one minibatch: upstream's three outputs, and what the robust term compares.

    ``out_x`` / ``out_y`` (probabilities, or mean actions for continuous actions) are set once
    the robust term is on, each with its graph when it carries the gradient; ``latent_vf`` when
    the joint pass computed the critic's latent (K_D's Q head reads it).
    """

    values: th.Tensor
    log_prob: th.Tensor
    entropy: th.Tensor | None
    out_x: th.Tensor | None = None
    out_y: th.Tensor | None = None
    latent_vf: th.Tensor | None = None


class LexicographicMixin:
    """Shared LRPG machinery for SB3 algorithms (mixed in before ``PPO`` / ``A2C`` / ``SAC``).

    Attributes saved with the model: ``robustness`` (the objective and its kernel),
    ``lexicographic`` (the :class:`LexicographicConfig`) and ``lexicographic_state`` (lambda, the
    reference and the K1 window). Rebuilt on load: the noise generator (re-seeded from ``seed``).
    """

    robustness: KT | KD | None
    lexicographic: LexicographicConfig
    lexicographic_state: LexicographicState

    #: Minibatches of at most this many rows evaluate the policy on ``x`` and ``y = kernel(x)``
    #: in one pass over ``[x, y]`` once the robust term is on (:func:`lrpg.policy_adapter.evaluate_actions_jointly`);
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
    ent_coef: Any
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
        self._lrpg_last_episode: Any = None
        if isinstance(self.robustness, KD):
            KD.check_action_space(self.action_space)
            if not hasattr(self.policy, "q_net"):
                add_q_head(self.policy, int(self.action_space.n), self.lr_schedule(1))
        self._lrpg_joint_supported = supports_joint_evaluation(self.policy)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + LRPG_EXCLUDED_SAVE_PARAMS  # type: ignore[misc]

    @property
    def robust_active(self) -> bool:
        """True once the warm-up (``warmup_fraction`` of this ``learn`` call's total steps) is over."""
        total = getattr(self, "_total_timesteps", 0)
        return self.lexicographic_state.robust_active(self.num_timesteps, total)

    def guard_observations(self) -> None:
        """Wrap the training env in SB3's ``VecCheckNan`` (raising) unless it is there already.

        Called by ``learn``: a NaN or an infinity in an observation, reward or action then stops
        training with SB3's message saying which it was and where it came from, instead of an
        error from inside the policy's distribution. The check only reads the arrays, so the
        training run is unchanged (bit for bit).
        """
        env = getattr(self, "env", None)
        layer = env
        while layer is not None:
            if isinstance(layer, VecCheckNan):
                return
            layer = layer.venv if isinstance(layer, VecEnvWrapper) else None
        if env is not None:
            self.env = VecCheckNan(env, raise_exception=True)

    # ------------------------------------------------------------------ K1 and lambda (eq. 1)

    def recent_return(self) -> float | None:
        """K1 by default: the mean return of the recent episodes, if one ended since last asked.

        The episodes are SB3's ``ep_info_buffer`` (the last ``stats_window_size``, 100 by
        default, as ``rollout/ep_rew_mean`` shows them; it needs the ``Monitor`` wrapper that
        ``make_vec_env`` adds). ``None`` when no episode has ended since the previous estimate,
        so that one estimate is never counted twice.
        """
        buffer = self.ep_info_buffer
        if not buffer or buffer[-1] is self._lrpg_last_episode:
            return None
        self._lrpg_last_episode = buffer[-1]
        return float(np.mean([info["r"] for info in buffer]))

    def lrpg_begin_update(self) -> None:
        """Start of ``train()``: clear the logs; with ``k1_estimate="return"``, eq. 1's step.

        K1 is the recent return (:meth:`recent_return`); lambda moves against the reference
        ``k1_hat`` (during the warm-up only the reference follows K1). This is one step per
        rollout for PPO and A2C (each ``train()`` applies at least one optimiser step: PPO's first
        minibatch has KL 0 and is never stopped by ``target_kl``), one per finished episode for SAC.
        """
        self._lrpg_logs = {}
        if self.robustness is None or self.lexicographic.k1_estimate != "return":
            return
        k1 = self.recent_return()
        if k1 is not None:
            self.lexicographic_state.step(k1, active=self.robust_active)
            self._log("k1", k1)

    def lrpg_step_applied(self, policy_loss: th.Tensor) -> None:
        """After an optimiser step that was applied: with ``k1_estimate="surrogate"``, eq. 1's step.

        K1 is minus that step's policy loss (the authors' code). Minibatches that ``target_kl``
        stops before their optimiser step never reach this call, so lambda and the reference
        move once per applied step.
        """
        if self.robustness is None or self.lexicographic.k1_estimate != "surrogate":
            return
        k1 = -float(policy_loss.item())
        self.lexicographic_state.step(k1, active=self.robust_active)
        self._log("k1", k1)

    # ------------------------------------------------------------------ the policy at x and y

    def lrpg_evaluate(
        self, rollout_data: RolloutBufferSamples, actions: th.Tensor
    ) -> PolicyEvaluation:
        """Upstream's ``policy.evaluate_actions`` on the minibatch and, once robustness is on, the
        outputs that the robust term compares at ``x`` and at ``y = kernel(x)``.

        Minibatches of at most :attr:`joint_pass_max_batch` rows, with policies that keep
        upstream's forward pass, take one pass over ``[x, y]``; otherwise upstream's call is made
        as is and ``pi(x)`` is read from the distribution it built (the same graph), ``pi(y)``
        computed by a second pass (with its graph only when it carries the gradient). Without
        robustness or during the warm-up this is exactly upstream's call.
        """
        obs = rollout_data.observations
        if self.robustness is None or not self.robust_active:
            return PolicyEvaluation(*self.policy.evaluate_actions(obs, actions))
        disturbed = disturb(self.robustness.kernel, obs, self.policy, self._lrpg_generator)
        if self._joint_pass_applies(obs):
            joint = evaluate_actions_jointly(self.policy, obs, disturbed, actions)
            return PolicyEvaluation(
                joint.values,
                joint.log_prob,
                joint.entropy,
                joint.out_x,
                joint.out_y,
                joint.latent_vf,
            )
        values, log_prob, entropy = self.policy.evaluate_actions(obs, actions)
        out_x = minibatch_output(self.policy, obs)
        with th.set_grad_enabled(self.robustness.grad_disturbed):
            out_y = policy_output(self.policy, disturbed)
        return PolicyEvaluation(values, log_prob, entropy, out_x, out_y)

    def _joint_pass_applies(self, obs: Any) -> bool:
        return (
            self._lrpg_joint_supported
            and isinstance(obs, th.Tensor)
            and obs.shape[0] <= self.joint_pass_max_batch
        )

    # ------------------------------------------------------------------ the loss (eq. 8)

    def lrpg_loss(
        self,
        rollout_data: RolloutBufferSamples,
        actions: th.Tensor,
        evaluation: PolicyEvaluation,
        policy_loss: th.Tensor,
        entropy_loss: th.Tensor,
        value_loss: th.Tensor,
    ) -> th.Tensor:
        """One minibatch's loss: upstream's, or eq. 8's combination with :meth:`lrpg_terms`."""
        extra = self.lrpg_terms(rollout_data, actions, evaluation)
        if extra is None:  # the same expression as upstream's, so bit-for-bit
            return policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        return (
            extra.k1_weight * (policy_loss + self.ent_coef * entropy_loss)
            + self.vf_coef * value_loss
            + extra.term
        )

    def lrpg_terms(
        self, rollout_data: RolloutBufferSamples, actions: th.Tensor, evaluation: PolicyEvaluation
    ) -> ExtraLoss | None:
        """The LRPG step on one minibatch: K1 -> lambda -> weights -> the two losses.

        1. K1 and lambda have moved already (:meth:`lrpg_begin_update` once per rollout, or
           :meth:`lrpg_step_applied` after each applied step for the surrogate), so the weights
           below use lambda *before* this step's update (eqs. 1 and 8 are simultaneous).
        2. The weights ``(w_k1, w_robust)`` of eq. 8 come from lambda.
        3. With K_D the Q head is regressed on the same returns as V (``vf_coef * MSE``) from the
           start, so that it is trained when the robust term switches on.
        4. The robust loss compares ``pi(x)`` and ``pi(y)`` from ``evaluation``.

        Returns ``None`` (upstream's loss) without robustness, and during the warm-up unless a
        Q head is being fitted.
        """
        if self.robustness is None:
            return None
        active = evaluation.out_x is not None
        k1_weight, robust_weight = self.lexicographic_state.weights()

        terms: list[th.Tensor] = []
        q_values = None
        if isinstance(self.robustness, KD):
            if evaluation.latent_vf is not None:  # Q(x, .) from the joint pass's critic latent
                q_values = self.policy.q_net(evaluation.latent_vf)
            else:
                q_values = q_head_values(self.policy, rollout_data.observations)
            q_taken = q_values.gather(1, actions.long().reshape(-1, 1)).flatten()
            q_loss = F.mse_loss(rollout_data.returns, q_taken)
            terms.append(self.vf_coef * q_loss)
            self._log("q_loss", q_loss)

        if not active:
            self._log("robust_weight", 0.0)
            return ExtraLoss(term=terms[0]) if terms else None

        assert evaluation.out_y is not None
        if isinstance(self.robustness, KD):
            assert q_values is not None
            robust = self.robustness.loss_from_outputs(evaluation.out_x, evaluation.out_y, q_values)
        else:
            robust = self.robustness.loss_from_outputs(evaluation.out_x, evaluation.out_y)
        terms.append(robust_weight * robust.loss)
        self._log("robust_loss", robust.loss)
        self._log("robust_weight", robust_weight)
        return ExtraLoss(
            term=th.stack(terms).sum() if len(terms) > 1 else terms[0], k1_weight=k1_weight
        )

    # ------------------------------------------------------------------ logging

    def _log(self, key: str, value: float | th.Tensor) -> None:
        """Keep ``value`` for this ``train()``'s mean; a tensor stays a tensor until recording.

        Tensors (e.g. the robust loss of each minibatch, detached) are read back in one
        operation by :meth:`lrpg_record_logs`, not one host read per minibatch.
        """
        if isinstance(value, th.Tensor):
            self._lrpg_logs.setdefault(key, []).append(value.detach())
        else:
            self._lrpg_logs.setdefault(key, []).append(float(value))

    def lrpg_record_logs(self) -> None:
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
