"""LR-A2C: A2C with the lexicographic robustness term of LRPG, and the paper's Q-A2C for K_D.

:class:`LRA2C` is SB3's :class:`~stable_baselines3.A2C` with two more constructor arguments,
``robustness`` and ``lexicographic`` (as :class:`lrpg.algorithms.ppo.LRPPO`). With
``robustness=KD(kernel)`` the policy gets a Q head ``Q(x, .)`` beside its value head (Section 6:
"modifying A2C to retain a Q critic"), regressed on the same n-step returns as V.
``train()`` is upstream's, copied from SB3 2.9.2, plus the marked LRPG lines.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F

from lrpg.algorithms._lrpg import LexicographicMixin
from lrpg.lexicographic import LexicographicConfig
from lrpg.objectives import KD, KT
from lrpg.policy_adapter import q_head_values

SelfLRA2C = TypeVar("SelfLRA2C", bound="LRA2C")

__all__ = ["LRA2C"]


class LRA2C(LexicographicMixin, A2C):
    """Lexicographically Robust A2C (LR-A2C; with ``KD``, the paper's LR-A2C(K_D) on a Q-A2C).

    The single gradient step per rollout is taken on the combined loss of eq. 8,
    ``w_k1 * (policy_loss + ent_coef * entropy_loss) + vf_coef * value_loss + w_robust * K``,
    with the weights of the PB-LRL state (eq. 1) and the robust term off during the warm-up; see
    :class:`lrpg.algorithms.ppo.LRPPO` for the details, the logged keys and the
    ``lrpg_terms`` hook, which LRA2C shares.

    With ``robustness=KD(kernel)`` (discrete actions) the policy gains ``policy.q_net``, a linear
    head on the value latent; ``vf_coef * MSE(Q(x, u_t), R_t)`` is added to the loss from the first
    update (so the parameters then differ from A2C's even during the warm-up, unlike with ``KT``
    or ``None``, which are bit-for-bit A2C until the warm-up ends). :meth:`predict_q` reads it.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function of the current progress remaining (from 1 to 0)
    :param n_steps: The number of steps to run for each environment per update
    :param gamma: Discount factor
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator.
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation (also weights the Q regression)
    :param max_grad_norm: The maximum value for the gradient clipping
    :param rms_prop_eps: RMSProp epsilon
    :param use_rms_prop: Whether to use RMSprop (default) or Adam as optimizer
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE)
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
    :param rollout_buffer_class: Rollout buffer class to use. If ``None``, it will be automatically selected.
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation.
    :param normalize_advantage: Whether to normalize or not the advantage
    :param stats_window_size: Window size for the rollout logging (also the episodes behind
        ``k1_estimate="return"``)
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators (also seeds the kernel's noise generator)
    :param device: Device (cpu, cuda, ...) on which the code should be run.
    :param robustness: ``KT(kernel)``, ``KD(kernel)`` or ``None`` (plain A2C).
    :param lexicographic: PB-LRL settings: a :class:`LexicographicConfig`, a dict of its fields, or
        ``None`` for the defaults.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = A2C.policy_aliases

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 7e-4,
        n_steps: int = 5,
        gamma: float = 0.99,
        gae_lambda: float = 1.0,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        rms_prop_eps: float = 1e-5,
        use_rms_prop: bool = True,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        normalize_advantage: bool = False,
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
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            rms_prop_eps=rms_prop_eps,
            use_rms_prop=use_rms_prop,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            normalize_advantage=normalize_advantage,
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

    def predict_q(self, observation: Any) -> th.Tensor:
        """``Q(x, .)`` from the K_D critic head, for a batch of observations (numpy or tensor).

        :raises ValueError: when the model has no Q head (``robustness`` is not ``KD``).
        """
        if not hasattr(self.policy, "q_net"):
            raise ValueError(
                f"predict_q needs robustness=KD(...); this model has robustness={self.robustness!r}"
            )
        obs, _ = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            return q_head_values(self.policy, obs)

    def train(self) -> None:
        """
        Update policy using the currently gathered
        rollout buffer (one gradient step over whole data).

        Copied from SB3 2.9.2 ``A2C.train``; the only differences are marked ``# --- LRPG ---``.
        """
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)

        # Update optimizer learning rate
        self._update_learning_rate(self.policy.optimizer)

        # --- LRPG --- reset the logs; with K1 = the recent return, eq. 1's step on lambda
        self.lrpg_begin_update()

        # This will only loop once (get all data in one go)
        for rollout_data in self.rollout_buffer.get(batch_size=None):
            actions = rollout_data.actions
            if isinstance(self.action_space, spaces.Discrete):
                # Convert discrete action from float to long
                actions = actions.long().flatten()

            # --- LRPG --- upstream's evaluate_actions, plus pi(x) and pi(y = kernel(x)) once robust
            evaluation = self.lrpg_evaluate(rollout_data, actions)
            values, log_prob, entropy = evaluation.values, evaluation.log_prob, evaluation.entropy
            values = values.flatten()

            # Normalize advantage (not present in the original implementation)
            advantages = rollout_data.advantages
            if self.normalize_advantage:
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

            # Policy gradient loss
            policy_loss = -(advantages * log_prob).mean()

            # Value loss using the TD(gae_lambda) target
            value_loss = F.mse_loss(rollout_data.returns, values)

            # Entropy loss favor exploration
            if entropy is None:
                # Approximate entropy when no analytical form
                entropy_loss = -th.mean(-log_prob)
            else:
                entropy_loss = -th.mean(entropy)

            # --- LRPG --- eq. 8's combined loss (upstream's loss when robustness is off)
            loss = self.lrpg_loss(
                rollout_data, actions, evaluation, policy_loss, entropy_loss, value_loss
            )

            # Optimization step
            self.policy.optimizer.zero_grad()
            loss.backward()

            # Clip grad norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            # --- LRPG --- lambda moves only with an applied step (k1_estimate="surrogate")
            self.lrpg_step_applied(policy_loss)

        explained_var = explained_variance(
            self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
        )

        self._n_updates += 1
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/entropy_loss", entropy_loss.item())
        self.logger.record("train/policy_loss", policy_loss.item())
        self.logger.record("train/value_loss", value_loss.item())
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        # --- LRPG --- train/lambda, train/k1, train/k1_hat, train/robust_loss, train/robust_weight
        self.lrpg_record_logs()

    def learn(
        self: SelfLRA2C,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 100,
        tb_log_name: str = "LRA2C",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfLRA2C:
        self.guard_observations()  # non-finite observations stop training, named
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
