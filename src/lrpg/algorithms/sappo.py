"""SA-PPO: PPO with the state-adversarial KL regulariser (Zhang et al. 2020), the paper's baseline.

State-Adversarial PPO (H. Zhang et al., "Robust Deep Reinforcement Learning against Adversarial
Perturbations on State Observations", NeurIPS 2020) adds to every PPO minibatch loss

.. math::

    \\kappa \\; \\mathbb E_x \\Big[ \\max_{\\|\\hat x - x\\| \\le \\epsilon}
        \\mathrm{KL}\\big(\\pi(\\cdot\\mid x)\\,\\|\\,\\pi(\\cdot\\mid \\hat x)\\big) \\Big],

the worst-case change of the policy within the ball of radius eps around each observation. The
inner maximum is approximated by :class:`lrpg.disturbances.KLAttack` (SGLD, 10 steps, L2 ball by
default, as in the paper's Appendix C); the outer gradient then flows through both
``pi(x)`` and ``pi(x_adv)`` with ``x_adv`` held fixed (Danskin's theorem), and the KL is the exact
one of the two action distributions, computed from their logits / log-std
(:func:`lrpg.disturbances.policy_kl`), not the authors' ``KLDivLoss`` on probabilities.
``sa_loss="authors"`` takes the authors' term instead (:func:`authors_sa_loss`, discrete
actions only), so that the two can be compared.

SA-PPO is *not* lexicographic: the regulariser has the fixed weight ``kappa`` (the paper tries
kappa in {0.1, 1, 2} and keeps the best per table entry). It shares LRPG's warm-up (the term is
off for the first ``warmup_fraction`` of the steps) and can ramp eps linearly from 0 after the
warm-up, as Zhang et al.'s eps scheduler does. With ``kappa=0`` or before the warm-up ends the
parameters are bit-for-bit those of SB3's PPO.
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    RolloutBufferSamples,
    Schedule,
)

from lrpg._checks import NONNEGATIVE, POSITIVE, UNIT_INTERVAL, check_number
from lrpg.algorithms._lrpg import ExtraLoss, PolicyEvaluation
from lrpg.algorithms.ppo import LRPPO
from lrpg.disturbances import KLAttack, action_distributions, policy_kl

SelfSAPPO = TypeVar("SelfSAPPO", bound="SAPPO")

#: the regularisers ``sa_loss`` names: Zhang et al.'s KL, or the authors' code's term
SA_LOSSES = ("kl", "authors")


def authors_sa_loss(policy: Any, obs: th.Tensor, x_adv: th.Tensor) -> th.Tensor:
    """The authors' SA-PPO term (``SAPPOAgent.sa_loss``): ``torch.nn.KLDivLoss()(pi(x_adv),
    pi(x))``, i.e. ``mean over samples and actions of p(x) * (log p(x) - p(x_adv))``.

    Their code hands ``KLDivLoss`` (which expects log-probabilities as its input) the actor's
    probabilities at ``x_adv`` and averages over every element (``reduction='mean'``: over the
    batch *and* the actions), with the clean-side probabilities as a fixed target. Its gradient
    is ``-p(x) / (n * |A|)`` on ``p(x_adv)``: it raises the adversarial probability of the
    actions the policy favours at ``x`` (a gentle pull towards agreement, bounded, with no
    penalty on where else the mass goes), where the KL of :class:`SAPPO`'s default grows without
    bound as ``pi(x_adv)`` departs from ``pi(x)``. The target is the current policy at ``x``,
    detached; the authors' is the rollout's ``pi`` (SB3's buffer keeps only the taken action's
    log-probability), the same before the first gradient step of an update and close after it.
    Discrete (one ``Categorical``) action spaces only, as in the paper's MiniGrid runs.

    :raises ValueError: for a policy whose actions are not one categorical distribution.
    """
    with th.no_grad():
        clean = action_distributions(policy, obs)
    disturbed = action_distributions(policy, x_adv)
    if len(clean) != 1 or not isinstance(clean[0], th.distributions.Categorical):
        raise ValueError(
            "sa_loss='authors' needs a Discrete action space (one categorical distribution); "
            "use sa_loss='kl'"
        )
    target = clean[0].probs
    return (th.xlogy(target, target) - target * disturbed[0].probs).mean()


def default_attack_eps(env: Any) -> float:
    """The paper's noise bound of the environment wrapped in ``env`` (what ``attack_eps=None``
    means): :func:`lrpg.experiments.paper.sappo_attack_eps` of its id.

    The bound is one of the paper's facts, kept with the others in :mod:`lrpg.experiments.paper`;
    it is looked up there only for this user-facing default (the experiments pass ``attack_eps``
    or rely on the same lookup, and any other caller can pass a number).

    :raises ValueError: when the environment is not one of the paper's; pass ``attack_eps``.
    """
    from lrpg.experiments.paper import PAPER_UNIFORM_BOUNDS, sappo_attack_eps

    try:
        env_id = env.get_attr("spec")[0].id
    except (AttributeError, IndexError, TypeError):
        env_id = None
    try:
        return sappo_attack_eps(str(env_id))
    except ValueError:
        raise ValueError(
            f"attack_eps=None needs one of the paper's environments (families {sorted(PAPER_UNIFORM_BOUNDS)}) "
            f"to look the noise bound up, got env id {env_id!r}; pass attack_eps=<radius of the attack ball>"
        ) from None


class SAPPO(LRPPO):
    """SA-PPO: PPO plus ``kappa * KL(pi(x) || pi(x_adv))`` with ``x_adv`` from an SGLD KL attack.

    Takes every argument of :class:`~stable_baselines3.PPO` plus:

    :param kappa: weight of the regulariser (the paper's ``k_ppo``, in {0.1, 1, 2}); 0 is PPO.
    :param attack_eps: radius of the attack ball; ``None`` uses the paper's uniform-noise bound
        of the environment (e.g. 2 for LavaGap, 0.1 for LunarLander), "eps equal to the noise
        bound". The ball lives in the space the policy sees (after ``VecNormalize``).
    :param attack_steps: SGLD steps of the attack (10 as in SA-PPO).
    :param attack_norm: ``"l2"`` (the paper) or ``"linf"`` (Zhang et al.'s code).
    :param attack_method: ``"sgld"`` (the paper, Zhang et al.) or ``"pgd"``.
    :param warmup_fraction: fraction of the total steps trained without the regulariser (the
        LRPG warm-up, Appendix C: 1/3).
    :param eps_ramp_fraction: after the warm-up, the attack radius grows linearly from 0 to
        ``attack_eps`` over this fraction of the total steps (Zhang et al.'s eps scheduler);
        0 (default) uses the full radius at once.
    :param sa_loss: ``"kl"`` (default): ``KL(pi(x) || pi(x_adv))``, Zhang et al.'s; or
        ``"authors"``: the authors' code's ``KLDivLoss`` on probabilities
        (:func:`authors_sa_loss`; Discrete actions only). The attack is the same for both.

    Logged: ``train/sa_kl`` (the regulariser's value, the KL or the authors' term, mean over
        minibatches), ``train/sa_eps`` (the
    radius used) and ``train/sa_weight`` (kappa after the warm-up, 0 before).
    """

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
        kappa: float = 1.0,
        attack_eps: float | None = None,
        attack_steps: int = 10,
        attack_norm: str = "l2",
        attack_method: str = "sgld",
        warmup_fraction: float = 1.0 / 3.0,
        eps_ramp_fraction: float = 0.0,
        sa_loss: str = "kl",
        _init_setup_model: bool = True,
    ):
        self.kappa = check_number("kappa", kappa, NONNEGATIVE)
        if sa_loss not in SA_LOSSES:
            raise ValueError(f"sa_loss must be one of {list(SA_LOSSES)}, got {sa_loss!r}")
        self.sa_loss = sa_loss
        self.attack_eps = (
            None if attack_eps is None else check_number("attack_eps", attack_eps, POSITIVE)
        )
        self.eps_ramp_fraction = check_number("eps_ramp_fraction", eps_ramp_fraction, UNIT_INTERVAL)
        # validates steps, norm and method now rather than at the first update
        KLAttack(1.0, norm=attack_norm, steps=attack_steps, method=attack_method)
        self.attack_steps = attack_steps
        self.attack_norm = attack_norm
        self.attack_method = attack_method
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
            robustness=None,
            # only the warm-up of the PB-LRL settings applies: SA-PPO has no lambda
            lexicographic={"warmup_fraction": warmup_fraction},
            _init_setup_model=_init_setup_model,
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.attack_eps is None and self.env is not None:
            self.attack_eps = default_attack_eps(self.env)
        if self.sa_loss == "authors" and not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(
                "sa_loss='authors' needs a Discrete action space (the authors' term compares "
                f"categorical probabilities), got {self.action_space}; use sa_loss='kl'"
            )

    @property
    def warmup_fraction(self) -> float:
        """Fraction of the total steps trained as plain PPO."""
        return self.lexicographic.warmup_fraction

    def current_attack_eps(self) -> float:
        """The attack radius now: ``attack_eps``, ramped linearly after the warm-up if asked.

        ``eps = attack_eps * min(1, (t - warmup * T) / (ramp * T))`` with ``t`` the steps done
        and ``T`` this ``learn`` call's total; with ``eps_ramp_fraction=0`` it is ``attack_eps``.
        """
        if self.attack_eps is None:
            raise ValueError(
                "attack_eps is None and could not be looked up: pass attack_eps=<radius>"
            )
        if self.eps_ramp_fraction == 0.0:
            return self.attack_eps
        total = float(self._total_timesteps)
        start = self.warmup_fraction * total
        progress = (
            (self.num_timesteps - start) / (self.eps_ramp_fraction * total) if total > 0 else 1.0
        )
        return self.attack_eps * float(np.clip(progress, 0.0, 1.0))

    def make_attack(self, eps: float | None = None) -> KLAttack:
        """The KL attack of the regulariser at radius ``eps`` (default: :meth:`current_attack_eps`)."""
        return KLAttack(
            self.current_attack_eps() if eps is None else eps,
            norm=self.attack_norm,
            steps=self.attack_steps,
            method=self.attack_method,
        )

    def lrpg_terms(
        self, rollout_data: RolloutBufferSamples, actions: th.Tensor, evaluation: PolicyEvaluation
    ) -> ExtraLoss | None:
        """``kappa * mean_x KL(pi(x) || pi(x_adv))`` (or the authors' term, ``sa_loss``), or
        ``None`` (upstream PPO's loss) when ``kappa == 0``, during the warm-up, or while the
        ramped radius is still 0."""
        active = self.kappa > 0.0 and self.robust_active
        eps = self.current_attack_eps() if active else 0.0
        if eps <= 0.0:
            self._log("sa_weight", 0.0)
            return None
        obs = rollout_data.observations
        x_adv = self.make_attack(eps).perturb(
            obs, policy=self.policy, generator=self._lrpg_generator
        )
        if self.sa_loss == "authors":
            kl = authors_sa_loss(self.policy, obs, x_adv)
        else:
            kl = policy_kl(self.policy, obs, x_adv).mean()
        self._log("sa_kl", kl.item())
        self._log("sa_eps", eps)
        self._log("sa_weight", self.kappa)
        return ExtraLoss(term=self.kappa * kl, k1_weight=1.0)

    def lrpg_record_logs(self) -> None:
        """End of ``train()``: ``train/sa_kl``, ``train/sa_eps``, ``train/sa_weight``."""
        for key, values in self._lrpg_logs.items():
            self.logger.record(f"train/{key}", float(np.mean(values)))

    def learn(
        self: SelfSAPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "SAPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfSAPPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
