"""Replaying the recorded episode puts a fresh Box2D simulator exactly where the recorded one
stood: the next observations, rewards and ends are equal, bit for bit."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

from lrpg.experiments.replay import EpisodeReplay, replay_layer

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


@pytest.mark.parametrize(
    ("env_id", "seeded_episode"),
    [
        ("LunarLanderContinuous-v3", True),
        ("LunarLanderContinuous-v3", False),
        # BipedalWalker keeps one Box2D world for the environment's life: only its first episode
        # replays exactly (docs/experiments.md, "Checkpoints")
        ("BipedalWalker-v3", True),
    ],
    ids=["lunarlander-seeded", "lunarlander-auto-reset", "bipedalwalker-first-episode"],
)
def test_a_replayed_copy_continues_like_the_original(env_id, seeded_episode):
    rng = np.random.default_rng(0)
    original = EpisodeReplay(gym.make(env_id))
    original.reset(seed=3)
    space = original.action_space
    if not seeded_episode:  # end the seeded episode; the next one starts from the generator
        while True:
            *_, terminated, truncated, _ = original.step(rng.uniform(space.low, space.high))
            if terminated or truncated:
                break
        original.reset()
        assert original.episode_reset["seed"] is None and original.episode_reset["rng"]
    for _ in range(40):
        original.step(rng.uniform(space.low, space.high).astype(space.dtype))

    fresh = EpisodeReplay(gym.make(env_id))
    fresh.episode_reset = copy.deepcopy(original.episode_reset)
    fresh.episode_actions = copy.deepcopy(original.episode_actions)
    fresh.replay()

    actions = rng.uniform(space.low, space.high, size=(200, *space.shape)).astype(space.dtype)
    expected, got = _run(original, actions), _run(fresh, actions)
    assert len(expected) == len(got)
    for (o1, *rest1), (o2, *rest2) in zip(expected, got, strict=True):
        assert np.array_equal(o1, o2) and rest1 == rest2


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
