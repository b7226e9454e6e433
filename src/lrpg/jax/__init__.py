"""JAX accelerator for the MiniGrid experiments (optional extra: ``pip install lrpg[jax]``).

Nothing in the rest of lrpg imports this package: the SB3 library works without JAX.

:mod:`lrpg.jax.minigrid` holds pure-function re-implementations of the paper's three MiniGrid
environments, faithful to ``minigrid`` 3.x and tested in lockstep against it.
"""

from __future__ import annotations
