"""Layout and obstacle-move statistics of lrpg.jax.minigrid against the real minigrid package.

JAX cannot replay numpy's random stream, so the distributions are compared instead. The real
environments are reset with seeds 0..N-1 (and the JAX ones with N' keys); the two samples of a
categorical statistic are compared with Pearson's chi-squared test of homogeneity
(``scipy.stats.chi2_contingency``) and must not be rejected at the 0.1% level; each sample is also
tested against MiniGrid's exact distribution where it is known in closed form (uniform over the
layouts). All seeds are fixed, so the outcome is deterministic.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from scipy import stats

# "jax.numpy", not "jax": see test_minigrid_lockstep.py
pytest.importorskip("jax.numpy")
import jax  # noqa: E402

from lrpg.envs import make_env  # noqa: E402
from lrpg.jax.minigrid import core, from_minigrid, make  # noqa: E402

N_REAL = 1500
N_JAX = 20000
ALPHA = 1e-3


def _real_layouts(env_id: str, describe, n: int = N_REAL) -> list:
    env = make_env(env_id)
    out = []
    for seed in range(n):
        env.reset(seed=seed)
        out.append(describe(env.unwrapped.grid.encode()[..., 0], env.unwrapped))
    return out


def _jax_grids(env_id: str, n: int = N_JAX, seed: int = 0):
    jenv = make(env_id)
    states, _ = jax.jit(jax.vmap(jenv.reset))(jax.random.split(jax.random.key(seed), n))
    return jax.tree.map(np.asarray, states)


def _homogeneous(real: list, simulated: list, what: str) -> None:
    """Chi-squared test of homogeneity on the union of the categories seen."""
    real_counts, sim_counts = Counter(real), Counter(simulated)
    assert set(real_counts) <= set(sim_counts), f"{what}: real categories the JAX env never draws"
    categories = sorted(sim_counts, key=repr)
    table = np.array([[real_counts[c] for c in categories], [sim_counts[c] for c in categories]])
    p = stats.chi2_contingency(table).pvalue
    assert p > ALPHA, f"{what}: homogeneity rejected, p={p:.2g}, table={table.tolist()}"


def _uniform(sample: list, n_categories: int, what: str) -> None:
    counts = Counter(sample)
    assert len(counts) == n_categories, f"{what}: {len(counts)} categories, expected {n_categories}"
    p = stats.chisquare(list(counts.values())).pvalue
    assert p > ALPHA, f"{what}: uniformity rejected, p={p:.2g}, counts={dict(counts)}"


def _lava_cells(kinds: np.ndarray) -> tuple:
    return tuple(map(tuple, np.argwhere(kinds == core.LAVA)))


def test_lava_gap_gap_position():
    env_id = "MiniGrid-LavaGapS6-v0"

    def gap(kinds: np.ndarray, _base=None) -> tuple[int, int]:
        (column,) = {x for x, _ in _lava_cells(kinds)}
        (row,) = set(range(1, 5)) - {y for _, y in _lava_cells(kinds)}
        return int(column), int(row)

    real = _real_layouts(env_id, gap)
    simulated = [gap(k) for k in _jax_grids(env_id).grid[..., 0]]
    _uniform(real, 8, "real LavaGap gap")
    _uniform(simulated, 8, "JAX LavaGap gap")
    _homogeneous(real, simulated, "LavaGap gap position")


def test_lava_crossing_river_and_opening():
    env_id = "MiniGrid-LavaCrossingS9N1-v0"

    def river(kinds: np.ndarray, _base=None) -> tuple[str, int, int]:
        cells = _lava_cells(kinds)
        xs, ys = {x for x, _ in cells}, {y for _, y in cells}
        if len(xs) == 1:  # vertical river at x, opening at the missing y
            (x,) = xs
            (y,) = set(range(1, 8)) - ys
            return "vertical", int(x), int(y)
        (y,) = ys
        (x,) = set(range(1, 8)) - xs
        return "horizontal", int(y), int(x)

    real = _real_layouts(env_id, river)
    simulated = [river(k) for k in _jax_grids(env_id).grid[..., 0]]
    _uniform(real, 42, "real LavaCrossing layout")
    _uniform(simulated, 42, "JAX LavaCrossing layout")
    _homogeneous(real, simulated, "LavaCrossing (direction, position, opening)")
    _homogeneous([r[:2] for r in real], [s[:2] for s in simulated], "LavaCrossing river")


def test_dynamic_obstacles_positions():
    """Each ball's cell (in ``env.obstacles`` order) and the set of the three cells."""
    env_id = "MiniGrid-Dynamic-Obstacles-6x6-v0"

    def balls(_kinds, base) -> tuple:
        return tuple(tuple(int(v) for v in o.cur_pos) for o in base.obstacles)

    real = _real_layouts(env_id, balls)
    states = _jax_grids(env_id)
    simulated = [tuple(map(tuple, o.tolist())) for o in states.obstacles]
    for kinds, obstacles in zip(states.grid[..., 0][:500], states.obstacles[:500], strict=True):
        assert sorted(map(tuple, np.argwhere(kinds == core.BALL))) == sorted(map(tuple, obstacles))
    for k in range(3):
        _uniform([r[k] for r in real], 14, f"real ball {k}")
        _uniform([s[k] for s in simulated], 14, f"JAX ball {k}")
        _homogeneous([r[k] for r in real], [s[k] for s in simulated], f"ball {k}'s cell")

    # the unordered triple: 364 categories, pooled into the number of balls in the agent's
    # 3x3 neighbourhood and on the goal's row and column, coarse statistics of the joint law
    def coarse(triple):
        near = sum(max(abs(x - 1), abs(y - 1)) <= 1 for x, y in triple)
        by_goal = sum(x == 4 or y == 4 for x, y in triple)
        return near, by_goal

    _homogeneous([coarse(r) for r in real], [coarse(s) for s in simulated], "ball triple")


def _real_moves(seed: int, action: int, n: int) -> list:
    env = make_env("MiniGrid-Dynamic-Obstacles-6x6-v0")
    out = []
    for i in range(n):
        env.reset(seed=seed)
        env.unwrapped.np_random = np.random.default_rng(10_000 + i)
        env.step(action)
        out.append(tuple(tuple(int(v) for v in o.cur_pos) for o in env.unwrapped.obstacles))
    return out


@pytest.mark.parametrize("seed", [11, 15])
def test_dynamic_obstacles_moves(seed):
    """One step's ball moves from the same state: each ball's new cell, and the joint move
    (categories below 1% in the JAX sample pooled). Seed 11 starts with the three balls in a
    chain, so that one ball's move changes the next one's choices, and seed 15 with two balls
    beside the agent, whose cell they may not take."""
    env = make_env("MiniGrid-Dynamic-Obstacles-6x6-v0")
    env.reset(seed=seed)
    state = from_minigrid(env)
    jenv = make("MiniGrid-Dynamic-Obstacles-6x6-v0")
    keys = jax.random.split(jax.random.key(seed), N_JAX)
    step = jax.jit(jax.vmap(jenv.step, in_axes=(0, None, None)))
    obstacles = np.asarray(step(keys, state, 0)[0].obstacles)
    simulated = [tuple(map(tuple, o.tolist())) for o in obstacles]
    real = _real_moves(seed, 0, 1000)
    for k in range(3):
        _homogeneous([r[k] for r in real], [s[k] for s in simulated], f"seed {seed}, ball {k}")
    frequent = {c for c, m in Counter(simulated).items() if m >= 0.01 * N_JAX}
    _homogeneous(
        [r if r in frequent else "other" for r in real],
        [s if s in frequent else "other" for s in simulated],
        f"seed {seed}, joint move",
    )
