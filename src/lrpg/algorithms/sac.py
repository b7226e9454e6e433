"""LR-SAC: Soft Actor-Critic with the lexicographic robustness objective K_T (LRPG, eq. 8).

:class:`LRSAC` is SB3's :class:`~stable_baselines3.SAC` with one extra term in the actor loss.
The critic and entropy-temperature updates are untouched. After the warm-up, each gradient step
minimises

.. math::

    w_1 \\, L_{actor}(\\theta) + w_2 \\, K_{\\tilde T}(\\theta),\\qquad
    K_{\\tilde T} = \\tfrac12 \\, \\mathbb E_x \\big\\| \\tanh\\mu_\\theta(x) - \\tanh\\mu_\\theta(y)\\big\\|^2,
    \\; y \\sim \\tilde T(\\cdot\\mid x),

on the replay batch, where ``L_actor = E[alpha log pi - min Q]`` is SAC's own actor loss,
``tanh mu`` the squashed mean action (the deterministic action SAC's ``predict`` returns) and
``(w_1, w_2)`` the PB-LRL weights of :meth:`lrpg.lexicographic.LexicographicState.weights`
(eq. 8: ``(beta1 + lambda beta2, beta2)``, normalised by default). The gradient of K_T flows
through ``mu(x)`` with ``mu(y)`` held constant (eq. 7; ``KT(..., gradient="disturbed")`` reverses it).
There are no action probabilities for continuous actions, so K_T compares the mean actions; it
has the same fixed points as eq. 6 (policies whose mean does not depend on the observation) and
is what :func:`lrpg.objectives.policy_output` computes for SAC's actor.

K1, the objective protected by the lexicographic constraint, is by default the mean return of
the recent episodes (one estimate per ``train()`` call in which an episode has ended, see
:meth:`~lrpg.algorithms._lrpg.LexicographicMixin.recent_return`) or, with
``LexicographicConfig(k1_estimate="surrogate")``, minus SAC's actor loss (the soft value
``E[min Q - alpha log pi]`` of the batch, one estimate per gradient step), the authors' choice.

With ``robustness=None`` :class:`LRSAC` is SAC bit for bit (``tests/algorithms/test_sac.py``).
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import SACPolicy
from torch.nn import functional as F

from lrpg.algorithms._lrpg import LexicographicMixin
from lrpg.lexicographic import LexicographicConfig
from lrpg.objectives import KT, RobustLoss, disturb
from lrpg.policy_adapter import policy_output

SelfLRSAC = TypeVar("SelfLRSAC", bound="LRSAC")


def check_robustness(robustness: Any) -> KT | None:
    """Validate the ``robustness`` argument of LR-SAC: a :class:`~lrpg.objectives.KT` or None."""
    if robustness is None or isinstance(robustness, KT):
        return robustness
    raise ValueError(
        f"robustness must be a KT objective (e.g. KT(UniformNoise(0.1))) or None, got {robustness!r}; "
        "KD needs a Q critic over discrete actions and is available for LRA2C only"
    )


class LRSAC(LexicographicMixin, SAC):
    """Lexicographically Robust SAC (LR-SAC, the paper's Algorithm 1 applied to SAC).

    "Bounded Robustness in Reinforcement Learning via Lexicographic Objectives", L4DC 2024,
    Appendix C (continuous control). Takes every argument of :class:`~stable_baselines3.SAC`
    plus:

    :param robustness: the robustness objective, ``KT(kernel)`` with a design kernel such as
        ``UniformNoise(0.1)`` (the noise is applied to the observations the policy sees, i.e.
        after ``VecNormalize``). ``None`` gives plain SAC.
    :param lexicographic: the PB-LRL settings (:class:`~lrpg.lexicographic.LexicographicConfig`
        or a dict of its fields): weights beta, step eta, tolerance, K1 window, warm-up fraction,
        K1 estimate and weighting.

    The PB-LRL state (lambda, the K1 window) is ``self.lexicographic_state`` and is saved with
    the model; the noise generator is rebuilt from ``seed`` (the machinery shared with LR-A2C and
    LR-PPO, :class:`lrpg.algorithms._lrpg.LexicographicMixin`).
    """

    policy: SACPolicy

    def __init__(
        self,
        policy: str | type[SACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        robustness: KT | None = None,
        lexicographic: LexicographicConfig | dict[str, Any] | None = None,
        _init_setup_model: bool = True,
    ):
        # Set before SAC.__init__, which calls _setup_model(); SB3's load() overwrites them.
        self._init_lrpg(check_robustness(robustness), lexicographic)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        self._setup_lrpg()

    def _robust_loss(self, obs: th.Tensor, mean_actions: th.Tensor) -> RobustLoss:
        """K_T on the replay batch: ``1/2 ||tanh mu(x) - tanh mu(y)||^2``, ``y ~ kernel(x)``.

        ``mu(x)`` is the actor's mean on the clean batch, already computed for SAC's own loss, so
        the robust term costs one more actor pass on ``y``: without gradient for eq. 7 (the
        target ``tanh mu(y)`` is a constant), with gradient for ``gradient="disturbed"``. The same
        value as ``self.robustness.loss(self.actor, obs)``, computed without repeating ``mu(x)``.
        Attacks used as kernels receive the SAC policy.
        """
        assert self.robustness is not None
        y = disturb(self.robustness.kernel, obs, self.policy, self._lrpg_generator)
        with th.set_grad_enabled(self.robustness.grad_disturbed):
            out_y = policy_output(self.actor, y)
        return self.robustness.loss_from_outputs(th.tanh(mean_actions), out_y)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """Copied from SB3 2.9.2 ``SAC.train``; the only differences are marked ``# --- LRPG ---``."""
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update optimizers learning rate
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]

        # Update learning rate according to lr schedule
        self._update_learning_rate(optimizers)

        ent_coef_losses, ent_coefs = [], []
        actor_losses, critic_losses = [], []

        # --- LRPG --- reset the logs; with K1 = the recent return, eq. 1's step on lambda
        self.lrpg_begin_update()
        lrpg = self.robustness is not None
        active = self.robust_active

        for gradient_step in range(gradient_steps):
            # Sample replay buffer
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            # For n-step replay, discount factor is gamma**n_steps (when no early termination)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma

            # We need to sample because `log_std` may have changed between two gradient steps
            if self.use_sde:
                self.actor.reset_noise()

            # Action by the current actor for the sampled state
            # --- LRPG --- self.actor.action_log_prob(obs), split in its two calls (the same
            # operations, so bit-for-bit) to keep the mean action mu(x) for K_T
            mean_actions, log_std, dist_kwargs = self.actor.get_action_dist_params(
                replay_data.observations
            )
            actions_pi, log_prob = self.actor.action_dist.log_prob_from_params(
                mean_actions, log_std, **dist_kwargs
            )
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                # Important: detach the variable from the graph
                # so we don't change it with other losses
                # see https://github.com/rail-berkeley/softlearning/issues/60
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor

            ent_coefs.append(ent_coef.item())

            # Optimize entropy coefficient, also called
            # entropy temperature or alpha in the paper
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():
                # Select action according to policy
                next_actions, next_log_prob = self.actor.action_log_prob(
                    replay_data.next_observations
                )
                # Compute the next Q values: min over all critics targets
                next_q_values = th.cat(
                    self.critic_target(replay_data.next_observations, next_actions), dim=1
                )
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                # add entropy term
                next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                # td error + entropy term
                target_q_values = (
                    replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
                )

            # Get current Q-values estimates for each critic network
            # using action from the replay buffer
            current_q_values = self.critic(replay_data.observations, replay_data.actions)

            # Compute critic loss
            critic_loss = 0.5 * sum(
                F.mse_loss(current_q, target_q_values) for current_q in current_q_values
            )
            assert isinstance(critic_loss, th.Tensor)  # for type checker
            critic_losses.append(critic_loss.item())  # type: ignore[union-attr]

            # Optimize the critic
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            # Compute actor loss
            # Alternative: actor_loss = th.mean(log_prob - qf1_pi)
            # Min over all critic networks
            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            actor_losses.append(actor_loss.item())
            actor_loss_k1 = actor_loss  # --- LRPG --- SAC's own actor loss, before eq. 8

            # --- LRPG ---
            # Eq. 8: one step on w1 * actor loss + w2 * K_T, the weights from lambda as it is
            if lrpg:
                k1_weight, robust_weight = self.lexicographic_state.weights()
                if active:
                    assert self.robustness is not None
                    robust = self._robust_loss(replay_data.observations, mean_actions)
                    actor_loss = k1_weight * actor_loss + robust_weight * robust.loss
                    self._log("robust_loss", robust.loss)
                self._log("robust_weight", robust_weight if active else 0.0)
            # --- end LRPG ---

            # Optimize the actor
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            # --- LRPG --- with k1_estimate="surrogate", eq. 1's step with K1 = -actor loss
            self.lrpg_step_applied(actor_loss_k1)

            # Update target networks
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                # Copy running stats, see GH issue #996
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if len(ent_coef_losses) > 0:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))
        self.lrpg_record_logs()  # --- LRPG ---

    def learn(
        self: SelfLRSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "LRSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfLRSAC:
        self.guard_observations()  # non-finite observations stop training, named
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
