"""Table 2's actor-critic in JAX: :class:`lrpg.nets.MiniGridCNN` with SB3's linear heads.

The SB3 policy of the paper's MiniGrid agents (:func:`lrpg.nets.minigrid_policy_kwargs`) is
``features_extractor = MiniGridCNN`` (Conv 2x2 -> ReLU -> MaxPool 2x2 -> Conv 2x2 -> ReLU ->
Conv 2x2 -> ReLU -> Flatten, plus Linear -> ReLU when the flattened map is not
``features_dim`` wide), ``net_arch=[]`` (no hidden layers: ``mlp_extractor`` is the identity)
and two linear heads, ``action_net`` (logits) and ``value_net``; K_D's agents add ``q_net``
(:func:`lrpg.policy_adapter.add_q_head`) beside ``value_net``.

Here the parameters are a plain dict pytree and the forward pass a pure function. The 2x2
convolutions are patch matmuls (four shifted views concatenated along the channels, times a
``(4 * C_in, C_out)`` matrix), several times faster on the CPU than XLA's convolution for these
tiny maps. Activations are channels-last; the flatten follows torch's (N, C, H, W) order, so
that :func:`from_torch` / :func:`to_torch` convert an SB3 policy's ``state_dict`` exactly.

Initialisation follows SB3's ``ActorCriticPolicy`` with ``ortho_init=True``: orthogonal weights,
zero biases, gain ``sqrt(2)`` for the features extractor, 0.01 for ``action_net``, 1 for
``value_net``; the Q head keeps ``nn.Linear``'s default (uniform in ``+-1/sqrt(fan_in)``), as
:func:`~lrpg.policy_adapter.add_q_head` builds it after SB3's initialisation.

>>> import jax, jax.numpy as jnp
>>> net = ActorCritic(obs_shape=(3, 7, 7), n_actions=7)
>>> params = net.init(jax.random.key(0))
>>> logits, value = net.apply(params, jnp.zeros((5, 3, 7, 7)))
>>> logits.shape, value.shape
((5, 7), (5,))
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

Params = dict[str, Any]

#: the torch ``nn.Sequential`` indices of the three convolutions inside ``MiniGridCNN.cnn``
CONV_INDICES = (0, 3, 5)
CONV_CHANNELS = (16, 32, 64)
#: the prefixes under which SB3's state dict lists the (shared) features extractor
EXTRACTOR_PREFIXES = ("features_extractor", "pi_features_extractor", "vf_features_extractor")


def conv2x2(x: jnp.ndarray, kernel: jnp.ndarray, bias: jnp.ndarray) -> jnp.ndarray:
    """A 2x2 valid convolution with stride 1 as one matmul over patches.

    :param x: ``(N, H, W, C)``.
    :param kernel: ``(4 * C, C_out)``, rows ordered (dy, dx, c) as :func:`from_torch` lays out
        torch's ``(C_out, C, 2, 2)`` weight.
    :return: ``(N, H - 1, W - 1, C_out)``.
    """
    patches = jnp.concatenate([x[:, :-1, :-1], x[:, :-1, 1:], x[:, 1:, :-1], x[:, 1:, 1:]], axis=-1)
    return patches @ kernel + bias


def max_pool2x2(x: jnp.ndarray) -> jnp.ndarray:
    """``nn.MaxPool2d(2)`` on ``(N, H, W, C)``: stride 2, odd rows and columns dropped."""
    n, h, w, c = x.shape
    x = x[:, : h - h % 2, : w - w % 2]
    return x.reshape(n, h // 2, 2, w // 2, 2, c).max(axis=(2, 4))


def _dense(p: Mapping[str, jnp.ndarray], x: jnp.ndarray) -> jnp.ndarray:
    return x @ p["kernel"] + p["bias"]


def _conv_output_hw(height: int, width: int) -> tuple[int, int]:
    height, width = height - 1, width - 1  # conv
    height, width = height // 2, width // 2  # pool
    return height - 2, width - 2  # two more convs


@dataclasses.dataclass(frozen=True)
class ActorCritic:
    """The SB3 MiniGrid policy (``MiniGridCNN`` + ``net_arch=[]``) as pure functions.

    :param obs_shape: the channel-first observation shape ``(C, H, W)`` (``(3, 7, 7)``).
    :param n_actions: the size of the ``Discrete`` action space.
    :param features_dim: ``MiniGridCNN``'s ``features_dim`` (64).
    :param q_head: whether the policy has K_D's Q head.
    """

    obs_shape: tuple[int, int, int]
    n_actions: int
    features_dim: int = 64
    q_head: bool = False

    def __post_init__(self) -> None:
        if len(self.obs_shape) != 3 or min(self.obs_shape[1:]) < 5:
            raise ValueError(
                f"obs_shape must be channel-first (C, H, W) with H, W >= 5, got {self.obs_shape!r}"
            )
        if self.n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {self.n_actions!r}")

    @property
    def n_flatten(self) -> int:
        """Width of the flattened convolution output (64 for a 7x7 view)."""
        h, w = _conv_output_hw(*self.obs_shape[1:])
        return CONV_CHANNELS[-1] * h * w

    @property
    def has_linear(self) -> bool:
        """Whether ``MiniGridCNN`` adds its Linear + ReLU (flattened width != features_dim)."""
        return self.n_flatten != self.features_dim

    # ------------------------------------------------------------------ initialisation

    def init(self, key: jax.Array) -> Params:
        """Parameters drawn as SB3 draws them (orthogonal, gains sqrt(2) / 0.01 / 1)."""
        keys = iter(jax.random.split(key, 8))
        params: Params = {}
        channels = self.obs_shape[0]
        for i, out in enumerate(CONV_CHANNELS):
            params[f"conv{i}"] = _orthogonal_dense(next(keys), 4 * channels, out, math.sqrt(2))
            channels = out
        if self.has_linear:
            params["linear"] = _orthogonal_dense(
                next(keys), self.n_flatten, self.features_dim, math.sqrt(2)
            )
        params["action"] = _orthogonal_dense(next(keys), self.features_dim, self.n_actions, 0.01)
        params["value"] = _orthogonal_dense(next(keys), self.features_dim, 1, 1.0)
        if self.q_head:
            params["q"] = _torch_default_dense(next(keys), self.features_dim, self.n_actions)
        return params

    # ------------------------------------------------------------------ forward passes

    def features(self, params: Params, obs: jnp.ndarray) -> jnp.ndarray:
        """``MiniGridCNN`` on channel-first observations ``(N, C, H, W)``: ``(N, features_dim)``."""
        x = jnp.transpose(jnp.asarray(obs, jnp.float32), (0, 2, 3, 1))
        x = jax.nn.relu(conv2x2(x, params["conv0"]["kernel"], params["conv0"]["bias"]))
        x = max_pool2x2(x)
        x = jax.nn.relu(conv2x2(x, params["conv1"]["kernel"], params["conv1"]["bias"]))
        x = jax.nn.relu(conv2x2(x, params["conv2"]["kernel"], params["conv2"]["bias"]))
        x = jnp.transpose(x, (0, 3, 1, 2)).reshape(x.shape[0], -1)  # torch's flatten order
        if self.has_linear:
            x = jax.nn.relu(_dense(params["linear"], x))
        return x

    def heads(self, params: Params, features: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        """``(logits, values)`` from the features (the latent of both heads, ``net_arch=[]``)."""
        return _dense(params["action"], features), _dense(params["value"], features)[:, 0]

    def apply(self, params: Params, obs: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        """``(logits (N, A), values (N,))`` at ``obs``."""
        return self.heads(params, self.features(params, obs))

    def logits(self, params: Params, obs: jnp.ndarray) -> jnp.ndarray:
        """The actor's logits only (the value head is not evaluated)."""
        return _dense(params["action"], self.features(params, obs))

    def q_values(self, params: Params, features: jnp.ndarray) -> jnp.ndarray:
        """K_D's ``Q(x, .)`` from the features at ``x``: ``(N, n_actions)``."""
        return _dense(params["q"], features)

    # ------------------------------------------------------------------ SB3 <-> JAX

    def from_torch(self, state_dict: Mapping[str, Any]) -> Params:
        """JAX parameters from an SB3 policy's ``state_dict`` (torch tensors or arrays)."""

        def array(key: str) -> np.ndarray:
            if key not in state_dict:
                raise ValueError(
                    f"state_dict has no {key!r}; expected the state dict of an SB3 policy with "
                    f"MiniGridCNN and net_arch=[] (keys: {sorted(state_dict)[:6]}...)"
                )
            value = state_dict[key]
            if hasattr(value, "detach"):
                value = value.detach().cpu().numpy()
            return np.asarray(value, dtype=np.float32)

        params: Params = {}
        for i, index in enumerate(CONV_INDICES):
            w = array(f"features_extractor.cnn.{index}.weight")  # (out, in, 2, 2)
            params[f"conv{i}"] = {
                "kernel": jnp.asarray(w.transpose(2, 3, 1, 0).reshape(-1, w.shape[0])),
                "bias": jnp.asarray(array(f"features_extractor.cnn.{index}.bias")),
            }
        names = {"action": "action_net", "value": "value_net"}
        if self.has_linear:
            names["linear"] = "features_extractor.linear.0"
        if self.q_head:
            names["q"] = "q_net"
        for ours, theirs in names.items():
            params[ours] = {
                "kernel": jnp.asarray(array(f"{theirs}.weight").T),
                "bias": jnp.asarray(array(f"{theirs}.bias")),
            }
        return params

    def to_torch(self, params: Params, template: Mapping[str, Any]) -> dict[str, Any]:
        """An SB3 ``state_dict`` with ``params``' values, keyed and shaped as ``template``.

        ``template`` is the target policy's own ``state_dict()`` (its keys, shapes and dtypes);
        every key of it is filled, the shared extractor under each of its prefixes.
        """
        import torch

        arrays: dict[str, np.ndarray] = {}
        channels = self.obs_shape[0]
        for i, index in enumerate(CONV_INDICES):
            kernel = np.asarray(params[f"conv{i}"]["kernel"], dtype=np.float32)
            out = kernel.shape[1]
            weight = kernel.reshape(2, 2, channels, out).transpose(3, 2, 0, 1)
            arrays[f"cnn.{index}.weight"] = weight
            arrays[f"cnn.{index}.bias"] = np.asarray(params[f"conv{i}"]["bias"])
            channels = out
        if self.has_linear:
            arrays["linear.0.weight"] = np.asarray(params["linear"]["kernel"]).T
            arrays["linear.0.bias"] = np.asarray(params["linear"]["bias"])
        heads = {"action_net": "action", "value_net": "value"}
        if self.q_head:
            heads["q_net"] = "q"
        out_dict: dict[str, Any] = {}
        for key, like in template.items():
            prefix, _, rest = key.partition(".")
            if prefix in EXTRACTOR_PREFIXES and rest in arrays:
                value = arrays[rest]
            elif prefix in heads and rest in ("weight", "bias"):
                p = params[heads[prefix]]
                value = np.asarray(p["kernel"]).T if rest == "weight" else np.asarray(p["bias"])
            else:
                raise ValueError(
                    f"template key {key!r} has no counterpart in the JAX parameters; expected an "
                    "SB3 policy with MiniGridCNN, net_arch=[] and a shared features extractor"
                )
            if tuple(value.shape) != tuple(like.shape):
                raise ValueError(
                    f"{key}: JAX parameters give shape {tuple(value.shape)}, the policy has "
                    f"{tuple(like.shape)}"
                )
            out_dict[key] = torch.tensor(np.array(value, dtype=np.float32), dtype=like.dtype)
        return out_dict


def _orthogonal_dense(key: jax.Array, fan_in: int, fan_out: int, gain: float) -> Params:
    """``nn.init.orthogonal_(weight, gain)`` and a zero bias, stored as ``(fan_in, fan_out)``."""
    kernel = jax.nn.initializers.orthogonal(scale=gain)(key, (fan_in, fan_out), jnp.float32)
    return {"kernel": kernel, "bias": jnp.zeros((fan_out,), jnp.float32)}


def _torch_default_dense(key: jax.Array, fan_in: int, fan_out: int) -> Params:
    """``nn.Linear``'s default initialisation: weight and bias uniform in ``+-1/sqrt(fan_in)``."""
    bound = 1.0 / math.sqrt(fan_in)
    key_w, key_b = jax.random.split(key)
    return {
        "kernel": jax.random.uniform(key_w, (fan_in, fan_out), jnp.float32, -bound, bound),
        "bias": jax.random.uniform(key_b, (fan_out,), jnp.float32, -bound, bound),
    }


def categorical(logits: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(log_probs, probs)`` as torch's ``Categorical(logits=...)`` normalises them."""
    log_probs = logits - jax.nn.logsumexp(logits, axis=-1, keepdims=True)
    return log_probs, jax.nn.softmax(log_probs, axis=-1)


def entropy(log_probs: jnp.ndarray, probs: jnp.ndarray) -> jnp.ndarray:
    """Per-sample entropy of a categorical distribution (torch's ``Categorical.entropy``)."""
    return -(log_probs * probs).sum(axis=-1)
