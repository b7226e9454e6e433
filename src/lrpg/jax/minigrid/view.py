"""The agent's observation: MiniGrid's egocentric partial view, as lrpg's policies see it.

``MiniGridEnv.gen_obs`` slices the ``agent_view_size`` square in front of the agent (cells
outside the grid read as walls), rotates it so that the agent looks up from the middle of the
bottom row, masks what the agent cannot see (``Grid.process_vis``, unless
``see_through_walls``), empties the agent's own cell and encodes the rest as
``(type, colour, state)``, unseen cells as ``(0, 0, 0)``. lrpg's
:class:`~lrpg.envs.MiniGridSymbolicObs` then returns ``image.transpose(2, 0, 1)`` as float32: the
result here is that array, ``obs[channel, vx, vy]``.

View cell ``(vx, vy)`` lies at world position ``agent + f * (S - 1 - vy) + r * (vx - S // 2)``
with ``f`` the direction vector and ``r = (-f_y, f_x)`` (the inverse of
``MiniGridEnv.get_view_coords``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from lrpg.jax.minigrid.core import DIR_TO_VEC, EMPTY_CELL, WALL_CELL, State, see_behind


def view_cells(state: State, view_size: int = 7) -> jnp.ndarray:
    """The ``(S, S, 3)`` encodings of the view square, ``[vx, vy]``, before occlusion."""
    width, height = state.grid.shape[0], state.grid.shape[1]
    vx, vy = np.meshgrid(np.arange(view_size), np.arange(view_size), indexing="ij")
    forward = jnp.asarray(DIR_TO_VEC)[state.agent_dir]
    fx, fy = forward[0], forward[1]
    rx, ry = -fy, fx
    ahead, side = view_size - 1 - vy, vx - view_size // 2
    wx = state.agent_pos[0] + fx * ahead + rx * side
    wy = state.agent_pos[1] + fy * ahead + ry * side
    inside = (wx >= 0) & (wx < width) & (wy >= 0) & (wy < height)
    cells = state.grid[jnp.clip(wx, 0, width - 1), jnp.clip(wy, 0, height - 1)]
    return jnp.where(inside[..., None], cells, jnp.asarray(WALL_CELL, dtype=jnp.uint8))


def process_vis(transparent: jnp.ndarray) -> jnp.ndarray:
    """``Grid.process_vis`` with the agent at ``(S // 2, S - 1)``: the ``(S, S)`` visibility mask.

    ``transparent[i, j]`` is ``cell is None or cell.see_behind()``. MiniGrid sweeps the rows from
    the agent's row upwards. In each row a left-to-right pass (``mask[i+1] |= mask[i] & t[i]``,
    sequentially) then a right-to-left pass (``mask[i-1] |= mask[i] & t[i]``) spread visibility
    sideways, and every visible transparent cell met by either pass reveals the cells above it
    and above the neighbour it spreads to. A pass's sequential recurrence has a closed form: after
    the left pass cell ``i`` is visible iff some ``k <= i`` was, with ``t[k..i-1]`` all
    transparent (and mirrored for the right pass); that is computed here for all ``(k, i)`` at
    once, so only the loop over the rows (a ``lax.scan``) is sequential.
    """
    width, height = transparent.shape
    rows = transparent.T  # [j, i]
    opaque = jnp.concatenate(
        [jnp.zeros((height, 1), jnp.int32), jnp.cumsum(~rows, axis=1, dtype=jnp.int32)], axis=1
    )  # opaque[j, i] = opaque cells among row j's first i
    k = np.arange(width)[:, None]
    i = np.arange(width)[None, :]
    # reach_right[j, k, i]: the left-to-right pass carries k's visibility to i (k < i, t[k..i-1])
    reach_right = (k < i) & (opaque[:, None, :width] == opaque[:, :width, None])
    # reach_left[j, k, i]: the right-to-left pass carries k's visibility to i (k > i, t[i+1..k])
    reach_left = (k > i) & (opaque[:, 1:, None] == opaque[:, None, 1:])
    lower = np.arange(width) < width - 1  # cells the left-to-right pass spreads from
    upper = np.arange(width) >= 1  # and the right-to-left one

    def row(start, inputs):  # one row, from the marks the row below left in it
        t, right, left = inputs
        after_right = start | jnp.any(start[:, None] & right, axis=0)
        mask = after_right | jnp.any(after_right[:, None] & left, axis=0)
        spread_right = after_right & t & lower  # reveals above[i] and above[i + 1]
        spread_left = mask & t & upper  # reveals above[i] and above[i - 1]
        above = spread_right | spread_left
        above = above.at[1:].set(above[1:] | spread_right[:-1])
        above = above.at[:-1].set(above[:-1] | spread_left[1:])
        return above, mask

    start = jnp.zeros(width, dtype=bool).at[width // 2].set(True)
    _, masks = jax.lax.scan(row, start, (rows, reach_right, reach_left), reverse=True)
    return masks.T  # [i, j]


def observation(state: State, see_through_walls: bool, view_size: int = 7) -> jnp.ndarray:
    """The observation lrpg's policies get: ``(3, S, S)`` float32, ``[channel, vx, vy]``."""
    cells = view_cells(state, view_size)
    if see_through_walls:
        visible = jnp.ones(cells.shape[:2], dtype=bool)
    else:
        visible = process_vis(see_behind(cells))
    image = jnp.where(visible[..., None], cells, jnp.zeros((), dtype=jnp.uint8))
    # the agent's own cell: grid.set(agent_pos, None) after the visibility mask (nothing carried)
    image = image.at[view_size // 2, view_size - 1].set(jnp.asarray(EMPTY_CELL, dtype=jnp.uint8))
    return jnp.transpose(image, (2, 0, 1)).astype(jnp.float32)
