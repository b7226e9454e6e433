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
    the agent's row upwards. In each row a left-to-right pass (``mask[i+1] |= mask[i] & t[i]``
    for ``i = 0..S-2``, sequentially) then a right-to-left pass (``mask[i-1] |= mask[i] & t[i]``
    for ``i = S-1..1``) spread visibility sideways, and every cell a pass spreads from also
    reveals, in the row above, the cell above it and the one above where it spread to.

    Here each row is a bit mask (bit ``i``: column ``i``), and a pass's sequential recurrence is
    its closure: after the left-to-right pass, cell ``i`` is visible iff some ``k <= i`` was, with
    ``t[k..i-1]`` all transparent. That closure takes three shift-and-or steps (spans of 1, 2 and 4
    cells, enough for rows of up to 8), so a row is about twenty integer operations, and the rows are a ``lax.scan``.
    """
    width, height = transparent.shape
    if width > 8:
        raise ValueError(f"process_vis: view width {width} > 8 is not supported here")
    full = (1 << width) - 1
    weights = jnp.asarray(1 << np.arange(width), dtype=jnp.int32)
    rows = jnp.sum(transparent.astype(jnp.int32) * weights[:, None], axis=0)  # (height,) t
    # spans: right[s][k] = t[k..k+s-1] all transparent; left[s][k] = t[k-s+1..k]
    right2 = rows & (rows >> 1)
    right4 = right2 & (right2 >> 2)
    left2 = rows & (rows << 1)
    left4 = left2 & (left2 << 2)

    def row(start, inputs):  # one row, from the cells the row below revealed in it
        t, t2, t4, u2, u4 = inputs
        m = start
        m = m | ((m & t) << 1)
        m = m | ((m & t2) << 2)
        m = (m | ((m & t4) << 4)) & full
        spread_right = m & t & (full >> 1)  # cells 0..S-2 the left-to-right pass spreads from
        m = m | ((m & t) >> 1)
        m = m | ((m & u2) >> 2)
        m = m | ((m & u4) >> 4)
        spread_left = m & t & (full - 1)  # cells 1..S-1 the right-to-left pass spreads from
        above = spread_right | spread_left | (spread_right << 1) | (spread_left >> 1)
        return above & full, m

    # a scan, not a Python loop: unrolled, XLA fuses the rows into one expression that
    # recomputes shared terms (measured 1.7x slower under vmap)
    start = jnp.int32(1 << (width // 2))
    _, masks = jax.lax.scan(row, start, (rows, right2, right4, left2, left4), reverse=True)
    return ((masks[None, :] >> jnp.arange(width)[:, None]) & 1).astype(bool)  # [i, j]


def observation(state: State, see_through_walls: bool, view_size: int = 7) -> jnp.ndarray:
    """The observation lrpg's policies get: ``(3, S, S)`` float32, ``[channel, vx, vy]``."""
    cells = view_cells(state, view_size)
    if see_through_walls:
        visible = jnp.ones(cells.shape[:2], dtype=bool)
    else:
        visible = process_vis(see_behind(cells))
    image = jnp.where(visible[..., None], cells, jnp.zeros((), dtype=jnp.uint8))
    # the agent's own cell: grid.set(agent_pos, None) after the visibility mask (nothing carried);
    # a where on a constant mask, not .at[].set (a scatter under vmap)
    agent = np.zeros((view_size, view_size, 1), dtype=bool)
    agent[view_size // 2, view_size - 1] = True
    image = jnp.where(agent, jnp.asarray(EMPTY_CELL, dtype=jnp.uint8), image)
    return jnp.transpose(image, (2, 0, 1)).astype(jnp.float32)
