"""PPO, A2C, their LRPG variants and SA-PPO in JAX: rollout, GAE and update as one compiled function.

One :func:`OnPolicy.update` is one iteration of SB3's ``OnPolicyAlgorithm.learn`` loop:

1. **Rollout** (``collect_rollouts``): ``n_steps`` steps of ``n_envs`` environments in a
   ``lax.scan``, actions sampled from the policy, environments reset where an episode ended
   (``DummyVecEnv``'s auto-reset), the reward of a time-limit truncation bootstrapped with
   ``gamma * V(terminal_obs)``; finished episodes' returns go into a window of the last
   ``stats_window_size`` (SB3's ``ep_info_buffer``).
2. **Returns and advantages** by GAE (:mod:`lrpg.jax.advantages`).
3. **PB-LRL step** (``lrpg_begin_update``, LRPG only, ``k1_estimate="return"``): K1 = the mean
   return of the window when an episode ended since the last estimate, lambda and the
   reference move (:mod:`lrpg.jax.lexicographic`), lambda only after the warm-up.
4. **Update** (``train()``): ``n_epochs`` epochs of a fresh permutation split into minibatches of
   ``batch_size`` rows (A2C: one epoch, one minibatch of the whole rollout), each one optimiser
   step on :func:`lrpg.jax.losses.loss` with torch's gradient clipping and Adam / RMSprop
   (:mod:`lrpg.jax.optim`); with ``k1_estimate="surrogate"`` the PB-LRL step follows each.
   SA-PPO (``config.sa``): each minibatch's ``x_adv`` comes from the SGLD KL attack on the
   current parameters (:func:`lrpg.jax.attacks.kl_attack`) and the loss adds
   ``kappa * KL(pi(x) || pi(x_adv))`` after the warm-up (:meth:`lrpg.SAPPO.lrpg_terms`);
   chunks of updates wholly inside the warm-up are compiled without the attack
   (:func:`run_updates`, ``skip_sa_attack``), with the same result.

Everything is a pure function of a :class:`TrainState` pytree, so ``jax.vmap`` trains several
seeds in one program (:func:`train`). Not supported (and refused): ``target_kl``, learning-rate
and clip-range schedules, ``use_sde``, minibatch sizes that do not divide the rollout.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from lrpg._checks import POSITIVE, check_number
from lrpg.jax import lexicographic as jlex
from lrpg.jax import losses, optim
from lrpg.jax.advantages import bootstrap_timeouts, gae
from lrpg.jax.attacks import kl_attack
from lrpg.jax.minigrid import MiniGridJax, make
from lrpg.jax.networks import ActorCritic, Params, categorical
from lrpg.lexicographic import LexicographicConfig


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The hyperparameters, named and defaulted as SB3's (PPO's defaults; see :meth:`a2c`).

    ``loss`` holds the loss's own settings (clip ranges, coefficients), ``robust`` LRPG's term
    (``None``: the plain algorithm), ``sa`` SA-PPO's regulariser instead (PPO only; of the
    PB-LRL settings only the warm-up applies to it), ``lexicographic`` the PB-LRL settings.
    ``reward_scale`` multiplies the rewards the agent learns from, as
    :class:`lrpg.envs.ScaledReward` does for SB3; the episode returns stay in the task's units.
    """

    env_id: str = "MiniGrid-LavaGapS6-v0"
    n_envs: int = 8
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    learning_rate: float = 3e-4
    max_grad_norm: float = 0.5
    optimizer: Literal["adam", "rmsprop"] = "adam"
    adam_eps: float = 1e-5
    rms_prop_alpha: float = 0.99
    rms_prop_eps: float = 1e-5
    stats_window_size: int = 100
    total_timesteps: int = 1_000_000
    loss: losses.LossConfig = losses.LossConfig()
    robust: losses.RobustConfig | None = None
    sa: losses.SAConfig | None = None
    lexicographic: LexicographicConfig = dataclasses.field(default_factory=LexicographicConfig)
    features_dim: int = 64
    reward_scale: float = 1.0

    def __post_init__(self) -> None:
        check_number("reward_scale", self.reward_scale, POSITIVE)
        rows = self.n_envs * self.n_steps
        if self.loss.algo == "ppo" and rows % self.batch_size:
            raise ValueError(
                f"batch_size {self.batch_size} must divide n_envs * n_steps = {rows} "
                "(SB3's smaller last minibatch is not supported)"
            )
        if self.sa is not None and (self.robust is not None or self.loss.algo != "ppo"):
            raise ValueError("sa (SA-PPO) needs loss.algo='ppo' and robust=None")
        if self.optimizer not in ("adam", "rmsprop"):
            raise ValueError(f"optimizer must be 'adam' or 'rmsprop', got {self.optimizer!r}")

    def __hash__(self) -> int:  # LexicographicConfig is a plain dataclass; hash by value
        return hash(repr(self))

    @property
    def minibatches(self) -> int:
        """Minibatches per epoch (A2C: 1, the whole rollout)."""
        rows = self.n_envs * self.n_steps
        return 1 if self.loss.algo == "a2c" else rows // self.batch_size

    @property
    def epochs(self) -> int:
        return 1 if self.loss.algo == "a2c" else self.n_epochs

    @classmethod
    def from_sb3(cls, model: Any, env_id: str, total_timesteps: int) -> TrainConfig:
        """The configuration of an SB3 / LRPG ``PPO`` or ``A2C`` model, or of an
        :class:`lrpg.SAPPO` (e.g. from ``build_model``)."""
        from stable_baselines3 import A2C, PPO

        from lrpg.algorithms.sappo import SAPPO
        from lrpg.envs import reward_scale_of

        if not isinstance(model, PPO | A2C):
            raise ValueError(
                f"model must be a PPO or A2C (or LRPG) model, got {type(model).__name__}"
            )
        algo = "ppo" if isinstance(model, PPO) else "a2c"
        if getattr(model, "target_kl", None) is not None:
            raise ValueError("target_kl is not supported by the JAX trainer")
        if getattr(model, "use_sde", False):
            raise ValueError("use_sde is not supported by the JAX trainer")
        group = model.policy.optimizer.param_groups[0]
        optimizer = "adam" if "betas" in group else "rmsprop"
        clip_range_vf = None
        if algo == "ppo" and model.clip_range_vf is not None:
            clip_range_vf = float(model.clip_range_vf(1.0))
        loss = losses.LossConfig(
            algo=algo,
            clip_range=float(model.clip_range(1.0)) if algo == "ppo" else 0.2,
            clip_range_vf=clip_range_vf,
            normalize_advantage=bool(model.normalize_advantage),
            ent_coef=float(model.ent_coef),
            vf_coef=float(model.vf_coef),
        )
        robustness = getattr(model, "robustness", None)
        return cls(
            env_id=env_id,
            n_envs=model.n_envs,
            n_steps=model.n_steps,
            batch_size=getattr(model, "batch_size", model.n_steps * model.n_envs) or 1,
            n_epochs=getattr(model, "n_epochs", 1),
            gamma=float(model.gamma),
            gae_lambda=float(model.gae_lambda),
            learning_rate=float(model.lr_schedule(1.0)),
            max_grad_norm=float(model.max_grad_norm),
            optimizer=optimizer,
            adam_eps=float(group["eps"]),
            rms_prop_alpha=float(group.get("alpha", 0.99)),
            rms_prop_eps=float(group["eps"]),
            stats_window_size=int(model._stats_window_size),
            total_timesteps=int(total_timesteps),
            loss=loss,
            robust=None if robustness is None else losses.RobustConfig.from_objective(robustness),
            sa=losses.SAConfig.from_model(model) if isinstance(model, SAPPO) else None,
            lexicographic=getattr(model, "lexicographic", LexicographicConfig()),
            features_dim=int(model.policy.features_extractor.features_dim),
            reward_scale=reward_scale_of(model.get_env()),
        )


class TrainState(NamedTuple):
    """One agent's whole training state (a leading axis per seed under :func:`train`)."""

    params: Params
    opt_state: Any
    lex: jlex.LexState
    env_state: Any
    obs: jnp.ndarray
    key: jax.Array
    episode_return: jnp.ndarray  # (n_envs,) running undiscounted return
    episode_returns: jnp.ndarray  # (stats_window_size,) ring buffer of finished episodes
    episode_count: jnp.ndarray  # episodes finished so far
    episode_count_seen: jnp.ndarray  # episodes finished at the last K1 estimate
    num_timesteps: jnp.ndarray


class Transition(NamedTuple):
    observations: jnp.ndarray
    actions: jnp.ndarray
    values: jnp.ndarray
    log_probs: jnp.ndarray
    rewards: jnp.ndarray
    dones: jnp.ndarray


class Metrics(NamedTuple):
    """Per update: SB3's ``rollout/ep_rew_mean`` (NaN before an episode ended) and ``train/*``.

    ``sa_eps`` is SA-PPO's attack radius of the update (0 where the regulariser is off: the
    warm-up, or no SA-PPO); ``loss.robust_loss`` is then its KL (or the authors' term) where the
    regulariser is on and 0 where it is off (a warm-up chunk that runs the attack, at radius
    ~0, would otherwise report that attack's rounding, ~1e-9, where one that skips it reports
    0).
    """

    num_timesteps: jnp.ndarray
    ep_rew_mean: jnp.ndarray
    lam: jnp.ndarray
    k1_hat: jnp.ndarray
    loss: losses.LossInfo
    grad_norm: jnp.ndarray
    sa_eps: jnp.ndarray


@dataclasses.dataclass(frozen=True)
class OnPolicy:
    """The trainer of one configuration: ``init(key)`` and ``update(state)``, pure functions."""

    config: TrainConfig

    def __hash__(self) -> int:
        return hash(self.config)

    @property
    def env(self) -> MiniGridJax:
        return make(self.config.env_id)

    @property
    def net(self) -> ActorCritic:
        env = self.env
        return ActorCritic(
            obs_shape=env.observation_shape,
            n_actions=env.n_actions,
            features_dim=self.config.features_dim,
            q_head=self.config.robust is not None and self.config.robust.requires_q,
        )

    @property
    def tx(self) -> optax.GradientTransformation:
        c = self.config
        if c.optimizer == "adam":
            return optim.adam(c.learning_rate, eps=c.adam_eps)
        return optim.rmsprop(c.learning_rate, alpha=c.rms_prop_alpha, eps=c.rms_prop_eps)

    # ------------------------------------------------------------------ state

    def init(self, key: jax.Array, params: Params | None = None) -> TrainState:
        """A fresh agent: SB3's initialisation (or ``params``), reset environments."""
        c = self.config
        key, key_params, key_env = _init_keys(key)
        if params is None:
            params = self.net.init(key_params)
        env_state, obs = jax.vmap(self.env.reset)(jax.random.split(key_env, c.n_envs))
        return TrainState(
            params=params,
            opt_state=self.tx.init(params),
            lex=jlex.init(c.lexicographic),
            env_state=env_state,
            obs=obs,
            key=key,
            episode_return=jnp.zeros((c.n_envs,), jnp.float32),
            episode_returns=jnp.zeros((c.stats_window_size,), jnp.float32),
            episode_count=jnp.int32(0),
            episode_count_seen=jnp.int32(0),
            num_timesteps=jnp.int32(0),
        )

    def init_seeds(self, seeds: list[int] | np.ndarray) -> TrainState:
        """One fresh agent per seed (a leading seed axis): ``vmap(init)`` over
        ``jax.random.key(seed)``, except that each network is initialised in its own call.

        Why not ``jax.vmap(self.init)`` alone: the orthogonal initialisation is a QR
        factorisation, and a *batched* QR runs in jaxlib's LAPACK kernels, which split the batch
        over XLA's CPU thread pool and wait for the parts from inside that pool. When two such
        kernels (the factorisation and the orthogonal factor of different layers) run at once on
        a 2-core machine, both pool threads wait and nothing runs the parts: the program never
        finishes (docs/jax.md, "The hang on the CPU"; reproduced by
        ``tests/jax/test_onpolicy_init.py``). One QR per call is factorised in place. The
        parameters are the same numbers ``vmap`` would give (the same keys, the same LAPACK
        routine per matrix).
        """
        keys = [jax.random.key(int(seed)) for seed in np.asarray(seeds).reshape(-1)]
        if not keys:
            raise ValueError("init_seeds needs at least one seed")
        init_net, init_agents = _compiled_inits(self)
        params = [init_net(_init_keys(key)[1]) for key in keys]
        stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *params)
        return init_agents(jnp.stack(keys), stacked)

    # ------------------------------------------------------------------ 1. rollout

    def rollout(self, state: TrainState, key: jax.Array) -> tuple[TrainState, Transition]:
        """``n_steps`` steps in every environment (SB3's ``collect_rollouts``)."""
        c, net, env = self.config, self.net, self.env
        step = jax.vmap(env.step_auto_reset)
        window = c.stats_window_size
        rows = jnp.arange(c.n_envs)

        def body(carry, key):  # noqa: ANN001, ANN202
            env_state, obs, ep_return, ep_returns, ep_count = carry
            key_act, key_env = jax.random.split(key)
            logits, values = net.apply(state.params, obs)
            actions = jax.random.categorical(key_act, logits)
            log_probs = categorical(logits)[0][rows, actions]
            env_state, next_obs, reward, terminated, truncated, final_obs = step(
                jax.random.split(key_env, c.n_envs), env_state, actions
            )
            timeout = truncated & ~terminated
            terminal_values = jax.lax.cond(
                jnp.any(timeout),
                lambda: net.apply(state.params, final_obs)[1],
                lambda: jnp.zeros((c.n_envs,), jnp.float32),
            )
            rewards = bootstrap_timeouts(
                reward * c.reward_scale, terminated, truncated, terminal_values, c.gamma
            )
            done = terminated | truncated
            # Monitor's episode return (undiscounted, no bootstrap) into the window, env order
            ep_return = ep_return + reward
            slot = jnp.where(done, (ep_count + jnp.cumsum(done) - 1) % window, window)
            ep_returns = ep_returns.at[slot].set(ep_return, mode="drop")
            ep_count = ep_count + done.sum(dtype=jnp.int32)
            ep_return = jnp.where(done, 0.0, ep_return)
            transition = Transition(obs, actions, values, log_probs, rewards, done)
            return (env_state, next_obs, ep_return, ep_returns, ep_count), transition

        carry = (
            state.env_state,
            state.obs,
            state.episode_return,
            state.episode_returns,
            state.episode_count,
        )
        carry, trajectory = jax.lax.scan(body, carry, jax.random.split(key, c.n_steps))
        env_state, obs, ep_return, ep_returns, ep_count = carry
        state = state._replace(
            env_state=env_state,
            obs=obs,
            episode_return=ep_return,
            episode_returns=ep_returns,
            episode_count=ep_count,
            num_timesteps=state.num_timesteps + c.n_steps * c.n_envs,
        )
        return state, trajectory

    def ep_rew_mean(self, state: TrainState) -> jnp.ndarray:
        """Mean return of the window's episodes (SB3's ``rollout/ep_rew_mean``); NaN if none."""
        n = jnp.minimum(state.episode_count, self.config.stats_window_size)
        valid = jnp.arange(self.config.stats_window_size) < n
        total = jnp.where(valid, state.episode_returns, 0.0).sum()
        return jnp.where(n > 0, total / jnp.maximum(n, 1).astype(jnp.float32), jnp.nan)

    # ------------------------------------------------------------------ 3. PB-LRL, 4. update

    def begin_update(self, state: TrainState, active: jnp.ndarray) -> TrainState:
        """``lrpg_begin_update``: with K1 = the recent return, eq. 1's step if episodes ended."""
        c = self.config
        if c.robust is None or c.lexicographic.k1_estimate != "return":
            return state
        has_k1 = state.episode_count > state.episode_count_seen
        k1 = jnp.nan_to_num(self.ep_rew_mean(state))
        lex = jlex.maybe_step(c.lexicographic, state.lex, k1, has_k1, active)
        return state._replace(lex=lex, episode_count_seen=state.episode_count)

    def sa_off_through(self, num_timesteps: int) -> bool:
        """Whether SA-PPO's regulariser is off in every update whose rollout ends at or before
        ``num_timesteps`` steps (the warm-up, or ``kappa == 0``), so that those updates may skip
        the attack: ``update(state, skip_sa_attack=True)`` computes the same thing without it.

        The warm-up test is :func:`lrpg.jax.lexicographic.robust_active` itself, evaluated on
        the count, so it agrees with the one inside the program at every step.
        """
        c = self.config
        if c.sa is None:
            return False
        if c.sa.kappa <= 0.0:
            return True
        count = jnp.asarray(num_timesteps, dtype=jnp.int32)
        return not bool(jlex.robust_active(c.lexicographic, count, c.total_timesteps))

    def update(self, state: TrainState, skip_sa_attack: bool = False) -> tuple[TrainState, Metrics]:
        """One rollout and one ``train()`` (see the module docstring).

        :param skip_sa_attack: a static promise, for SA-PPO, that its regulariser is off in this
            update (:meth:`sa_off_through`): the SGLD attack, which costs far more than the rest
            of the update and whose term would be multiplied away, is not computed, and ``x``
            itself stands in for ``x_adv`` in the loss's joint pass (the same shapes, so the
            same arithmetic on ``x``; the attack ran at radius ~0 there anyway). Parameters,
            optimiser state, random keys and metrics are equal to the bit with and without it
            (``tests/jax/test_sa_warmup_skip.py``).
        """
        c, net, tx = self.config, self.net, self.tx
        if skip_sa_attack and c.sa is None:
            raise ValueError("skip_sa_attack applies to SA-PPO only (config.sa is None)")
        key, key_rollout, key_epochs = jax.random.split(state.key, 3)
        state, traj = self.rollout(state._replace(key=key), key_rollout)
        last_values = net.apply(state.params, state.obs)[1]
        advantages, returns = gae(
            traj.rewards, traj.values, traj.dones, last_values, c.gamma, c.gae_lambda
        )
        active = jlex.robust_active(c.lexicographic, state.num_timesteps, c.total_timesteps)
        state = self.begin_update(state, active)

        rows = c.n_steps * c.n_envs
        data = losses.Batch(
            observations=traj.observations.reshape(rows, *traj.observations.shape[2:]),
            actions=traj.actions.reshape(rows),
            old_values=traj.values.reshape(rows),
            old_log_prob=traj.log_probs.reshape(rows),
            advantages=advantages.reshape(rows),
            returns=returns.reshape(rows),
        )
        surrogate = c.robust is not None and c.lexicographic.k1_estimate == "surrogate"
        sa = c.sa
        sa_eps = jnp.float32(0.0)
        if sa is not None:  # SAPPO.lrpg_terms: no term during the warm-up or at radius 0
            sa_eps = sa.eps_at(
                state.num_timesteps, c.total_timesteps, c.lexicographic.warmup_fraction
            )
            sa_eps = jnp.where(active & (sa.kappa > 0.0), sa_eps, 0.0)
        sa_on = sa_eps > 0.0
        # a warm-up chunk multiplies the SA term away: computing it with the KL whatever
        # sa.loss says compiles one program for every sa_loss, so their warm-ups (PPO) give the
        # same agents to the bit (another formula there rounds the shared pass differently)
        sa_loss = "kl" if skip_sa_attack or sa is None else sa.loss

        def objective(params, batch, disturbed, weights):  # noqa: ANN001, ANN202
            if sa is not None:
                return losses.loss(
                    net,
                    params,
                    batch,
                    c.loss,
                    None,
                    disturbed,
                    weights,
                    sa_on,
                    sa.kappa,
                    sa_loss=sa_loss,
                )
            return losses.loss(net, params, batch, c.loss, c.robust, disturbed, weights, active)

        value_and_grad = jax.value_and_grad(objective, has_aux=True)

        def minibatch(carry, inputs):  # noqa: ANN001, ANN202
            params, opt_state, lex = carry
            batch, key = inputs
            disturbed = None
            if c.robust is not None:
                disturbed = losses.disturb(c.robust, key, batch.observations)
            elif skip_sa_attack:  # a stand-in of x_adv's shape: its term is multiplied away
                disturbed = jax.lax.stop_gradient(jnp.asarray(batch.observations, jnp.float32))
            elif sa is not None:  # x_adv of the current parameters, held fixed
                disturbed = kl_attack(
                    net,
                    params,
                    key,
                    batch.observations,
                    jnp.maximum(sa_eps, 1e-12),
                    norm=sa.attack_norm,
                    steps=sa.attack_steps,
                    method=sa.attack_method,
                    noise=sa.attack_noise,
                )
            weights = jlex.weights(c.lexicographic, lex)
            (_, info), grads = value_and_grad(params, batch, disturbed, weights)
            grads, norm = optim.clip_grad_norm(grads, c.max_grad_norm)
            updates, opt_state = tx.update(grads, opt_state, params)
            params = optax.apply_updates(params, updates)
            if surrogate:
                lex = jlex.step(c.lexicographic, lex, -info.policy_loss, active)
            return (params, opt_state, lex), (info, norm)

        def epoch(carry, key):  # noqa: ANN001, ANN202
            key_perm, key_noise = jax.random.split(key)
            order = jax.random.permutation(key_perm, rows)
            batches = jax.tree.map(
                lambda x: x[order].reshape(c.minibatches, -1, *x.shape[1:]), data
            )
            keys = jax.random.split(key_noise, c.minibatches)
            return jax.lax.scan(minibatch, carry, (batches, keys))

        carry = (state.params, state.opt_state, state.lex)
        (params, opt_state, lex), (infos, norms) = jax.lax.scan(
            epoch, carry, jax.random.split(key_epochs, c.epochs)
        )
        state = state._replace(params=params, opt_state=opt_state, lex=lex)
        loss_info = jax.tree.map(jnp.mean, infos)
        if sa is not None:  # an SA term that is off reports 0, not the rounding of a ~0 attack
            loss_info = loss_info._replace(robust_loss=jnp.where(sa_on, loss_info.robust_loss, 0.0))
        metrics = Metrics(
            num_timesteps=state.num_timesteps,
            ep_rew_mean=self.ep_rew_mean(state),
            lam=lex.lam,
            k1_hat=jnp.where(lex.has_reference, lex.k1_hat, jnp.nan),
            loss=loss_info,
            grad_norm=norms.mean(),
            sa_eps=sa_eps,
        )
        return state, metrics


def _init_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """How :meth:`OnPolicy.init` splits an agent's key: (the agent's own, the network's, the
    environments')."""
    key, key_params, key_env = jax.random.split(key, 3)
    return key, key_params, key_env


@functools.lru_cache(maxsize=16)
def _compiled_inits(trainer: OnPolicy) -> tuple[Any, Any]:
    """``jit(net.init)`` and ``jit(vmap(init))`` of a trainer, compiled once per configuration."""
    return jax.jit(trainer.net.init), jax.jit(jax.vmap(trainer.init))


def run_updates(
    trainer: OnPolicy, state: TrainState, length: int, skip_sa_attack: bool = False
) -> tuple[TrainState, Metrics]:
    """``length`` updates of every seed (``vmap``) in one ``lax.scan``: the body that
    :func:`train` and the experiments' cell trainer compile, once per static ``length`` and
    ``skip_sa_attack`` (true only for chunks inside SA-PPO's warm-up,
    :meth:`OnPolicy.sa_off_through`)."""
    update = jax.vmap(functools.partial(trainer.update, skip_sa_attack=skip_sa_attack))
    return jax.lax.scan(lambda s, _: update(s), state, None, length=length)


def chunk_plan(trainer: OnPolicy, n_updates: int, chunk: int) -> list[tuple[int, bool]]:
    """The compiled calls that train ``n_updates`` updates from step 0: per call, ``(length,
    skip_sa_attack)`` for :func:`run_updates`, calls of ``chunk`` updates and a shorter last
    one, the attack skipped in those wholly inside SA-PPO's warm-up."""
    per_update = trainer.config.n_steps * trainer.config.n_envs
    plan, done = [], 0
    while done < n_updates:
        length = min(chunk, n_updates - done)
        done += length
        plan.append((length, trainer.sa_off_through(done * per_update)))
    return plan


def train(
    config: TrainConfig,
    seeds: list[int] | np.ndarray,
    n_updates: int | None = None,
    chunk: int = 10,
    callback: Any = None,
) -> tuple[TrainState, Metrics]:
    """Train one agent per seed in one compiled program (``vmap`` over the seeds).

    :param config: the hyperparameters.
    :param seeds: one integer per agent.
    :param n_updates: rollouts per agent (default: enough for ``config.total_timesteps``).
    :param chunk: updates per compiled call (a ``lax.scan``); ``callback(metrics)`` after each.
    :return: the final states (leading seed axis) and the metrics ``(n_updates, n_seeds)``.
    """
    trainer = OnPolicy(config)
    per_update = config.n_steps * config.n_envs
    if n_updates is None:
        n_updates = -(-config.total_timesteps // per_update)
    state = trainer.init_seeds(seeds)

    run_jit = jax.jit(functools.partial(run_updates, trainer), static_argnums=(1, 2))
    history = []
    for program in chunk_plan(trainer, n_updates, chunk):
        state, metrics = run_jit(state, *program)
        history.append(metrics)
        if callback is not None:
            callback(metrics)
    return state, jax.tree.map(lambda *m: jnp.concatenate(m), *history)
