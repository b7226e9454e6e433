"""SB3's optimiser steps in JAX: torch's ``clip_grad_norm_``, Adam and RMSprop, via optax.

* :func:`clip_grad_norm` is ``torch.nn.utils.clip_grad_norm_``: the global L2 norm over all
  gradients, scaled by ``min(1, max_norm / (norm + 1e-6))`` (optax's ``clip_by_global_norm``
  has no ``1e-6`` and scales only above the threshold, so it is not used).
* :func:`adam` is ``torch.optim.Adam`` (betas 0.9, 0.999): ``optax.adam`` puts ``eps`` where torch
  does, outside the square root of the bias-corrected second moment.
* :func:`rmsprop` is ``torch.optim.RMSprop`` with SB3's A2C settings (``alpha=0.99``,
  ``eps=1e-5``, no momentum, not centred): torch adds ``eps`` *outside* the square root,
  ``g / (sqrt(v) + eps)``, optax by default inside, ``g / sqrt(v + eps)``; hence
  ``eps_in_sqrt=False``. Both start from ``v = 0`` with no bias correction.

The learning rate is an injected hyperparameter (``opt_state.hyperparams["learning_rate"]``),
so that SB3's schedules can set it before each update as ``_update_learning_rate`` does.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax


def global_norm(grads: Any) -> jnp.ndarray:
    """The L2 norm of all leaves together (torch's norm of the per-tensor norms)."""
    leaves = jax.tree.leaves(grads)
    return jnp.sqrt(sum(jnp.sum(jnp.square(g)) for g in leaves))


def clip_grad_norm(grads: Any, max_norm: float) -> tuple[Any, jnp.ndarray]:
    """``torch.nn.utils.clip_grad_norm_(parameters, max_norm)``: ``(clipped grads, total norm)``."""
    total = global_norm(grads)
    coef = jnp.minimum(max_norm / (total + 1e-6), 1.0)
    return jax.tree.map(lambda g: g * coef, grads), total


def adam(learning_rate: float, eps: float = 1e-5) -> optax.GradientTransformation:
    """``torch.optim.Adam(lr, betas=(0.9, 0.999), eps)`` (SB3's default eps for PPO/A2C: 1e-5)."""
    return optax.inject_hyperparams(optax.adam)(
        learning_rate=learning_rate, b1=0.9, b2=0.999, eps=eps
    )


def rmsprop(
    learning_rate: float, alpha: float = 0.99, eps: float = 1e-5
) -> optax.GradientTransformation:
    """``torch.optim.RMSprop(lr, alpha, eps, weight_decay=0)``: SB3's A2C optimiser."""
    return optax.inject_hyperparams(optax.rmsprop)(
        learning_rate=learning_rate, decay=alpha, eps=eps, eps_in_sqrt=False
    )


def from_sb3(model: Any) -> optax.GradientTransformation:
    """The optimiser an SB3 model's policy uses (Adam or RMSprop, with its kwargs)."""
    import torch

    optimizer = model.policy.optimizer
    group = optimizer.param_groups[0]
    lr = float(model.lr_schedule(1.0))
    if isinstance(optimizer, torch.optim.Adam):
        if tuple(group["betas"]) != (0.9, 0.999) or group["weight_decay"] or group["amsgrad"]:
            raise ValueError(f"only Adam with betas (0.9, 0.999) is supported, got {group}")
        return adam(lr, eps=group["eps"])
    if isinstance(optimizer, torch.optim.RMSprop):
        if group["momentum"] or group["centered"] or group["weight_decay"]:
            raise ValueError(f"only RMSprop without momentum/centering is supported, got {group}")
        return rmsprop(lr, alpha=group["alpha"], eps=group["eps"])
    raise ValueError(f"optimizer must be Adam or RMSprop, got {type(optimizer).__name__}")


def set_learning_rate(opt_state: Any, learning_rate: Any) -> Any:
    """``opt_state`` with its injected learning rate replaced (SB3's ``_update_learning_rate``)."""
    opt_state.hyperparams["learning_rate"] = jnp.asarray(learning_rate, jnp.float32)
    return opt_state
