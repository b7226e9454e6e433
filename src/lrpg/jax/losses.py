"""The minibatch losses of SB3's PPO and A2C and LRPG's robust terms, as pure JAX functions.

:func:`loss` is one minibatch's loss of :class:`lrpg.LRPPO` / :class:`lrpg.LRA2C` (and so of
SB3's ``PPO`` / ``A2C`` without robustness), term for term as their ``train()`` builds it:

* PPO (``PPO.train``): advantages normalised per minibatch with torch's *unbiased* std plus
  ``1e-8`` (skipped for a minibatch of one row), the clipped surrogate
  ``-mean(min(A r, A clip(r, 1 - c, 1 + c)))``, the value loss ``MSE(returns, V)`` (with
  ``clip_range_vf``: ``V_old + clip(V - V_old, -c_vf, c_vf)``), the entropy loss ``-mean(H)``.
* A2C (``A2C.train``): ``-mean(A log pi)``, advantages normalised only with
  ``normalize_advantage`` (A2C's default is False, and then even a single row is normalised, as
  upstream does), the same value and entropy losses.
* LRPG (:meth:`lrpg.algorithms._lrpg.LexicographicMixin.lrpg_terms`, eq. 8):
  ``w_k1 * (policy_loss + ent_coef * entropy_loss) + vf_coef * value_loss + term``, where ``term``
  is ``w_robust * K`` once the warm-up is over (``K`` = K_T of eqs. 6-7 or K_D of Section 6),
  plus, with K_D, ``vf_coef * MSE(returns, Q(x, a))`` from the start. During the warm-up the
  weights are ``(1, 0)`` (upstream's loss, plus the Q regression with K_D).

The disturbed observations ``y = kernel(x)`` are an argument (:func:`disturb` draws them), so
that a test can feed the SB3 class and this function the same ``y``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import xlogy

from lrpg.jax.networks import ActorCritic, Params, categorical, entropy

Algo = Literal["ppo", "a2c"]


class Batch(NamedTuple):
    """One minibatch, as SB3's ``RolloutBufferSamples`` holds it (actions as integers)."""

    observations: jnp.ndarray
    actions: jnp.ndarray
    old_values: jnp.ndarray
    old_log_prob: jnp.ndarray
    advantages: jnp.ndarray
    returns: jnp.ndarray


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """The hyperparameters of the loss (SB3's constructor arguments of the same names).

    :param algo: ``"ppo"`` or ``"a2c"``.
    :param clip_range: PPO's ratio clip (ignored by A2C).
    :param clip_range_vf: PPO's value clip, ``None`` for none (ignored by A2C).
    :param normalize_advantage: SB3's flag (PPO's default True, A2C's False).
    :param ent_coef: entropy coefficient.
    :param vf_coef: value coefficient (also the Q head's, with K_D).
    """

    algo: Algo = "ppo"
    clip_range: float = 0.2
    clip_range_vf: float | None = None
    normalize_advantage: bool = True
    ent_coef: float = 0.0
    vf_coef: float = 0.5

    def __post_init__(self) -> None:
        if self.algo not in ("ppo", "a2c"):
            raise ValueError(f"algo must be 'ppo' or 'a2c', got {self.algo!r}")


@dataclasses.dataclass(frozen=True)
class RobustConfig:
    """LRPG's robust term: which objective, which side carries the gradient, which kernel.

    :param objective: ``"kt"`` (:class:`lrpg.KT`) or ``"kd"`` (:class:`lrpg.KD`).
    :param gradient: ``"clean"`` or ``"disturbed"`` (and ``"both"`` for K_D), as the classes.
    :param kernel: ``"uniform"`` (:class:`~lrpg.disturbances.UniformNoise`, ``scale`` = bound) or
        ``"gaussian"`` (:class:`~lrpg.disturbances.GaussianNoise`, ``scale`` = std).
    :param scale: the kernel's bound or std.
    :param clip: the kernel's ``(low, high)`` clip, ``None`` for none (the paper).
    """

    objective: Literal["kt", "kd"] = "kt"
    gradient: str = "clean"
    kernel: Literal["uniform", "gaussian"] = "uniform"
    scale: float = 2.0
    clip: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        allowed = (
            ("clean", "disturbed") if self.objective == "kt" else ("clean", "disturbed", "both")
        )
        if self.objective not in ("kt", "kd"):
            raise ValueError(f"objective must be 'kt' or 'kd', got {self.objective!r}")
        if self.gradient not in allowed:
            raise ValueError(
                f"gradient must be one of {allowed} for {self.objective}, got {self.gradient!r}"
            )
        if self.kernel not in ("uniform", "gaussian"):
            raise ValueError(f"kernel must be 'uniform' or 'gaussian', got {self.kernel!r}")

    @classmethod
    def from_objective(cls, robustness: Any) -> RobustConfig:
        """The config of an :class:`lrpg.KT` or :class:`lrpg.KD` with a uniform or Gaussian kernel."""
        from lrpg.disturbances.noise import GaussianNoise, UniformNoise
        from lrpg.objectives import KD, KT

        if not isinstance(robustness, KT | KD):
            raise ValueError(f"robustness must be KT or KD, got {type(robustness).__name__}")
        kernel = robustness.kernel
        if isinstance(kernel, UniformNoise):
            name, scale = "uniform", kernel.bound
        elif isinstance(kernel, GaussianNoise):
            name, scale = "gaussian", kernel.std
        else:
            raise ValueError(
                f"the JAX agents support UniformNoise and GaussianNoise kernels, got {kernel!r}"
            )
        clip = getattr(kernel, "_clip", None)
        if clip is not None:
            clip = (float(clip[0]), float(clip[1]))
        return cls(
            objective="kd" if isinstance(robustness, KD) else "kt",
            gradient=robustness.gradient,
            kernel=name,
            scale=float(scale),
            clip=clip,
        )

    @property
    def requires_q(self) -> bool:
        return self.objective == "kd"


#: SA-PPO's regularisers (``SAPPO``'s ``sa_loss``): Zhang et al.'s KL, or the authors' term
SA_LOSSES = ("kl", "authors")


@dataclasses.dataclass(frozen=True)
class SAConfig:
    """SA-PPO's regulariser (:class:`lrpg.SAPPO`): its weight and the attack that finds ``x_adv``.

    :param kappa: the regulariser's weight.
    :param attack_eps: the radius of the attack ball.
    :param attack_steps: the attack's steps.
    :param attack_norm: ``"l2"`` or ``"linf"``.
    :param attack_method: ``"sgld"`` or ``"pgd"``.
    :param attack_noise: SGLD's noise scale (:class:`lrpg.disturbances.KLAttack`'s ``noise``).
    :param eps_ramp_fraction: after the warm-up, the radius grows linearly from 0 to
        ``attack_eps`` over this fraction of the total steps (0: ``attack_eps`` at once).
    :param loss: ``"kl"`` (Zhang et al.'s KL) or ``"authors"`` (the authors' ``KLDivLoss`` on
        probabilities, :func:`lrpg.algorithms.sappo.authors_sa_loss`).
    """

    kappa: float = 1.0
    attack_eps: float = 2.0
    attack_steps: int = 10
    attack_norm: str = "l2"
    attack_method: str = "sgld"
    attack_noise: float = 0.1
    eps_ramp_fraction: float = 0.0
    loss: str = "kl"

    def __post_init__(self) -> None:
        if self.loss not in SA_LOSSES:
            raise ValueError(f"SA-PPO's loss must be one of {list(SA_LOSSES)}, got {self.loss!r}")
        if self.attack_norm not in ("l2", "linf") or self.attack_method not in ("sgld", "pgd"):
            raise ValueError(
                "attack_norm must be 'l2'/'linf' and attack_method 'sgld'/'pgd', got "
                f"{self.attack_norm!r}, {self.attack_method!r}"
            )
        if not self.kappa >= 0.0 or not self.attack_eps > 0.0 or self.attack_steps < 1:
            raise ValueError(
                "kappa must be >= 0, attack_eps > 0 and attack_steps >= 1, got "
                f"{self.kappa}, {self.attack_eps}, {self.attack_steps}"
            )

    @classmethod
    def from_model(cls, model: Any) -> SAConfig:
        """The settings of an :class:`lrpg.SAPPO` model (its attack radius already resolved)."""
        if model.attack_eps is None:
            raise ValueError("the SAPPO model has no attack_eps; pass attack_eps=<radius>")
        attack = model.make_attack(float(model.attack_eps))
        return cls(
            kappa=float(model.kappa),
            attack_eps=float(model.attack_eps),
            attack_steps=int(model.attack_steps),
            attack_norm=str(model.attack_norm),
            attack_method=str(model.attack_method),
            attack_noise=float(attack.noise),
            eps_ramp_fraction=float(model.eps_ramp_fraction),
            loss=str(model.sa_loss),
        )

    def eps_at(self, num_timesteps: Any, total_timesteps: Any, warmup_fraction: float) -> Any:
        """``SAPPO.current_attack_eps``: ``attack_eps``, or ramped linearly after the warm-up."""
        if self.eps_ramp_fraction == 0.0:
            return jnp.float32(self.attack_eps)
        start = warmup_fraction * total_timesteps
        progress = (num_timesteps - start) / (self.eps_ramp_fraction * total_timesteps)
        return jnp.float32(self.attack_eps) * jnp.clip(progress, 0.0, 1.0).astype(jnp.float32)


class LossInfo(NamedTuple):
    """What SB3 logs per minibatch, and the robust terms (0 where they do not apply)."""

    policy_loss: jnp.ndarray
    value_loss: jnp.ndarray
    entropy_loss: jnp.ndarray
    approx_kl: jnp.ndarray
    clip_fraction: jnp.ndarray
    robust_loss: jnp.ndarray
    q_loss: jnp.ndarray


def disturb(robust: RobustConfig, key: jax.Array, obs: jnp.ndarray) -> jnp.ndarray:
    """``y ~ kernel(. | obs)``: ``obs + U[-b, b]`` or ``obs + N(0, std^2)``, clipped if asked."""
    x = jnp.asarray(obs, jnp.float32)
    if robust.kernel == "uniform":
        noise = (2.0 * jax.random.uniform(key, x.shape) - 1.0) * robust.scale
    else:
        noise = jax.random.normal(key, x.shape) * robust.scale
    y = x + noise
    if robust.clip is not None:
        y = jnp.clip(y, robust.clip[0], robust.clip[1])
    return y


def normalize_advantages(advantages: jnp.ndarray) -> jnp.ndarray:
    """``(A - mean) / (std + 1e-8)`` with torch's unbiased std (``ddof=1``)."""
    return (advantages - advantages.mean()) / (jnp.std(advantages, ddof=1) + 1e-8)


def kt_loss(robust: RobustConfig, out_x: jnp.ndarray, out_y: jnp.ndarray) -> jnp.ndarray:
    """K_T (eq. 6): ``mean 1/2 sum_u (pi(x,u) - pi(y,u))^2``, the other side held constant."""
    if robust.gradient == "clean":
        out_y = jax.lax.stop_gradient(out_y)
    else:
        out_x = jax.lax.stop_gradient(out_x)
    return (0.5 * jnp.square(out_x - out_y).sum(axis=-1)).mean()


def kd_loss(
    robust: RobustConfig, probs_x: jnp.ndarray, probs_y: jnp.ndarray, q_values: jnp.ndarray
) -> jnp.ndarray:
    """K_D (Section 6): ``mean 1/2 D^2``, ``D = sum_u (pi(x,u) - pi(y,u)) Q(x,u)``, Q constant."""
    if robust.gradient == "disturbed":
        probs_x = jax.lax.stop_gradient(probs_x)
    elif robust.gradient == "clean":
        probs_y = jax.lax.stop_gradient(probs_y)
    d = ((probs_x - probs_y) * jax.lax.stop_gradient(q_values)).sum(axis=-1)
    return 0.5 * jnp.square(d).mean()


def loss(
    net: ActorCritic,
    params: Params,
    batch: Batch,
    config: LossConfig,
    robust: RobustConfig | None = None,
    disturbed: jnp.ndarray | None = None,
    weights: tuple[Any, Any] = (1.0, 0.0),
    active: Any = False,
    sa_kappa: float | None = None,
    sa_loss: str = "kl",
) -> tuple[jnp.ndarray, LossInfo]:
    """One minibatch's loss of SB3's PPO / A2C, or of LR-PPO / LR-A2C (eq. 8).

    :param net: the network.
    :param params: its parameters (the gradient is taken with respect to these).
    :param batch: the minibatch.
    :param config: the algorithm's loss hyperparameters.
    :param robust: LRPG's robust term, ``None`` for the plain algorithm.
    :param disturbed: ``y = kernel(x)`` for the minibatch (needed with ``robust``).
    :param weights: eq. 8's ``(w_k1, w_robust)`` (:func:`lrpg.jax.lexicographic.weights`).
    :param active: whether the warm-up is over (a bool or a traced boolean); before, the
        weights are ``(1, 0)`` whatever ``weights`` says.
    :param sa_kappa: SA-PPO instead of LRPG (:class:`lrpg.SAPPO`): the loss is PPO's plus
        ``kappa * mean KL(pi(x) || pi(x_adv))`` where ``active``, with ``x_adv = disturbed``
        (the attack's output, held fixed) and the gradient through both sides.
    :param sa_loss: ``"kl"``, or ``"authors"``: ``mean over samples and actions of p(x) *
        (log p(x) - p(x_adv))`` with ``p(x)`` held fixed (the authors' ``KLDivLoss`` on
        probabilities, :func:`lrpg.algorithms.sappo.authors_sa_loss`).
    :return: ``(loss, info)``; with ``sa_kappa``, ``info.robust_loss`` is the KL (or the
        authors' term).
    """
    if sa_kappa is not None and robust is not None:
        raise ValueError("loss takes robust (LRPG) or sa_kappa (SA-PPO), not both")
    if sa_loss not in SA_LOSSES:
        raise ValueError(f"sa_loss must be one of {list(SA_LOSSES)}, got {sa_loss!r}")
    obs = jnp.asarray(batch.observations, jnp.float32)
    n = obs.shape[0]
    two_sided = robust is not None or sa_kappa is not None
    if two_sided:
        if disturbed is None:
            raise ValueError("loss with a robust or SA term needs the disturbed observations")
        # the joint pass over [x, y], as LexicographicMixin.lrpg_evaluate takes it
        features = net.features(params, jnp.concatenate([obs, jnp.asarray(disturbed, jnp.float32)]))
        logits_all, values_all = net.heads(params, features)
        logits, values = logits_all[:n], values_all[:n]
        log_probs_y, probs_y = categorical(logits_all[n:])
        features_x = features[:n]
    else:
        features_x = net.features(params, obs)
        logits, values = net.heads(params, features_x)
    log_probs, probs_x = categorical(logits)
    actions = jnp.asarray(batch.actions, jnp.int32).reshape(-1)
    log_prob = jnp.take_along_axis(log_probs, actions[:, None], axis=1)[:, 0]
    entropy_loss = -entropy(log_probs, probs_x).mean()

    advantages = batch.advantages
    log_ratio = log_prob - batch.old_log_prob
    if config.algo == "ppo":
        if config.normalize_advantage and n > 1:
            advantages = normalize_advantages(advantages)
        ratio = jnp.exp(log_ratio)
        clipped = jnp.clip(ratio, 1.0 - config.clip_range, 1.0 + config.clip_range)
        policy_loss = -jnp.minimum(advantages * ratio, advantages * clipped).mean()
        clip_fraction = (jnp.abs(ratio - 1.0) > config.clip_range).astype(jnp.float32).mean()
        if config.clip_range_vf is None:
            values_pred = values
        else:
            values_pred = batch.old_values + jnp.clip(
                values - batch.old_values, -config.clip_range_vf, config.clip_range_vf
            )
    else:
        if config.normalize_advantage:
            advantages = normalize_advantages(advantages)
        policy_loss = -(advantages * log_prob).mean()
        clip_fraction = jnp.float32(0.0)
        values_pred = values
    value_loss = jnp.square(batch.returns - values_pred).mean()
    approx_kl = jax.lax.stop_gradient(((jnp.exp(log_ratio) - 1.0) - log_ratio).mean())

    zero = jnp.float32(0.0)
    robust_loss, q_loss = zero, zero
    actor_loss = policy_loss + config.ent_coef * entropy_loss
    if sa_kappa is not None:
        if sa_loss == "authors":
            target = jax.lax.stop_gradient(probs_x)
            robust_loss = (xlogy(target, target) - target * probs_y).mean()
        else:
            robust_loss = (probs_x * (log_probs - log_probs_y)).sum(axis=-1).mean()
        sa_term = jnp.where(active, sa_kappa * robust_loss, 0.0)
        total = actor_loss + config.vf_coef * value_loss + sa_term
    elif robust is None:
        total = actor_loss + config.vf_coef * value_loss
    else:
        k1_weight = jnp.where(active, weights[0], 1.0)
        robust_weight = jnp.where(active, weights[1], 0.0)
        extra = zero
        if robust.requires_q:
            q_values = net.q_values(params, features_x)
            q_taken = jnp.take_along_axis(q_values, actions[:, None], axis=1)[:, 0]
            q_loss = jnp.square(batch.returns - q_taken).mean()
            extra = config.vf_coef * q_loss
            robust_loss = kd_loss(robust, probs_x, probs_y, q_values)
        else:
            robust_loss = kt_loss(robust, probs_x, probs_y)
        extra = extra + robust_weight * robust_loss
        total = k1_weight * actor_loss + config.vf_coef * value_loss + extra
    info = LossInfo(
        policy_loss=policy_loss,
        value_loss=value_loss,
        entropy_loss=entropy_loss,
        approx_kl=approx_kl,
        clip_fraction=clip_fraction,
        robust_loss=jax.lax.stop_gradient(robust_loss),
        q_loss=jax.lax.stop_gradient(q_loss),
    )
    return total, info
