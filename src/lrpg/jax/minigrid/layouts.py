"""The three layouts (``_gen_grid``), drawn from the same distributions as MiniGrid's.

JAX cannot reproduce numpy's random stream, so each generator draws the same *distribution*:

- **LavaGap** (``envs/lavagap.py``): a lava column at ``x ~ U{2, .., W-3}`` over ``y = 1..H-2``
  with a gap at ``y ~ U{1, .., H-2}``; 8 equally likely layouts for S6.
- **LavaCrossing, one crossing** (``envs/crossing.py``): the rivers are the vertical columns
  ``x = 2, 4, .., W-3`` and the horizontal rows ``y = 2, 4, .., H-3``; MiniGrid shuffles them and
  keeps the first, so one river uniformly among them (6 for S9), with its one opening uniformly
  along it (``np_random.choice(range(1, W-1))``): 42 equally likely layouts for S9N1.
- **Dynamic-Obstacles** (``envs/dynamicobstacles.py``): ``place_obj`` puts each ball by rejection
  sampling over the whole grid, refusing occupied cells and the agent's, so the balls take
  ``n`` distinct cells uniformly among the free ones, in order (a uniformly random ordered
  sample; MiniGrid's 101-try limit fails with probability below 1e-15 here, ignored).

In all three the agent starts at ``(1, 1)`` facing right and the goal is at ``(W-2, H-2)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from lrpg.jax.minigrid.core import (
    BALL_CELL,
    EMPTY,
    GOAL_CELL,
    LAVA_CELL,
    State,
    walled_grid,
)


def _start(grid: jnp.ndarray, obstacles: jnp.ndarray) -> State:
    return State(
        grid=grid,
        agent_pos=jnp.array([1, 1], dtype=jnp.int32),
        agent_dir=jnp.int32(0),
        step_count=jnp.int32(0),
        obstacles=obstacles,
    )


def _base(width: int, height: int) -> np.ndarray:
    grid = walled_grid(width, height)
    grid[width - 2, height - 2] = GOAL_CELL
    return grid


def lava_gap(key: jax.Array, size: int) -> State:
    """``LavaGapEnv._gen_grid`` (square, ``size >= 5``)."""
    key_x, key_y = jax.random.split(key)
    gap_x = jax.random.randint(key_x, (), 2, size - 2)
    gap_y = jax.random.randint(key_y, (), 1, size - 1)
    xs = jnp.arange(size)[:, None]
    ys = jnp.arange(size)[None, :]
    lava = (xs == gap_x) & (ys >= 1) & (ys <= size - 2) & (ys != gap_y)
    grid = jnp.where(lava[..., None], jnp.asarray(LAVA_CELL, jnp.uint8), _base(size, size))
    return _start(grid, jnp.zeros((0, 2), dtype=jnp.int32))


def lava_crossing(key: jax.Array, size: int) -> State:
    """``CrossingEnv._gen_grid`` with ``num_crossings=1`` (odd ``size``)."""
    positions = np.arange(2, size - 2, 2)
    n_rivers = 2 * len(positions)  # vertical ones first, as MiniGrid lists them
    key_river, key_open = jax.random.split(key)
    river = jax.random.randint(key_river, (), 0, n_rivers)
    vertical = river < len(positions)
    at = jnp.asarray(positions)[river % len(positions)]
    opening = jax.random.randint(key_open, (), 1, size - 1)
    xs = jnp.arange(size)[:, None]
    ys = jnp.arange(size)[None, :]
    inner = (xs >= 1) & (xs <= size - 2) & (ys >= 1) & (ys <= size - 2)
    on_river = jnp.where(vertical, xs == at, ys == at) & inner
    is_opening = jnp.where(vertical, ys == opening, xs == opening)
    lava = on_river & ~is_opening
    grid = jnp.where(lava[..., None], jnp.asarray(LAVA_CELL, jnp.uint8), _base(size, size))
    return _start(grid, jnp.zeros((0, 2), dtype=jnp.int32))


def dynamic_obstacles(key: jax.Array, size: int, n_obstacles: int) -> State:
    """``DynamicObstaclesEnv._gen_grid`` with the agent at ``(1, 1)``, facing right."""
    base = _base(size, size)
    free = base[..., 0] == EMPTY
    free[1, 1] = False  # the agent's cell
    # the free cells are known here; a uniformly random ordering of them, the first n are the balls
    cells = jax.random.permutation(key, np.flatnonzero(free))[:n_obstacles]
    obstacles = jnp.stack([cells // size, cells % size], axis=-1).astype(jnp.int32)
    grid = (
        jnp.asarray(base)
        .at[obstacles[:, 0], obstacles[:, 1]]
        .set(jnp.asarray(BALL_CELL, jnp.uint8))
    )
    return _start(grid, obstacles)
