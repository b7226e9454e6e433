"""SA-PPO's KL attack in JAX: :class:`lrpg.disturbances.KLAttack` (one restart) as a pure function.

Maximise ``KL(pi(. | x) || pi(. | x~))`` over the ball ``||x~ - x|| <= eps`` (L2 or Linf), as
``KLAttack._ascend`` does: start uniformly in the ball (L2: a Gaussian direction, radius
``eps * U^(1/d)``), take ``steps`` steps of ``step_size`` (default ``2.5 * eps / steps``) along
the normalised gradient (L2) or its sign (Linf), projecting back onto the ball; with
``method="sgld"`` the gradient is first scaled to unit RMS per sample and Gaussian noise of std
``noise / (i + 2)`` is added at step ``i``. The best iterate per sample is returned, held fixed
(no gradient), for :func:`lrpg.jax.losses.loss`'s ``sa_kappa`` term.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from lrpg.jax.networks import ActorCritic, Params, categorical


def _flat_norm(t: jnp.ndarray, norm: str) -> jnp.ndarray:
    flat = t.reshape(t.shape[0], -1)
    value = jnp.sqrt(jnp.sum(flat * flat, axis=1)) if norm == "l2" else jnp.abs(flat).max(axis=1)
    return value.reshape((-1,) + (1,) * (t.ndim - 1))


def project(delta: jnp.ndarray, eps: float, norm: str) -> jnp.ndarray:
    """Each sample of ``delta`` onto the ball of radius ``eps``."""
    if norm == "linf":
        return jnp.clip(delta, -eps, eps)
    return delta * jnp.minimum(eps / jnp.maximum(_flat_norm(delta, "l2"), 1e-30), 1.0)


def random_delta(key: jax.Array, shape: tuple[int, ...], eps: float, norm: str) -> jnp.ndarray:
    """A draw uniform in the ball, per sample (``KLAttack.random_delta``)."""
    if norm == "linf":
        return (2.0 * jax.random.uniform(key, shape) - 1.0) * eps
    key_dir, key_radius = jax.random.split(key)
    direction = jax.random.normal(key_dir, shape)
    direction = direction / jnp.maximum(_flat_norm(direction, "l2"), 1e-30)
    dim = 1
    for d in shape[1:]:
        dim *= d
    u = jax.random.uniform(key_radius, (shape[0],) + (1,) * (len(shape) - 1))
    return direction * eps * u ** (1.0 / dim)


def kl_attack(
    net: ActorCritic,
    params: Params,
    key: jax.Array,
    obs: jnp.ndarray,
    eps: float,
    norm: str = "l2",
    steps: int = 10,
    method: str = "sgld",
    step_size: float | None = None,
    noise: float = 0.1,
    delta0: jnp.ndarray | None = None,
) -> jnp.ndarray:
    """``x_adv`` (``KLAttack(eps, norm, steps, method, step_size, noise).perturb``).

    :param delta0: the starting offset (default: :func:`random_delta`), e.g. torch's own draw
        in an equivalence test.
    """
    if norm not in ("l2", "linf") or method not in ("sgld", "pgd"):
        raise ValueError(
            f"norm must be 'l2'/'linf' and method 'sgld'/'pgd', got {norm!r}, {method!r}"
        )
    step_size = 2.5 * eps / steps if step_size is None else step_size
    x = jax.lax.stop_gradient(jnp.asarray(obs, jnp.float32))
    ref_log, ref_probs = categorical(net.logits(params, x))
    ref_log, ref_probs = jax.lax.stop_gradient(ref_log), jax.lax.stop_gradient(ref_probs)
    shape = (-1,) + (1,) * (x.ndim - 1)

    def objective(view: jnp.ndarray) -> jnp.ndarray:
        log_q, _ = categorical(net.logits(params, view))
        return (ref_probs * (ref_log - log_q)).sum(axis=-1)

    def value_and_grad(view: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        value, vjp = jax.vjp(objective, view)
        return value, vjp(jnp.ones_like(value))[0]

    key_start, key_noise = jax.random.split(key)
    delta = random_delta(key_start, x.shape, eps, norm) if delta0 is None else delta0
    best_delta = delta
    best_value = jnp.full((x.shape[0],), -jnp.inf)

    def body(i, carry):  # noqa: ANN001, ANN202
        delta, best_delta, best_value = carry
        value, grad = value_and_grad(x + delta)
        improved = value > best_value
        best_value = jnp.where(improved, value, best_value)
        best_delta = jnp.where(improved.reshape(shape), delta, best_delta)
        if method == "sgld":
            rms = _flat_norm(grad, "l2") / (grad[0].size ** 0.5)
            grad = grad / jnp.maximum(rms, 1e-30)
            noise_i = jax.random.normal(jax.random.fold_in(key_noise, i), grad.shape)
            grad = grad + noise / (i + 2) * noise_i
        direction = (
            jnp.sign(grad) if norm == "linf" else grad / jnp.maximum(_flat_norm(grad, "l2"), 1e-30)
        )
        delta = project(delta + step_size * direction, eps, norm)
        return delta, best_delta, best_value

    delta, best_delta, best_value = jax.lax.fori_loop(
        0, steps, body, (delta, best_delta, best_value)
    )
    value = objective(x + delta)  # the last iterate is evaluated, not stepped from
    best_delta = jnp.where((value > best_value).reshape(shape), delta, best_delta)
    return jax.lax.stop_gradient(x + best_delta)
