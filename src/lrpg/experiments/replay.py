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

Exact where the simulator rebuilds its whole state at each reset: LunarLander creates a new
Box2D world per episode (tested bit for bit). BipedalWalker keeps one world for the
environment's life, and the world's internal bookkeeping (its broad-phase tree, the order of its
contacts) carries over from earlier episodes; only its first episode replays exactly, later ones
start alike and drift apart at float level, a valid continuation but not the uninterrupted run.
Replaying every episode since the environment was made would be exact there, at the cost of a
record that grows with the run.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class EpisodeReplay(gym.Wrapper):  # type: ignore[type-arg]
    """Records how the current episode of the wrapped environment was reset and the actions
    taken since, so that :meth:`replay` can rebuild it in a fresh copy.

    Transparent otherwise: observations, rewards, ends and every random draw are the wrapped
    environment's.
    """

    def __init__(self, env: gym.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        #: ``{"seed", "options", "rng"}`` of the last reset (None before the first): the seed it
        #: was given, or else the simulator's generator state just before it
        self.episode_reset: dict[str, Any] | None = None
        #: the actions since the last reset, in order (copies)
        self.episode_actions: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        rng = None if seed is not None else self.env.unwrapped.np_random.bit_generator.state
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


__all__ = ["EpisodeReplay", "replay_layer"]
