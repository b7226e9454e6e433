"""The JAX agents against the SB3 classes: same weights, same batch -> same losses, gradients, steps.

Each test builds the real SB3 / LRPG model (``PPO``, ``A2C``, ``LRPPO``, ``LRA2C`` with the Table 2
CNN on LavaGap), converts its initial weights to JAX, fills its rollout buffer with one batch of
real MiniGrid observations (random actions, advantages and returns, old log-probabilities near
the current ones so that PPO's ratio clips some rows) and runs its own ``train()``; the JAX side
takes the same optimiser steps on the same rows in the same order (numpy's permutation is
seeded), with the same disturbed observations for the robust terms (:class:`SequenceNoise`).
Compared per step: the total loss and its logged parts, the gradients after ``clip_grad_norm_``
and, at the end, every parameter, to ``rtol=1e-4``.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np
import pytest

pytest.importorskip("jax.numpy")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import optax  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3 import A2C, PPO  # noqa: E402
from stable_baselines3.common.logger import Logger  # noqa: E402

from lrpg import KD, KT, LRA2C, LRPPO, SAPPO  # noqa: E402
from lrpg.disturbances.base import Perturbation  # noqa: E402
from lrpg.envs import make_vec_env  # noqa: E402
from lrpg.jax import lexicographic as jlex  # noqa: E402
from lrpg.jax import losses, optim  # noqa: E402
from lrpg.jax.networks import ActorCritic, categorical  # noqa: E402
from lrpg.nets import minigrid_policy_kwargs  # noqa: E402

ENV_ID = "MiniGrid-LavaGapS6-v0"
N_ENVS, N_STEPS = 8, 8
N_ROWS = N_ENVS * N_STEPS
PERMUTATION_SEED = 1234


class SequenceNoise(Perturbation):
    """``y = obs + noises[i]`` at the i-th call (the rows in the order the minibatch has them)."""

    def __init__(self, noises: list[np.ndarray]) -> None:
        self.noises = [th.as_tensor(n, dtype=th.float32) for n in noises]
        self.calls = 0

    def perturb(self, obs: th.Tensor, policy: Any = None, generator: Any = None) -> th.Tensor:
        noise = self.noises[self.calls]
        self.calls += 1
        return obs.float() + noise


def minigrid_observations(n_rows: int = N_ROWS, seed: int = 0) -> np.ndarray:
    """``n_rows`` observations of real LavaGap episodes under random actions, ``(n, 3, 7, 7)``."""
    env = make_vec_env(ENV_ID, n_envs=N_ENVS, seed=seed)
    rng = np.random.default_rng(seed)
    seen = [env.reset()]
    for _ in range(3 * n_rows // N_ENVS):
        obs, *_ = env.step(rng.integers(0, 3, N_ENVS))  # turns and forward: the view changes
        seen.append(obs)
    env.close()
    pool = np.concatenate(seen)
    return pool[rng.choice(len(pool), n_rows, replace=False)].astype(np.float32)


def build(cls: type, n_steps: int = N_STEPS, **kwargs: Any) -> Any:
    """An SB3 (or LRPG) on-policy model with the Table 2 CNN on LavaGap, CPU, with a silent logger."""
    env = make_vec_env(ENV_ID, n_envs=N_ENVS, seed=0)
    policy_kwargs = minigrid_policy_kwargs(**kwargs.pop("policy_kwargs", {}))
    model = cls(
        "MlpPolicy",
        env,
        n_steps=n_steps,
        policy_kwargs=policy_kwargs,
        seed=0,
        device="cpu",
        **kwargs,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def permutations(n_calls: int, n_rows: int = N_ROWS) -> list[np.ndarray]:
    """The row orders ``RolloutBuffer.get`` draws in ``n_calls`` calls after :func:`run_sb3`'s seed."""
    state = np.random.get_state()
    np.random.seed(PERMUTATION_SEED)
    orders = [np.random.permutation(n_rows) for _ in range(n_calls)]
    np.random.set_state(state)
    return orders


def run_sb3(model: Any, data: dict[str, np.ndarray]) -> tuple[list[dict[str, th.Tensor]], dict]:
    """``model.train()`` on ``data`` (flat rows); the clipped gradients of each step and the logs."""
    buffer = model.rollout_buffer
    buffer.reset()
    buffer.observations = data["observations"].astype(np.float32)
    buffer.actions = data["actions"].astype(np.float32).reshape(-1, 1)
    for name in ("values", "log_probs", "advantages", "returns"):
        buffer.__dict__[name] = data[name].astype(np.float32).reshape(-1, 1)
    buffer.rewards = np.zeros_like(buffer.values)
    buffer.episode_starts = np.zeros_like(buffer.values)
    buffer.pos, buffer.full, buffer.generator_ready = buffer.buffer_size, True, True

    grads: list[dict[str, th.Tensor]] = []
    optimizer = model.policy.optimizer
    original_step = optimizer.step

    def step(*args: Any, **kwargs: Any) -> Any:
        grads.append({n: p.grad.detach().clone() for n, p in model.policy.named_parameters()})
        return original_step(*args, **kwargs)

    optimizer.step = step
    state = np.random.get_state()
    np.random.seed(PERMUTATION_SEED)
    try:
        model.train()
    finally:
        np.random.set_state(state)
        optimizer.step = original_step
    return grads, dict(model.logger.name_to_value)


def assert_tree_close(actual: Any, expected: Any, rtol: float = 1e-4, what: str = "") -> None:
    """Leaf by leaf ``allclose``: ``rtol``, and an absolute floor of ``rtol`` times the leaf's max."""
    import jax

    flat_a, tree_a = jax.tree.flatten(actual)
    flat_e, tree_e = jax.tree.flatten(expected)
    assert tree_a == tree_e, (tree_a, tree_e)
    paths = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(actual)[0]]
    for path, a, e in zip(paths, flat_a, flat_e, strict=True):
        a, e = np.asarray(a), np.asarray(e)
        scale = float(np.abs(e).max()) if e.size else 0.0
        np.testing.assert_allclose(
            a, e, rtol=rtol, atol=rtol * scale + 1e-9, err_msg=f"{what}{path}"
        )


# ---------------------------------------------------------------------------------- the JAX side

NET = ActorCritic(obs_shape=(3, 7, 7), n_actions=7)
FIELDS = ("observations", "actions", "values", "log_probs", "advantages", "returns")


def make_data(params: Any, obs: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """A batch around the policy ``params``: old log-probs within ~0.3 of the current ones."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 7, len(obs))
    logits, values = NET.apply(params, obs)
    log_prob = np.asarray(categorical(logits)[0])[np.arange(len(obs)), actions]
    values = np.asarray(values)
    return {
        "observations": obs,
        "actions": actions,
        "values": (values + 0.1 * rng.standard_normal(len(obs))).astype(np.float32),
        "log_probs": (log_prob + 0.3 * rng.standard_normal(len(obs))).astype(np.float32),
        "advantages": rng.standard_normal(len(obs)).astype(np.float32),
        "returns": (values + 0.5 * rng.standard_normal(len(obs))).astype(np.float32),
    }


def run_jax(
    params: Any,
    data: dict[str, np.ndarray],
    config: losses.LossConfig,
    tx: optax.GradientTransformation,
    max_grad_norm: float,
    orders: list[np.ndarray],
    net: ActorCritic = NET,
    robust: losses.RobustConfig | None = None,
    noise: np.ndarray | None = None,
    weights: tuple[Any, Any] = (1.0, 0.0),
    active: bool = False,
    sa_kappa: float | None = None,
    sa_loss: str = "kl",
) -> tuple[Any, list[tuple[Any, losses.LossInfo, Any, Any]]]:
    """The optimiser steps of SB3's ``train()`` on the rows in ``orders``, one step per order."""

    def objective(p, batch, disturbed):  # noqa: ANN001, ANN202
        return losses.loss(
            net, p, batch, config, robust, disturbed, weights, active, sa_kappa, sa_loss=sa_loss
        )

    value_and_grad = jax.jit(jax.value_and_grad(objective, has_aux=True))
    opt_state = tx.init(params)
    steps = []
    for order in orders:
        batch = losses.Batch(*(jnp.asarray(data[k][order]) for k in FIELDS))
        disturbed = None if noise is None else batch.observations + noise[order]
        (total, info), grads = value_and_grad(params, batch, disturbed)
        grads, norm = optim.clip_grad_norm(grads, max_grad_norm)
        updates, opt_state = tx.update(grads, opt_state, params)
        params = optax.apply_updates(params, updates)
        steps.append((total, info, grads, norm))
    return params, steps


def compare(
    model: Any,
    net: ActorCritic,
    sb3_grads: list[dict[str, th.Tensor]],
    params: Any,
    steps: list[Any],
) -> None:
    """Per-step clipped gradients and the final parameters of both sides."""
    assert len(sb3_grads) == len(steps)
    for i, (grads_torch, (_, _, grads_jax, _)) in enumerate(zip(sb3_grads, steps, strict=True)):
        assert_tree_close(grads_jax, net.from_torch(grads_torch), what=f"step {i} grad ")
    assert_tree_close(params, net.from_torch(model.policy.state_dict()), what="params ")


def logged_mean(steps: list[Any], field: str) -> float:
    return float(np.mean([getattr(info, field) for _, info, _, _ in steps]))


@pytest.fixture(scope="module")
def observations() -> np.ndarray:
    return minigrid_observations()


# ---------------------------------------------------------------------------------- network


def test_weight_conversion_round_trip_and_forward(observations: np.ndarray) -> None:
    model = build(PPO, batch_size=N_ROWS)
    state = model.policy.state_dict()
    params = NET.from_torch(state)
    back = NET.to_torch(params, state)
    assert back.keys() == state.keys()
    assert all(th.equal(back[k], state[k]) for k in state)
    with th.no_grad():
        obs = th.as_tensor(observations)
        probs = model.policy.get_distribution(obs).distribution.probs.numpy()
        values = model.policy.predict_values(obs).numpy()[:, 0]
    logits, jvalues = NET.apply(params, observations)
    np.testing.assert_allclose(np.asarray(categorical(logits)[1]), probs, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(jvalues), values, rtol=1e-5, atol=1e-6)


def test_init_matches_sb3_scales() -> None:
    """Orthogonal init with SB3's gains: W^T W = gain^2 I on the smaller side, zero biases."""
    params = jax.jit(ActorCritic((3, 7, 7), 7, q_head=True).init)(jax.random.key(0))
    for name, gain in (("conv0", 2**0.5), ("conv2", 2**0.5), ("action", 0.01), ("value", 1.0)):
        w = np.asarray(params[name]["kernel"])
        gram = w.T @ w if w.shape[0] >= w.shape[1] else w @ w.T
        np.testing.assert_allclose(gram, gain**2 * np.eye(len(gram)), atol=1e-5 * max(1, gain**2))
        assert not np.any(np.asarray(params[name]["bias"]))
    assert np.abs(np.asarray(params["q"]["kernel"])).max() <= 1 / 8  # U(+-1/sqrt(64))


# ---------------------------------------------------------------------------------- PPO, A2C


@pytest.mark.parametrize(
    "kwargs",
    [
        {},  # SB3's defaults: Adam eps 1e-5, no value clip, no entropy
        pytest.param(
            {
                "ent_coef": 0.01,
                "clip_range_vf": 0.05,
                "max_grad_norm": 0.3,
                "policy_kwargs": {"optimizer_kwargs": {"eps": 1e-8}},  # Table 6's Adam
            },
            marks=pytest.mark.slow,
        ),
    ],
)
def test_ppo_losses_gradients_and_steps(observations: np.ndarray, kwargs: dict) -> None:
    model = build(PPO, batch_size=N_ROWS, n_epochs=3, learning_rate=1e-3, **kwargs)
    params = NET.from_torch(model.policy.state_dict())
    data = make_data(params, observations, seed=1)
    sb3_grads, logs = run_sb3(model, data)
    config = losses.LossConfig(
        "ppo",
        clip_range=0.2,
        clip_range_vf=kwargs.get("clip_range_vf"),
        ent_coef=kwargs.get("ent_coef", 0.0),
        vf_coef=0.5,
    )
    params, steps = run_jax(
        params, data, config, optim.from_sb3(model), model.max_grad_norm, permutations(3)
    )
    compare(model, NET, sb3_grads, params, steps)
    assert float(steps[0][3]) > model.max_grad_norm  # the clip acted
    np.testing.assert_allclose(float(steps[-1][0]), logs["train/loss"], rtol=1e-4)
    for ours, theirs in (
        ("policy_loss", "policy_gradient_loss"),
        ("value_loss", "value_loss"),
        ("entropy_loss", "entropy_loss"),
        ("clip_fraction", "clip_fraction"),
    ):
        np.testing.assert_allclose(logged_mean(steps, ours), logs[f"train/{theirs}"], rtol=1e-4)
    assert 0.0 < logs["train/clip_fraction"] < 1.0  # the ratio clip acted on some rows


@pytest.mark.parametrize(
    "kwargs",
    [
        {},  # SB3's A2C: RMSprop(alpha 0.99, eps 1e-5), no advantage normalisation
        pytest.param(
            {
                "ent_coef": 0.01,
                "vf_coef": 0.05,
                "max_grad_norm": 0.9,
                "use_rms_prop": False,  # Table 3: Adam
                "normalize_advantage": True,
                "policy_kwargs": {"optimizer_kwargs": {"eps": 1e-8}},
            },
            marks=pytest.mark.slow,
        ),
    ],
)
def test_a2c_losses_gradients_and_steps(observations: np.ndarray, kwargs: dict) -> None:
    model = build(A2C, learning_rate=1e-3, **kwargs)
    params = NET.from_torch(model.policy.state_dict())
    data = make_data(params, observations, seed=2)
    tx = optim.from_sb3(model)
    # three train() calls on the same batch: RMSprop's / Adam's state over several steps
    sb3_grads, logs = [], {}
    for _ in range(3):
        grads, logs = run_sb3(model, data)
        sb3_grads += grads
    config = losses.LossConfig(
        "a2c",
        normalize_advantage=kwargs.get("normalize_advantage", False),
        ent_coef=kwargs.get("ent_coef", 0.0),
        vf_coef=kwargs.get("vf_coef", 0.5),
    )
    params, steps = run_jax(params, data, config, tx, model.max_grad_norm, permutations(1) * 3)
    compare(model, NET, sb3_grads, params, steps)
    for field in ("policy_loss", "value_loss", "entropy_loss"):
        np.testing.assert_allclose(
            float(getattr(steps[-1][1], field)), logs[f"train/{field}"], rtol=1e-4
        )


def test_torch_rmsprop_and_adam_step_equal_optax() -> None:
    """One raw optimiser step on random tensors (eps large, where its placement shows)."""
    rng = np.random.default_rng(0)
    w0, g = rng.standard_normal((5, 4)), 1e-2 * rng.standard_normal((5, 4))
    for torch_opt, ours in (
        (
            lambda p: th.optim.RMSprop(p, lr=0.1, alpha=0.99, eps=0.01),
            optim.rmsprop(0.1, 0.99, 0.01),
        ),
        (lambda p: th.optim.Adam(p, lr=0.1, eps=0.01), optim.adam(0.1, eps=0.01)),
    ):
        p = th.nn.Parameter(th.tensor(w0, dtype=th.float32))
        opt = torch_opt([p])
        params = jnp.asarray(w0, jnp.float32)
        state = ours.init(params)
        for _ in range(3):
            p.grad = th.tensor(g, dtype=th.float32)
            opt.step()
            updates, state = ours.update(jnp.asarray(g, jnp.float32), state, params)
            params = optax.apply_updates(params, updates)
        np.testing.assert_allclose(np.asarray(params), p.detach().numpy(), rtol=1e-6, atol=1e-7)


def test_clip_grad_norm_is_torchs() -> None:
    rng = np.random.default_rng(0)
    tensors = [rng.standard_normal(s).astype(np.float32) for s in ((3, 4), (5,), (2, 2, 2))]
    for max_norm in (0.5, 100.0):
        ps = [th.nn.Parameter(th.zeros(t.shape)) for t in tensors]
        for p, t in zip(ps, tensors, strict=True):
            p.grad = th.tensor(t)
        total = th.nn.utils.clip_grad_norm_(ps, max_norm)
        clipped, norm = optim.clip_grad_norm([jnp.asarray(t) for t in tensors], max_norm)
        np.testing.assert_allclose(float(norm), float(total), rtol=1e-6)
        for c, p in zip(clipped, ps, strict=True):
            np.testing.assert_allclose(np.asarray(c), p.grad.numpy(), rtol=1e-6)


# ---------------------------------------------------------------------------------- LRPG


def _lr_setup(model: Any, lam: float) -> None:
    """Past the warm-up (warmup_fraction 0, 64 steps done) with the given lambda."""
    model.num_timesteps, model._total_timesteps = N_ROWS, 10 * N_ROWS
    model.lexicographic_state.lam = lam


@pytest.mark.parametrize(
    ("gradient", "weighting"), [("clean", "normalised"), ("disturbed", "paper")]
)
def test_lrppo_kt(observations: np.ndarray, gradient: str, weighting: str) -> None:
    n_epochs = 2
    orders = permutations(n_epochs)
    rng = np.random.default_rng(3)
    noise = (2.0 * rng.random(observations.shape, dtype=np.float32) - 1.0) * 2.0  # U[-2, 2]
    kernel = SequenceNoise([noise[o] for o in orders])
    model = build(
        LRPPO,
        batch_size=N_ROWS,
        n_epochs=n_epochs,
        learning_rate=1e-3,
        ent_coef=0.01,
        robustness=KT(kernel, gradient=gradient),
        lexicographic={"warmup_fraction": 0.0, "weighting": weighting},
    )
    _lr_setup(model, lam=0.7)
    params = NET.from_torch(model.policy.state_dict())
    data = make_data(params, observations, seed=4)
    lex = model.lexicographic
    weights = jlex.weights(lex, jlex.from_state(model.lexicographic_state))
    np.testing.assert_allclose(weights, model.lexicographic_state.weights(), rtol=1e-6)
    sb3_grads, logs = run_sb3(model, data)
    assert kernel.calls == n_epochs
    robust = losses.RobustConfig("kt", gradient=gradient, kernel="uniform", scale=2.0)
    config = losses.LossConfig("ppo", ent_coef=0.01)
    params, steps = run_jax(
        params,
        data,
        config,
        optim.from_sb3(model),
        model.max_grad_norm,
        orders,
        robust=robust,
        noise=noise,
        weights=weights,
        active=True,
    )
    compare(model, NET, sb3_grads, params, steps)
    np.testing.assert_allclose(float(steps[-1][0]), logs["train/loss"], rtol=1e-4)
    np.testing.assert_allclose(
        logged_mean(steps, "robust_loss"), logs["train/robust_loss"], rtol=1e-4
    )


@pytest.mark.parametrize(
    ("gradient", "active"),
    [
        ("disturbed", True),
        pytest.param("both", True, marks=pytest.mark.slow),
        pytest.param("disturbed", False, marks=pytest.mark.slow),  # the warm-up: Q regression only
    ],
)
def test_lra2c_kd(observations: np.ndarray, gradient: str, active: bool) -> None:
    orders = permutations(1)
    rng = np.random.default_rng(5)
    noise = (2.0 * rng.random(observations.shape, dtype=np.float32) - 1.0) * 2.0
    kernel = SequenceNoise([noise[orders[0]]] * 3)
    model = build(
        LRA2C,
        learning_rate=1e-3,
        ent_coef=0.01,
        vf_coef=0.25,
        robustness=KD(kernel, gradient=gradient),
        lexicographic={"warmup_fraction": 0.0 if active else 1.0},
    )
    _lr_setup(model, lam=0.4)
    net = ActorCritic((3, 7, 7), 7, q_head=True)
    params = net.from_torch(model.policy.state_dict())
    data = make_data(params, observations, seed=6)
    weights = jlex.weights(model.lexicographic, jlex.from_state(model.lexicographic_state))
    sb3_grads = []
    for _ in range(2):
        grads, logs = run_sb3(model, data)
        sb3_grads += grads
    robust = losses.RobustConfig("kd", gradient=gradient, kernel="uniform", scale=2.0)
    config = losses.LossConfig("a2c", normalize_advantage=False, ent_coef=0.01, vf_coef=0.25)
    params, steps = run_jax(
        params,
        data,
        config,
        optim.from_sb3(model),
        model.max_grad_norm,
        orders * 2,
        net=net,
        robust=robust,
        noise=noise,
        weights=weights,
        active=active,
    )
    compare(model, net, sb3_grads, params, steps)
    np.testing.assert_allclose(float(steps[-1][1].q_loss), logs["train/q_loss"], rtol=1e-4)
    if active:
        np.testing.assert_allclose(
            float(steps[-1][1].robust_loss), logs["train/robust_loss"], rtol=1e-4
        )
    else:
        assert "train/robust_loss" not in logs


@pytest.mark.parametrize("sa_loss", ["kl", "authors"])
def test_sappo_kl_term(observations: np.ndarray, sa_loss: str) -> None:
    """SA-PPO's ``kappa * KL(pi(x) || pi(x_adv))`` (or the authors' ``KLDivLoss`` on
    probabilities) with the attack's output given to both sides."""
    n_epochs = 2
    orders = permutations(n_epochs)
    rng = np.random.default_rng(8)
    x_adv = rng.standard_normal(observations.shape).astype(np.float32) * 0.5  # an offset
    attack = SequenceNoise([x_adv[o] for o in orders])
    model = build(
        SAPPO,
        batch_size=N_ROWS,
        n_epochs=n_epochs,
        learning_rate=1e-3,
        kappa=0.5,
        attack_eps=1.0,
        warmup_fraction=0.0,
        sa_loss=sa_loss,
    )
    model.make_attack = lambda eps=None: attack  # the SGLD attack's output, fixed
    model.num_timesteps, model._total_timesteps = N_ROWS, 10 * N_ROWS
    params = NET.from_torch(model.policy.state_dict())
    data = make_data(params, observations, seed=9)
    sb3_grads, logs = run_sb3(model, data)
    assert attack.calls == n_epochs
    params, steps = run_jax(
        params,
        data,
        losses.LossConfig("ppo"),
        optim.from_sb3(model),
        model.max_grad_norm,
        orders,
        noise=x_adv,
        active=True,
        sa_kappa=0.5,
        sa_loss=sa_loss,
    )
    compare(model, NET, sb3_grads, params, steps)
    # the KL of the near-uniform initial policy is ~3e-5: float32 cancellation, hence atol
    np.testing.assert_allclose(
        logged_mean(steps, "robust_loss"), logs["train/sa_kl"], rtol=1e-4, atol=1e-7
    )
    np.testing.assert_allclose(float(steps[-1][0]), logs["train/loss"], rtol=1e-4)


# ---------------------------------------------------------------------------------- kernels


def test_disturb_kernels_statistics() -> None:
    x = jnp.zeros((200, 3, 7, 7))
    key = jax.random.key(0)

    def draw(robust):  # noqa: ANN001, ANN202
        return np.asarray(jax.jit(partial(losses.disturb, robust))(key, x))

    u = draw(losses.RobustConfig(kernel="uniform", scale=2.0))
    assert -2.0 <= u.min() < -1.99 and 1.99 < u.max() <= 2.0
    assert abs(u.mean()) < 0.03 and abs(u.var() - 4.0 / 3.0) < 0.03
    g = draw(losses.RobustConfig(kernel="gaussian", scale=0.5))
    assert abs(g.mean()) < 0.02 and abs(g.std() - 0.5) < 0.01
    c = draw(losses.RobustConfig(kernel="gaussian", scale=0.5, clip=(0.0, 10.0)))
    assert float(c.min()) == 0.0


def test_robust_config_from_objective() -> None:
    from lrpg.disturbances.noise import GaussianNoise, UniformNoise

    assert losses.RobustConfig.from_objective(KT(UniformNoise(1.5), gradient="disturbed")) == (
        losses.RobustConfig("kt", "disturbed", "uniform", 1.5)
    )
    assert losses.RobustConfig.from_objective(KD(GaussianNoise(0.5))) == (
        losses.RobustConfig("kd", "disturbed", "gaussian", 0.5)
    )
