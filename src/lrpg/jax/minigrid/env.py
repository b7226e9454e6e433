"""The environments: pure ``reset``/``step`` functions of MiniGrid's semantics (minigrid 3.x).

``MiniGridEnv.step`` (``minigrid_env.py``), for the objects these layouts contain:

- ``step_count += 1``; ``left``/``right`` turn; ``forward`` moves onto an empty, goal or lava
  cell (walls and balls block); reaching the goal terminates with ``1 - 0.9 * step_count /
  max_steps``, stepping into lava terminates with 0; ``pickup``, ``drop``, ``toggle`` and
  ``done`` change nothing here (nothing to pick up, nothing carried, nothing that toggles);
  ``truncated = step_count >= max_steps`` (both flags can be true on the last step).
- Dynamic-Obstacles (``envs/dynamicobstacles.py``) has 3 actions (an action >= 3 becomes
  ``left``) and, before the agent acts: it notes whether the forward cell is anything but empty
  or goal (``not_clear``: a ball *or a wall*); then moves each ball in turn, by ``place_obj``
  over the 3x3 square around it (clipped at the grid's top-left corner), refusing occupied cells
  and the agent's, at most 101 tries, the ball staying put when all fail; then the agent acts
  (it may walk into a cell a ball just left); and if the action was ``forward`` and
  ``not_clear``, the reward is -1 and the episode terminates. The rejection sampler lands
  uniformly on one of the ``k`` eligible cells of the ``n`` in the square, or fails with
  probability ``(1 - k/n)**101``; :func:`_sample_move` draws that law (to within 1e-7 relative
  on the failure probability and 3e-9 on the choice, from 32-bit random integers).

Invalid actions (outside 0..6) raise in MiniGrid; here they change nothing but the step count.

Nothing is taken from navix or xminigrid: both re-implement MiniGrid's ideas with their own
observation encodings, layout generators and step orders (xminigrid has its own rules and
rulesets; navix's Dynamic-Obstacles and visibility differ in details), and this module had to be
exactly MiniGrid's, so it was written from MiniGrid's source and is tested against it
(``tests/jax/``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from lrpg.jax.minigrid import layouts
from lrpg.jax.minigrid.core import (
    DIR_TO_VEC,
    EMPTY,
    EMPTY_CELL,
    FORWARD,
    GOAL,
    LAVA,
    LEFT,
    RIGHT,
    State,
    can_overlap,
)
from lrpg.jax.minigrid.view import observation

#: the tries MiniGrid's ``place_obj(max_tries=100)`` makes before it gives up (``num_tries >
#: max_tries`` is checked before each try)
PLACE_OBJ_TRIES = 101

StepOutput = tuple[State, jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]


@dataclasses.dataclass(frozen=True)
class MiniGridJax:
    """One MiniGrid environment as pure functions (jit them; vmap them over a batch).

    :param env_id: the gymnasium id it mirrors.
    :param layout: ``"lava_gap"``, ``"lava_crossing"`` or ``"dynamic_obstacles"``.
    :param size: the grid's width and height.
    :param max_steps: MiniGrid's ``max_steps`` (``4 * size**2`` for all three).
    :param n_obstacles: balls (Dynamic-Obstacles only).
    :param see_through_walls: MiniGrid's flag (True for Dynamic-Obstacles: no occlusion).
    :param n_actions: the action space's size (3 for Dynamic-Obstacles, 7 otherwise).
    :param view_size: ``agent_view_size``.

    >>> import jax
    >>> env = make("MiniGrid-LavaGapS6-v0")
    >>> state, obs = jax.jit(env.reset)(jax.random.key(0))
    >>> obs.shape, obs.dtype.name
    ((3, 7, 7), 'float32')
    >>> state, obs, reward, terminated, truncated = jax.jit(env.step)(jax.random.key(1), state, 2)
    >>> int(state.step_count), bool(terminated)
    (1, False)
    """

    env_id: str
    layout: str
    size: int
    max_steps: int
    n_obstacles: int = 0
    see_through_walls: bool = False
    n_actions: int = 7
    view_size: int = 7

    @property
    def observation_shape(self) -> tuple[int, int, int]:
        return (3, self.view_size, self.view_size)

    def reset(self, key: jax.Array) -> tuple[State, jnp.ndarray]:
        """A new layout from MiniGrid's distribution, and its first observation."""
        if self.layout == "lava_gap":
            state = layouts.lava_gap(key, self.size)
        elif self.layout == "lava_crossing":
            state = layouts.lava_crossing(key, self.size)
        else:
            state = layouts.dynamic_obstacles(key, self.size, self.n_obstacles)
        return state, self.observation(state)

    def observation(self, state: State) -> jnp.ndarray:
        """``(3, S, S)`` float32, as :class:`lrpg.envs.MiniGridSymbolicObs` returns it."""
        return observation(state, self.see_through_walls, self.view_size)

    def step(self, key: jax.Array, state: State, action: jnp.ndarray | int) -> StepOutput:
        """``(state, obs, reward, terminated, truncated)`` after ``action``; ``key`` moves the
        obstacles (unused elsewhere)."""

        # all the step's random bits in one draw: (fail test, pick) per obstacle
        bits = jax.random.bits(key, (max(self.n_obstacles, 1), 2), dtype=jnp.uint32)

        def choose(k, old, candidates, eligible, n_inside):  # noqa: ANN001
            return _sample_move(bits[k], old, candidates, eligible, n_inside)

        state, obs, reward, terminated, truncated, _ = self._step(state, action, choose)
        return state, obs, reward, terminated, truncated

    def step_with_obstacle_moves(
        self, state: State, action: jnp.ndarray | int, targets: jnp.ndarray
    ) -> tuple[State, jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
        """:meth:`step` with the obstacles' moves given (``targets``: ``(n_obstacles, 2)``, where
        each ball ends up), for lockstep tests against a real environment. The last output is
        True when every target was a move the sampler could have drawn: an eligible cell of the
        ball's square at its turn, or its old cell (it stayed); an invalid target is ignored."""

        def choose(k, old, candidates, eligible, n_inside):  # noqa: ANN001
            target = jnp.asarray(targets, dtype=jnp.int32)[k]
            hit = eligible & jnp.all(candidates == target, axis=-1)
            stays = jnp.all(target == old)
            return jnp.where(jnp.any(hit), target, old), jnp.any(hit) | stays

        return self._step(state, action, choose)

    def step_auto_reset(
        self, key: jax.Array, state: State, action: jnp.ndarray | int
    ) -> tuple[State, jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
        """:meth:`step`, then a reset where the episode ended, as SB3's ``DummyVecEnv`` does:
        ``(state, obs, reward, terminated, truncated, final_obs)``; ``obs`` is the new episode's
        first observation where it ended, ``final_obs`` the step's own observation (SB3's
        ``info["terminal_observation"]``, needed to bootstrap truncated episodes)."""
        key_step, key_reset = jax.random.split(key)
        state, final_obs, reward, terminated, truncated = self.step(key_step, state, action)
        reset_state, reset_obs = self.reset(key_reset)
        done = terminated | truncated
        state = jax.tree.map(lambda new, old: jnp.where(done, new, old), reset_state, state)
        obs = jnp.where(done, reset_obs, final_obs)
        return state, obs, reward, terminated, truncated, final_obs

    def _step(self, state: State, action: jnp.ndarray | int, choose: Callable[..., Any]):
        action = jnp.asarray(action, dtype=jnp.int32)
        if self.n_actions < 7:  # Dynamic-Obstacles: "if action >= self.action_space.n: action = 0"
            action = jnp.where(action >= self.n_actions, 0, action)
        step_count = state.step_count + 1
        forward = state.agent_pos + jnp.asarray(DIR_TO_VEC)[state.agent_dir]
        valid = jnp.bool_(True)
        if self.layout == "dynamic_obstacles":
            front = state.grid[forward[0], forward[1]]
            not_clear = (front[0] != EMPTY) & (front[0] != GOAL)
            grid, obstacles, valid = _move_obstacles(state, choose)
            state = state._replace(grid=grid, obstacles=obstacles)
        cell = state.grid[forward[0], forward[1]]
        is_forward = action == FORWARD
        agent_pos = jnp.where(is_forward & can_overlap(cell), forward, state.agent_pos)
        agent_dir = jnp.where(
            action == LEFT,
            (state.agent_dir + 3) % 4,
            jnp.where(action == RIGHT, (state.agent_dir + 1) % 4, state.agent_dir),
        )
        reached = is_forward & (cell[0] == GOAL)
        terminated = reached | (is_forward & (cell[0] == LAVA))
        success = 1.0 - 0.9 * (step_count.astype(jnp.float32) / self.max_steps)
        reward = jnp.where(reached, success, 0.0).astype(jnp.float32)
        if self.layout == "dynamic_obstacles":
            collided = is_forward & not_clear
            reward = jnp.where(collided, jnp.float32(-1.0), reward)
            terminated = terminated | collided
        truncated = step_count >= self.max_steps
        state = state._replace(agent_pos=agent_pos, agent_dir=agent_dir, step_count=step_count)
        return state, self.observation(state), reward, terminated, truncated, valid


def _sample_move(bits: jnp.ndarray, old, candidates, eligible, n_inside):  # noqa: ANN001
    """``place_obj`` over the rectangle's ``n_inside`` cells: a uniformly chosen eligible cell of
    ``candidates`` (``(9, 2)``), or ``old`` (no move) with probability ``(1 - k/n)**101``.

    ``bits`` are two uniform uint32: the first fails the placement when below ``p_fail * 2**32``
    (p_fail in float32: relative error ~1e-7), the second picks the ``bits % k``-th eligible cell
    (a bias below ``k / 2**32`` < 3e-9)."""
    k = jnp.sum(eligible).astype(jnp.uint32)
    p_fail = (1.0 - k.astype(jnp.float32) / n_inside.astype(jnp.float32)) ** PLACE_OBJ_TRIES
    threshold = (jnp.minimum(p_fail, 0.5) * 4294967296.0).astype(jnp.uint32)  # k >= 1: p < 0.5
    fails = (bits[0] < threshold) | (k == 0)
    rank = bits[1] % jnp.maximum(k, 1)
    pick = jnp.argmax(eligible & (jnp.cumsum(eligible) == rank + 1))
    return jnp.where(fails, old, candidates[pick]), jnp.bool_(True)


def _move_obstacles(state: State, choose: Callable[..., Any]):
    """Dynamic-Obstacles' ball moves, in ``env.obstacles`` order (a ``lax.scan``: each move sees
    the grid the previous ones left); returns ``(grid, obstacles, valid)``.
    ``choose(k, old, candidates, eligible, n_inside) -> (new position, valid)``."""
    width, height = state.grid.shape[0], state.grid.shape[1]
    offsets = np.stack(np.meshgrid(range(3), range(3), indexing="ij"), -1).reshape(9, 2)
    xs, ys = np.meshgrid(np.arange(width), np.arange(height), indexing="ij")

    def move(carry, inputs):
        grid, valid = carry
        k, old = inputs
        top = jnp.maximum(old - 1, 0)  # place_obj clips the top-left corner, then the far side
        bottom = jnp.minimum(top + 3, jnp.array([width, height]))
        candidates = top + offsets
        inside = jnp.all(candidates < bottom, axis=-1)
        cx = jnp.clip(candidates[:, 0], 0, width - 1)
        cy = jnp.clip(candidates[:, 1], 0, height - 1)
        eligible = inside & (grid[cx, cy, 0] == EMPTY)
        eligible = eligible & ~jnp.all(candidates == state.agent_pos, axis=-1)
        new, ok = choose(k, old, candidates, eligible, jnp.sum(inside))
        # grid.set(new, ball); grid.set(old, None), by masks (a scatter is slow under vmap)
        ball = grid[old[0], old[1]]
        at_old = (xs == old[0]) & (ys == old[1])
        at_new = (xs == new[0]) & (ys == new[1])
        grid = jnp.where(at_old[..., None], jnp.asarray(EMPTY_CELL, jnp.uint8), grid)
        grid = jnp.where(at_new[..., None], ball, grid)
        return (grid, valid & ok), new.astype(jnp.int32)

    n = state.obstacles.shape[0]
    (grid, valid), obstacles = jax.lax.scan(
        move, (state.grid, jnp.bool_(True)), (jnp.arange(n), state.obstacles)
    )
    return grid, obstacles, valid


#: the environments lrpg uses, with MiniGrid's registered arguments
_REGISTRY: dict[str, dict[str, Any]] = {
    "MiniGrid-LavaGapS6-v0": {"layout": "lava_gap", "size": 6},
    "MiniGrid-LavaCrossingS9N1-v0": {"layout": "lava_crossing", "size": 9},
    "MiniGrid-Dynamic-Obstacles-6x6-v0": {
        "layout": "dynamic_obstacles",
        "size": 6,
        "n_obstacles": 3,
        "see_through_walls": True,
        "n_actions": 3,
    },
}
ENV_IDS: tuple[str, ...] = tuple(_REGISTRY)


def make(env_id: str) -> MiniGridJax:
    """The JAX twin of ``gym.make(env_id)`` wrapped by :func:`lrpg.envs.make_env`."""
    if env_id not in _REGISTRY:
        raise ValueError(f"env_id={env_id!r} has no JAX version; available: {', '.join(ENV_IDS)}")
    spec = _REGISTRY[env_id]
    return MiniGridJax(env_id=env_id, max_steps=4 * spec["size"] ** 2, **spec)


def from_minigrid(env: Any) -> State:
    """The state of a real ``minigrid`` environment (any wrapper around it), e.g. after
    ``env.reset(seed=...)``, so that both can be stepped in lockstep."""
    base = env.unwrapped
    if base.carrying is not None:
        raise ValueError(f"the agent carries {base.carrying!r}; the JAX state has no inventory")
    obstacles = [tuple(int(v) for v in o.cur_pos) for o in getattr(base, "obstacles", [])]
    return State(
        grid=jnp.asarray(base.grid.encode(), dtype=jnp.uint8),
        agent_pos=jnp.asarray([int(v) for v in base.agent_pos], dtype=jnp.int32),
        agent_dir=jnp.int32(base.agent_dir),
        step_count=jnp.int32(base.step_count),
        obstacles=jnp.asarray(np.array(obstacles, dtype=np.int32).reshape(-1, 2)),
    )
