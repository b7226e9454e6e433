"""The grid as a pytree: MiniGrid's constants, the environment state, grid construction.

The grid is stored exactly as ``minigrid.core.grid.Grid.encode()`` returns it: a
``(width, height, 3)`` uint8 array of ``(OBJECT_IDX, COLOR_IDX, STATE)`` per cell, indexed
``[x, y]``, an empty cell being ``(1, 0, 0)``. A real environment's grid can therefore be imported
as it is (:func:`lrpg.jax.minigrid.from_minigrid`), and the observation is a gather from it.

The constants below are copied from ``minigrid/core/constants.py`` and ``world_object.py``
(minigrid 3.3); ``tests/jax/test_minigrid_lockstep.py`` checks them against the installed package.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

# OBJECT_TO_IDX
UNSEEN, EMPTY, WALL, FLOOR, DOOR, KEY, BALL, BOX, GOAL, LAVA, AGENT = range(11)
# COLOR_TO_IDX
RED, GREEN, BLUE, PURPLE, YELLOW, GREY = range(6)

#: the (type, colour, state) encoding of each object the three environments use (their default
#: colours: ``Wall()`` grey, ``Goal()`` green, ``Lava()`` red, ``Ball()`` blue)
EMPTY_CELL = (EMPTY, 0, 0)
WALL_CELL = (WALL, GREY, 0)
GOAL_CELL = (GOAL, GREEN, 0)
LAVA_CELL = (LAVA, RED, 0)
BALL_CELL = (BALL, BLUE, 0)

#: DIR_TO_VEC: 0 right (+x), 1 down (+y), 2 left (-x), 3 up (-y)
DIR_TO_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int32)

#: MiniGrid's Actions enum
LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(7)


class State(NamedTuple):
    """One environment's state (a pytree; add a leading axis for a batch).

    :param grid: ``(width, height, 3)`` uint8, ``Grid.encode()`` of the world (the agent is not in
        it, as in MiniGrid).
    :param agent_pos: ``(2,)`` int32, ``(x, y)``.
    :param agent_dir: int32 scalar in 0..3 (:data:`DIR_TO_VEC`).
    :param step_count: int32 scalar, MiniGrid's ``step_count``.
    :param obstacles: ``(n_obstacles, 2)`` int32, the moving obstacles' ``cur_pos`` in
        ``env.obstacles`` order (Dynamic-Obstacles moves them in this order); ``(0, 2)`` otherwise.
    """

    grid: jnp.ndarray
    agent_pos: jnp.ndarray
    agent_dir: jnp.ndarray
    step_count: jnp.ndarray
    obstacles: jnp.ndarray


def walled_grid(width: int, height: int) -> np.ndarray:
    """``Grid(width, height)`` after ``wall_rect(0, 0, width, height)``, encoded (numpy)."""
    grid = np.empty((width, height, 3), dtype=np.uint8)
    grid[:] = EMPTY_CELL
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = WALL_CELL
    return grid


def set_cell(grid: jnp.ndarray, pos: jnp.ndarray, cell: tuple[int, int, int]) -> jnp.ndarray:
    """``grid.set(x, y, obj)`` for a traced position ``pos = (x, y)``."""
    return grid.at[pos[0], pos[1]].set(jnp.asarray(cell, dtype=jnp.uint8))


def can_overlap(cell: jnp.ndarray) -> jnp.ndarray:
    """``cell is None or cell.can_overlap()`` (goal, lava, floor, open door), on an encoding."""
    kind = cell[..., 0]
    open_door = (kind == DOOR) & (cell[..., 2] == 0)
    return (kind == EMPTY) | (kind == GOAL) | (kind == LAVA) | (kind == FLOOR) | open_door


def see_behind(cell: jnp.ndarray) -> jnp.ndarray:
    """``cell is None or cell.see_behind()`` (everything but walls and closed doors)."""
    kind = cell[..., 0]
    closed_door = (kind == DOOR) & (cell[..., 2] != 0)
    return (kind != WALL) & ~closed_door
