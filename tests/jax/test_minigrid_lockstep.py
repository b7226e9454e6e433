"""Lockstep equivalence of lrpg.jax.minigrid with the real minigrid package.

Each episode starts from the real environment's ``reset(seed)``; its layout is imported into the
JAX environment (``from_minigrid``), then both take the same actions. Observations (as lrpg's
policies see them, ``lrpg.envs.make_env``), the whole grid, the agent, rewards and both end flags
are compared at every step. Dynamic-Obstacles' balls move at random in both: the balls' new
positions are read from the real environment after its step and handed to the JAX step
(``step_with_obstacle_moves``; the static layouts use the plain ``step``), which also checks that each was a move its own sampler could
have drawn (an eligible cell at the ball's turn). The sampler's distribution is tested apart, in
test_minigrid_layouts.py.

The actions mix uniform random ones with a shortest-path policy towards the goal (lava, walls
and balls avoided), so that episodes end in every way: lava, goal, collision and time limit.
"""

from __future__ import annotations

from collections import Counter, deque

import numpy as np
import pytest

# "jax.numpy", not "jax": with tests/ on sys.path, a missing jax would import as the namespace
# package tests/jax/ and importorskip("jax") would not skip
pytest.importorskip("jax.numpy")
import jax  # noqa: E402

from lrpg.envs import make_env  # noqa: E402
from lrpg.jax.minigrid import ENV_IDS, core, from_minigrid, make  # noqa: E402

STEPS = {
    "MiniGrid-LavaGapS6-v0": 4000,
    "MiniGrid-LavaCrossingS9N1-v0": 4000,
    "MiniGrid-Dynamic-Obstacles-6x6-v0": 4000,
}


def test_constants_are_minigrids():
    from minigrid.core import constants, world_object

    assert constants.OBJECT_TO_IDX == {
        name: getattr(core, name.upper()) for name in constants.OBJECT_TO_IDX
    }
    assert constants.COLOR_TO_IDX == {
        name: getattr(core, name.upper()) for name in constants.COLOR_TO_IDX
    }
    assert np.array_equal(np.array(constants.DIR_TO_VEC), core.DIR_TO_VEC)
    assert world_object.Wall().encode() == core.WALL_CELL
    assert world_object.Goal().encode() == core.GOAL_CELL
    assert world_object.Lava().encode() == core.LAVA_CELL
    assert world_object.Ball().encode() == core.BALL_CELL


def _shortest_path_action(base) -> int | None:
    """The first action of a shortest (x, y, dir) path to the goal, or None when there is none."""
    grid = base.grid.encode()[..., 0]
    start = (int(base.agent_pos[0]), int(base.agent_pos[1]), int(base.agent_dir))
    blocked = {core.WALL, core.LAVA, core.BALL}
    first: dict[tuple[int, int, int], int | None] = {start: None}
    queue = deque([start])
    while queue:
        x, y, d = queue.popleft()
        if grid[x, y] == core.GOAL:
            return first[(x, y, d)]
        dx, dy = core.DIR_TO_VEC[d]
        for action, nxt in (
            (0, (x, y, (d - 1) % 4)),
            (1, (x, y, (d + 1) % 4)),
            (2, (x + dx, y + dy, d)),
        ):
            if grid[nxt[0], nxt[1]] in blocked or nxt in first:
                continue
            first[nxt] = action if first[(x, y, d)] is None else first[(x, y, d)]
            queue.append(nxt)
    return None


class _Policy:
    """Per episode, one of: uniform random; shortest path with 20% random actions; turning only
    (reaches the time limit)."""

    def __init__(self, rng: np.random.Generator, n_actions: int) -> None:
        self.rng, self.n_actions, self.mode = rng, n_actions, "random"

    def new_episode(self) -> None:
        self.mode = self.rng.choice(
            ["random", "greedy", "greedy", "turn"], p=[0.45, 0.25, 0.25, 0.05]
        )

    def __call__(self, base) -> int:
        if self.mode == "turn":
            return int(self.rng.choice([0, 1]))
        if self.mode == "greedy" and self.rng.random() < 0.8:
            action = _shortest_path_action(base)
            if action is not None:
                return action
        return int(self.rng.integers(self.n_actions))


def _assert_same(env, state, obs, jobs, where):
    base = env.unwrapped
    np.testing.assert_array_equal(np.asarray(jobs), obs, err_msg=f"observation, {where}")
    np.testing.assert_array_equal(
        np.asarray(state.grid), base.grid.encode(), err_msg=f"grid, {where}"
    )
    assert tuple(int(v) for v in state.agent_pos) == tuple(int(v) for v in base.agent_pos), where
    assert int(state.agent_dir) == base.agent_dir, where
    assert int(state.step_count) == base.step_count, where


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_lockstep(env_id):
    _lockstep(env_id, STEPS[env_id])


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_lockstep_long(env_id):
    _lockstep(env_id, 50_000, seed_offset=100_000)


def _lockstep(env_id: str, n_steps: int, seed_offset: int = 0) -> None:
    env = make_env(env_id)
    jenv = make(env_id)
    dynamic = jenv.layout == "dynamic_obstacles"
    if dynamic:
        step = jax.jit(jenv.step_with_obstacle_moves)
    else:  # the public step (its key only moves obstacles); "valid" is then trivially True
        jstep = jax.jit(jenv.step)

        def step(state, action, targets):
            return *jstep(jax.random.key(0), state, action), True

    observe = jax.jit(jenv.observation)
    rng = np.random.default_rng(12345 + seed_offset)
    policy = _Policy(rng, env.action_space.n)
    ends: Counter[str] = Counter()
    seed = seed_offset + 1000 * ENV_IDS.index(env_id)
    obs, _ = env.reset(seed=seed)
    state = from_minigrid(env)
    _assert_same(env, state, obs, observe(state), f"reset(seed={seed})")
    policy.new_episode()
    for _ in range(n_steps):
        base = env.unwrapped
        action = policy(base)
        obs, reward, terminated, truncated, _ = env.step(action)
        targets = np.array([o.cur_pos for o in base.obstacles] if dynamic else np.zeros((0, 2)))
        state, jobs, jreward, jterm, jtrunc, valid = step(state, action, targets.astype(np.int32))
        where = f"seed {seed}, step {base.step_count}, action {action}"
        _assert_same(env, state, obs, jobs, where)
        assert bool(valid), f"a ball's move was not one the JAX sampler allows, {where}"
        np.testing.assert_allclose(float(jreward), reward, rtol=0, atol=1e-6, err_msg=where)
        assert (bool(jterm), bool(jtrunc)) == (terminated, truncated), where
        if terminated or truncated:
            ends[
                "truncated"
                if truncated
                else "goal"
                if reward > 0
                else "collision"
                if reward < 0
                else "lava"
            ] += 1
            seed += 1
            obs, _ = env.reset(seed=seed)
            state = from_minigrid(env)
            _assert_same(env, state, obs, observe(state), f"reset(seed={seed})")
            policy.new_episode()
    expected = {"truncated", "goal"} | ({"collision"} if dynamic else {"lava"})
    print(env_id, dict(ends))
    assert expected <= set(ends), f"every kind of end should occur: {dict(ends)}"


@pytest.mark.parametrize("see_through_walls", [False, True])
def test_observation_on_random_grids(see_through_walls):
    """The view and MiniGrid's occlusion (process_vis) on random grids with interior walls, which
    the three layouts never have: gen_obs's image against the JAX observation."""
    env = make_env("MiniGrid-LavaCrossingS9N1-v0")
    env.reset(seed=0)
    base = env.unwrapped
    base.see_through_walls = see_through_walls
    jenv = make("MiniGrid-LavaCrossingS9N1-v0")
    import dataclasses

    jenv = dataclasses.replace(jenv, see_through_walls=see_through_walls)
    observe = jax.jit(jenv.observation)
    rng = np.random.default_rng(7)
    from minigrid.core.world_object import Ball, Goal, Lava, Wall

    kinds = [None, Wall, Lava, Goal, Ball]
    for _ in range(300):
        p_wall = rng.uniform(0.05, 0.6)
        for x in range(base.width):
            for y in range(base.height):
                k = rng.choice(5, p=[1 - p_wall - 0.15, p_wall, 0.05, 0.05, 0.05])
                base.grid.set(x, y, kinds[k]() if kinds[k] else None)
        base.agent_pos = (int(rng.integers(base.width)), int(rng.integers(base.height)))
        base.agent_dir = int(rng.integers(4))
        expected = np.transpose(base.gen_obs()["image"], (2, 0, 1)).astype(np.float32)
        np.testing.assert_array_equal(np.asarray(observe(from_minigrid(env))), expected)


def test_doctests():
    import doctest

    import lrpg.jax.minigrid as package
    from lrpg.jax.minigrid import env

    for module in (package, env):
        assert doctest.testmod(module, raise_on_error=True).attempted > 0
