"""LR-PPO: PPO with the lexicographic robustness term of LRPG (Algorithm 1, eq. 8).

:class:`LRPPO` is SB3's :class:`~stable_baselines3.PPO` with two more constructor arguments,
``robustness`` (:class:`lrpg.KT` or :class:`lrpg.KD` with its design kernel, or ``None``) and
``lexicographic`` (:class:`lrpg.LexicographicConfig`, a dict of its fields, or ``None`` for the
paper's settings). ``train()`` is upstream's, copied from SB3 2.9.2, plus the marked LRPG lines.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from lrpg.algorithms._lrpg import ExtraLoss, LexicographicMixin, PolicyEvaluation
from lrpg.lexicographic import LexicographicConfig
from lrpg.objectives import KD, KT

SelfLRPPO = TypeVar("SelfLRPPO", bound="LRPPO")

__all__ = ["LRPPO", "ExtraLoss", "PolicyEvaluation"]


class LRPPO(LexicographicMixin, PPO):
    """Lexicographically Robust PPO (LR-PPO, Section 4 and Appendix C of the paper).

    Each minibatch takes one optimiser step on the combined loss of eq. 8,
    ``w_k1 * (policy_loss + ent_coef * entropy_loss) + vf_coef * value_loss + w_robust * K``,
    where ``K`` is ``robustness``'s loss (K_T of eqs. 6-7, or K_D of Section 6 with a Q head fitted
    alongside V) and ``(w_k1, w_robust)`` come from the PB-LRL state (eq. 1): lambda rises while
    the K1 estimate falls below ``k1_hat - tolerance * |k1_hat|``, which shifts the weight back to
    PPO's objective. The robust term is off for the first ``warmup_fraction`` of the steps.

    With ``robustness=None``, or before the warm-up ends, the parameters are bit-for-bit those of
    ``PPO`` with the same arguments and seed.

    **Extending.** The LRPG step is one overridable method,
    ``lrpg_terms(rollout_data, actions, evaluation) -> ExtraLoss | None``: return ``None`` to
    keep PPO's loss unchanged, or ``ExtraLoss(term, k1_weight)`` to use
    ``k1_weight * (policy_loss + ent_coef * entropy_loss) + vf_coef * value_loss + term``.
    SA-PPO subclasses LRPPO and returns ``ExtraLoss(kappa * KL, 1.0)``; ``self.robust_active``
    tells whether the warm-up is over. ``evaluation`` (:class:`~lrpg.algorithms._lrpg.PolicyEvaluation`)
    is upstream's ``evaluate_actions`` output plus, after the warm-up, ``pi(x)`` and
    ``pi(y = kernel(x))``; for minibatches of at most ``joint_pass_max_batch`` rows (128) both
    come from one pass over ``[x, y]`` (``docs/algorithms.md``).

    Logged (``self.logger``): ``train/lambda``, ``train/k1``, ``train/k1_hat``,
    ``train/robust_loss`` (after the warm-up), ``train/robust_weight`` (0 during the warm-up),
    and ``train/q_loss`` with K_D.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function of the current progress remaining (from 1 to 0)
    :param n_steps: The number of steps to run for each environment per update
    :param batch_size: Minibatch size
    :param n_epochs: Number of epoch when optimizing the surrogate loss
    :param gamma: Discount factor
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator
    :param clip_range: Clipping parameter, it can be a function of the current progress remaining (from 1 to 0).
    :param clip_range_vf: Clipping parameter for the value function (None: no clipping)
    :param normalize_advantage: Whether to normalize or not the advantage
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation
    :param max_grad_norm: The maximum value for the gradient clipping
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE)
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
    :param rollout_buffer_class: Rollout buffer class to use. If ``None``, it will be automatically selected.
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation
    :param target_kl: Limit the KL divergence between updates (None: no limit)
    :param stats_window_size: Window size for the rollout logging (also the episodes behind
        ``k1_estimate="return"``)
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators (also seeds the kernel's noise generator)
    :param device: Device (cpu, cuda, ...) on which the code should be run.
    :param robustness: ``KT(kernel)``, ``KD(kernel)`` or ``None`` (plain PPO).
    :param lexicographic: PB-LRL settings: a :class:`LexicographicConfig`, a dict of its fields, or
        ``None`` for the defaults (beta = (2, 1), eta = 0.001, tolerance 0.01, window 25, warm-up 1/3).
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = PPO.policy_aliases

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        robustness: KT | KD | None = None,
        lexicographic: LexicographicConfig | dict[str, Any] | None = None,
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            target_kl=target_kl,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self._init_lrpg(robustness, lexicographic)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._setup_lrpg()

    def train(self) -> None:
        """
        Update policy using the currently gathered rollout buffer.

        Copied from SB3 2.9.2 ``PPO.train``; the only differences are marked ``# --- LRPG ---``.
        """
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update optimizer learning rate
        self._update_learning_rate(self.policy.optimizer)
        # Compute current clip range
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        # Optional: clip range for the value function
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]

        # --- LRPG --- reset the logs; with K1 = the recent return, eq. 1's step on lambda
        self.lrpg_begin_update()

        entropy_losses = []
        pg_losses, value_losses = [], []
        clip_fractions = []

        continue_training = True
        # train for n_epochs epochs
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            # Do a complete pass on the rollout buffer
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    # Convert discrete action from float to long
                    actions = rollout_data.actions.long().flatten()

                # --- LRPG --- upstream's evaluate_actions, plus pi(x) and pi(y = kernel(x)) once robust
                evaluation = self.lrpg_evaluate(rollout_data, actions)
                values, log_prob, entropy = (
                    evaluation.values,
                    evaluation.log_prob,
                    evaluation.entropy,
                )
                values = values.flatten()
                # Normalize advantage
                advantages = rollout_data.advantages
                # Normalization does not make sense if mini batchsize == 1, see GH issue #325
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

                # ratio between old and new policy, should be one at the first iteration
                ratio = th.exp(log_prob - rollout_data.old_log_prob)

                # clipped surrogate loss
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()

                # Logging
                pg_losses.append(policy_loss.item())
                clip_fraction = th.mean((th.abs(ratio - 1) > clip_range).float()).item()
                clip_fractions.append(clip_fraction)

                if self.clip_range_vf is None:
                    # No clipping
                    values_pred = values
                else:
                    # Clip the difference between old and new value
                    # NOTE: this depends on the reward scaling
                    values_pred = rollout_data.old_values + th.clamp(
                        values - rollout_data.old_values, -clip_range_vf, clip_range_vf
                    )
                # Value loss using the TD(gae_lambda) target
                value_loss = F.mse_loss(rollout_data.returns, values_pred)
                value_losses.append(value_loss.item())

                # Entropy loss favor exploration
                if entropy is None:
                    # Approximate entropy when no analytical form
                    entropy_loss = -th.mean(-log_prob)
                else:
                    entropy_loss = -th.mean(entropy)

                entropy_losses.append(entropy_loss.item())

                # --- LRPG --- eq. 8's combined loss (upstream's loss when robustness is off)
                loss = self.lrpg_loss(
                    rollout_data, actions, evaluation, policy_loss, entropy_loss, value_loss
                )

                # Calculate approximate form of reverse KL Divergence for early stopping
                # see issue #417: https://github.com/DLR-RM/stable-baselines3/issues/417
                # and discussion in PR #419: https://github.com/DLR-RM/stable-baselines3/pull/419
                # and Schulman blog: http://joschu.net/blog/kl-approx.html
                with th.no_grad():
                    log_ratio = log_prob - rollout_data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)

                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(
                            f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}"
                        )
                    break

                # Optimization step
                self.policy.optimizer.zero_grad()
                loss.backward()
                # Clip grad norm
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
                # --- LRPG --- lambda moves only with an applied step (k1_estimate="surrogate")
                self.lrpg_step_applied(policy_loss)

            self._n_updates += 1
            if not continue_training:
                break

        explained_var = explained_variance(
            self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
        )

        # Logs
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
        # --- LRPG --- train/lambda, train/k1, train/k1_hat, train/robust_loss, train/robust_weight
        self.lrpg_record_logs()

    def learn(
        self: SelfLRPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "LRPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfLRPPO:
        self.guard_observations()  # non-finite observations stop training, named
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
