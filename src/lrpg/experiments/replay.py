"""Rebuilding an environment's current episode by replaying it, for checkpoints.

A checkpoint stores each training environment as a plain-data snapshot of its wrappers and
simulator (:mod:`lrpg.experiments.checkpoint`). Some simulators hold state that is not plain
data: LunarLander's and BipedalWalker's Box2D worlds are C++ objects. Their state is instead
rebuilt the way it was made: gymnasium environments are deterministic given how an episode was
reset (the seed, or the environment's generator state) and the actions taken since, so
resetting a fresh copy the same way and stepping it through the same actions puts it exactly
where the checkpointed one was (bodies, contacts, terrain and the environment's generator
alike). :class:`EpisodeReplay` keeps that record as plain data; replaying costs at most one
episode of simulator steps per environment, once, at the resume.

Exact where no simulator state outlives an episode. LunarLander creates a new Box2D world per
episode (tested bit for bit). BipedalWalker keeps one world for the environment's life, and the
world's internal bookkeeping (its broad-phase tree, the order of its contacts) carries over from
earlier episodes, so a replay of its current episode alone would start alike and drift apart at
float level. For such simulators (:data:`PERSISTENT_SIMULATORS`) the wrapper runs every episode
in a new copy of the environment (``rebuild``), the generator carried over: the episode's
trajectory then depends only on how it was reset and the actions taken, in the uninterrupted run
and in the resumed one alike (tested bit for bit across episodes). A new copy costs about
1.3 ms per episode (``benchmarks/bench_episode_rebuild.py``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

#: entry points of simulators that keep state from one episode to the next, which a replay of
#: the current episode does not rebuild (BipedalWalker's one Box2D world); their episodes each
#: run in a new copy of the environment
PERSISTENT_SIMULATORS: frozenset[str] = frozenset(
    {"gymnasium.envs.box2d.bipedal_walker:BipedalWalker"}
)


def keeps_state_across_episodes(gym_id: str) -> bool:
    """Whether the registered environment ``gym_id``'s simulator carries state from one episode
    into the next (its entry point is in :data:`PERSISTENT_SIMULATORS`)."""
    return gym.spec(gym_id).entry_point in PERSISTENT_SIMULATORS


def replay_wrapper(env_id: str) -> Callable[[gym.Env], EpisodeReplay]:  # type: ignore[type-arg]
    """The :class:`EpisodeReplay` wrapper for copies of ``env_id`` (a gymnasium id or an lrpg
    alias, built by :func:`lrpg.envs.make_env`): with ``rebuild`` where the simulator keeps
    state across episodes (:func:`keeps_state_across_episodes`), plain otherwise."""
    from lrpg.envs import make_env, resolve_env_id

    gym_id, _ = resolve_env_id(env_id)
    rebuild = functools.partial(make_env, env_id) if keeps_state_across_episodes(gym_id) else None
    return functools.partial(EpisodeReplay, rebuild=rebuild)


class EpisodeReplay(gym.Wrapper):  # type: ignore[type-arg]
    """Records how the current episode of the wrapped environment was reset and the actions
    taken since, so that :meth:`replay` can rebuild it in a fresh copy.

    Transparent otherwise: observations, rewards, ends and every random draw are the wrapped
    environment's.

    :param rebuild: builds a new copy of the wrapped environment; when given, every episode
        after the first runs in a new copy (the generator carried over, the old copy closed), so
        that no simulator state outlives an episode and a replay of the current one is exact.
        For the simulators in :data:`PERSISTENT_SIMULATORS`.
    """

    def __init__(
        self,
        env: gym.Env,  # type: ignore[type-arg]
        rebuild: Callable[[], gym.Env] | None = None,  # type: ignore[type-arg]
    ) -> None:
        super().__init__(env)
        self.rebuild = rebuild
        #: ``{"seed", "options", "rng"}`` of the last reset (None before the first): the seed it
        #: was given, or else the simulator's generator state just before it
        self.episode_reset: dict[str, Any] | None = None
        #: the actions since the last reset, in order (copies)
        self.episode_actions: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        generator = self.env.unwrapped.np_random
        rng = None if seed is not None else generator.bit_generator.state
        if self.rebuild is not None and self.episode_reset is not None:
            self.env.close()
            self.env = self.rebuild()
            self.env.unwrapped.np_random = generator  # the same stream goes on
        self.episode_reset = {"seed": seed, "options": options, "rng": rng}
        self.episode_actions = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> Any:
        self.episode_actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def replay(self) -> None:
        """Bring the wrapped environment (a fresh copy built like the recorded one) to where the
        recorded episode stood: reset it the recorded way, then take the recorded actions."""
        if self.episode_reset is None:
            return  # never reset: the fresh copy is already where the recorded one was
        record = self.episode_reset
        if record["seed"] is None:
            state = record["rng"]
            bit_generator = getattr(np.random, state["bit_generator"])()
            bit_generator.state = state
            self.env.unwrapped.np_random = np.random.Generator(bit_generator)
        self.env.reset(seed=record["seed"], options=record["options"])
        for action in self.episode_actions:
            self.env.step(action)


def replay_layer(chain: list[Any]) -> int | None:
    """The index of the :class:`EpisodeReplay` in an environment's wrapper chain (outermost
    first), or None."""
    for index, layer in enumerate(chain):
        if isinstance(layer, EpisodeReplay):
            return index
    return None


__all__ = [
    "PERSISTENT_SIMULATORS",
    "EpisodeReplay",
    "keeps_state_across_episodes",
    "replay_layer",
    "replay_wrapper",
]
