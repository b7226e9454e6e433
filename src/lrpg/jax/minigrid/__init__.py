"""MiniGrid-LavaGapS6-v0, MiniGrid-LavaCrossingS9N1-v0 and MiniGrid-Dynamic-Obstacles-6x6-v0 in
JAX, with ``minigrid`` 3.x's semantics (see :mod:`lrpg.jax.minigrid.env` for what that means and
``docs/jax.md`` for what is exact).

>>> import jax
>>> from lrpg.jax.minigrid import make
>>> env = make("MiniGrid-LavaGapS6-v0")
>>> keys = jax.random.split(jax.random.key(0), 64)
>>> states, obs = jax.jit(jax.vmap(env.reset))(keys)
>>> obs.shape
(64, 3, 7, 7)
"""

from lrpg.jax.minigrid.core import State
from lrpg.jax.minigrid.env import ENV_IDS, MiniGridJax, from_minigrid, make

__all__ = ["ENV_IDS", "MiniGridJax", "State", "from_minigrid", "make"]
