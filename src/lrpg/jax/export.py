"""JAX agents to SB3 models and back: one evaluator for both trainers.

A JAX agent is evaluated as an SB3 model: :func:`to_sb3` writes its parameters (and its
PB-LRL state) into an SB3 model built with the same configuration (e.g. by
:func:`lrpg.experiments.train.build_model`), which is then saved as the usual ``.zip`` that
``PPO.load`` / ``A2C.load`` (or ``LRPPO.load`` / ``LRA2C.load``) read. :func:`from_sb3` goes the
other way (an SB3 policy's weights as the JAX agent's initial parameters).

>>> import jax
>>> from stable_baselines3 import PPO
>>> from lrpg.envs import make_vec_env
>>> from lrpg.nets import minigrid_policy_kwargs
>>> model = PPO("MlpPolicy", make_vec_env("MiniGrid-LavaGapS6-v0"), device="cpu",
...             policy_kwargs=minigrid_policy_kwargs())
>>> net, params = from_sb3(model)
>>> model = to_sb3(net, params, model)  # model.save("agent.zip") then writes the .zip
"""

from __future__ import annotations

import os
from typing import Any

from lrpg.jax import lexicographic as jlex
from lrpg.jax.networks import ActorCritic, Params


def network_of(model: Any) -> ActorCritic:
    """The :class:`ActorCritic` of an SB3 model's policy; raises unless it is Table 2's.

    The policy must have a :class:`lrpg.nets.MiniGridCNN` features extractor shared by actor and
    critic, ``net_arch=[]`` and a ``Discrete`` action space (a Q head if it has ``q_net``).
    """
    from gymnasium import spaces

    from lrpg.nets import MiniGridCNN

    policy = model.policy
    extractor = getattr(policy, "features_extractor", None)
    if not isinstance(extractor, MiniGridCNN):
        raise ValueError(
            "the JAX agents are Table 2's network: the policy needs a MiniGridCNN features "
            f"extractor (lrpg.nets.minigrid_policy_kwargs()), got {type(extractor).__name__}"
        )
    if not policy.share_features_extractor:
        raise ValueError("the JAX agents need share_features_extractor=True (SB3's default)")
    if any(True for _ in policy.mlp_extractor.parameters()):
        raise ValueError("the JAX agents need net_arch=[] (linear actor and critic heads)")
    if not isinstance(model.action_space, spaces.Discrete):
        raise ValueError(f"the JAX agents need a Discrete action space, got {model.action_space}")
    return ActorCritic(
        obs_shape=tuple(int(d) for d in model.observation_space.shape),
        n_actions=int(model.action_space.n),
        features_dim=int(extractor.features_dim),
        q_head=hasattr(policy, "q_net"),
    )


def from_sb3(model: Any) -> tuple[ActorCritic, Params]:
    """``(network, parameters)`` of an SB3 model's policy, in the JAX layout."""
    net = network_of(model)
    return net, net.from_torch(model.policy.state_dict())


def to_sb3(
    net: ActorCritic,
    params: Params,
    model: Any,
    path: str | os.PathLike[str] | None = None,
    lexicographic: jlex.LexState | None = None,
) -> Any:
    """Write ``params`` into ``model``'s policy (and ``lexicographic`` into its PB-LRL state).

    :param net: the JAX network; it must match ``model``'s policy (:func:`network_of`).
    :param params: its parameters (one agent: no leading seed axis).
    :param model: an SB3 model built with the agent's configuration; changed in place.
    :param path: when given, ``model.save(path)`` (the ``.zip`` SB3's ``load`` reads).
    :param lexicographic: the agent's :class:`~lrpg.jax.lexicographic.LexState`, for LRPG models.
    :return: ``model``.
    """
    expected = network_of(model)
    if expected != net:
        raise ValueError(f"the JAX network {net} does not match the SB3 policy's {expected}")
    policy = model.policy
    policy.load_state_dict(net.to_torch(params, policy.state_dict()))
    if lexicographic is not None:
        if not hasattr(model, "lexicographic_state"):
            raise ValueError(
                f"{type(model).__name__} has no lexicographic state; pass lexicographic=None"
            )
        model.lexicographic_state.load_state_dict(
            jlex.to_state_dict(model.lexicographic, lexicographic)
        )
    if path is not None:
        model.save(path)
    return model
