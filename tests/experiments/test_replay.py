"""Replaying the recorded episode puts a fresh Box2D simulator exactly where the recorded one
stood: the next observations, rewards and ends are equal, bit for bit."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

from lrpg.envs import make_env
from lrpg.experiments.replay import (
    EpisodeReplay,
    keeps_state_across_episodes,
    replay_layer,
    replay_wrapper,
)

pytest.importorskip("Box2D")


def _run(env: gym.Env, actions: np.ndarray) -> list[tuple]:
    out = []
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        out.append((obs.copy(), reward, terminated, truncated))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append((obs.copy(), None, None, None))
    return out


def _replayed_copy(original: EpisodeReplay, fresh: EpisodeReplay) -> EpisodeReplay:
    """``fresh`` (a new copy) given ``original``'s record and replayed, as a resume does."""
    fresh.episode_reset = copy.deepcopy(original.episode_reset)
    fresh.episode_actions = copy.deepcopy(original.episode_actions)
    fresh.replay()
    return fresh


def _play_episodes(env: EpisodeReplay, rng: np.random.Generator, n: int) -> None:
    space = env.action_space
    for _ in range(n):
        while True:
            *_, terminated, truncated, _ = env.step(rng.uniform(space.low, space.high))
            if terminated or truncated:
                break
        env.reset()


@pytest.mark.parametrize(
    ("env_id", "episodes_before"),
    [
        ("LunarLanderContinuous-v3", 0),
        ("LunarLanderContinuous-v3", 1),
        ("BipedalWalker-v3", 0),
        # BipedalWalker keeps one Box2D world for the environment's life: exact after the first
        # episode only because each episode runs in a new copy (``rebuild``)
        ("BipedalWalker-v3", 3),
    ],
    ids=[
        "lunarlander-seeded",
        "lunarlander-auto-reset",
        "bipedalwalker-first-episode",
        "bipedalwalker-later-episode",
    ],
)
def test_a_replayed_copy_continues_like_the_original(env_id, episodes_before):
    """Replayed mid-episode, the copy goes on exactly like the original, through later episodes
    (auto-reset from the carried generator) too."""
    wrap = replay_wrapper(env_id)  # what the training environments get
    rng = np.random.default_rng(0)
    original = wrap(make_env(env_id))
    original.reset(seed=3)
    space = original.action_space
    _play_episodes(original, rng, episodes_before)
    if episodes_before:  # the episode started from the generator, not from a seed
        assert original.episode_reset["seed"] is None and original.episode_reset["rng"]
    for _ in range(40):
        original.step(rng.uniform(space.low, space.high).astype(space.dtype))

    fresh = _replayed_copy(original, wrap(make_env(env_id)))

    actions = rng.uniform(space.low, space.high, size=(4000, *space.shape)).astype(space.dtype)
    expected, got = _run(original, actions), _run(fresh, actions)
    assert sum(reward is None for _, reward, *_ in expected) >= 2  # later episodes are checked
    assert len(expected) == len(got)
    for (o1, *rest1), (o2, *rest2) in zip(expected, got, strict=True):
        assert np.array_equal(o1, o2) and rest1 == rest2


def test_bipedalwalker_needs_a_new_copy_per_episode():
    """Why ``rebuild`` exists: without it, BipedalWalker replayed after its first episode drifts."""
    assert keeps_state_across_episodes("BipedalWalker-v3")
    assert not keeps_state_across_episodes("LunarLander-v3")
    assert replay_wrapper("BipedalWalker-v3")(gym.make("BipedalWalker-v3")).rebuild is not None
    assert (
        replay_wrapper("LunarLanderContinuous")(make_env("LunarLanderContinuous")).rebuild is None
    )
    rng = np.random.default_rng(0)
    original = EpisodeReplay(gym.make("BipedalWalker-v3"))
    original.reset(seed=3)
    _play_episodes(original, rng, 3)
    space = original.action_space
    for _ in range(40):
        original.step(rng.uniform(space.low, space.high).astype(space.dtype))
    fresh = _replayed_copy(original, EpisodeReplay(gym.make("BipedalWalker-v3")))
    actions = rng.uniform(space.low, space.high, size=(300, *space.shape)).astype(space.dtype)
    expected, got = _run(original, actions), _run(fresh, actions)
    assert any(
        len(a[0]) != len(b[0]) or not np.array_equal(a[0], b[0])
        for a, b in zip(expected, got, strict=False)
    )


def test_without_replay_the_copies_differ():
    """The check above can fail: a fresh copy merely seeded alike is elsewhere."""
    original = EpisodeReplay(gym.make("LunarLanderContinuous-v3"))
    original.reset(seed=3)
    for _ in range(40):
        original.step(np.array([1.0, 0.5], dtype=np.float32))
    fresh = gym.make("LunarLanderContinuous-v3")
    fresh.reset(seed=3)
    action = np.array([0.0, 0.0], dtype=np.float32)
    assert not np.array_equal(original.step(action)[0], fresh.step(action)[0])


def test_the_replay_layer_is_found_in_a_wrapper_chain():
    env = gym.wrappers.RecordEpisodeStatistics(EpisodeReplay(gym.make("CartPole-v1")))
    chain = [env, env.env, env.env.env]
    assert replay_layer(chain) == 1
    assert replay_layer(chain[2:]) is None
