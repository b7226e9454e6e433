"""LRPG on Stable-Baselines3: LR-A2C, LR-PPO, LR-SAC and the SA-PPO baseline.

Names are resolved lazily so that importing one algorithm does not import the others.
"""

# ruff: noqa: F401 -- the TYPE_CHECKING imports are the lazy names, listed in __all__ via _LAZY
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the real classes, for type checkers and editors (resolved lazily at run time)
    from lrpg.algorithms.a2c import LRA2C
    from lrpg.algorithms.ppo import LRPPO
    from lrpg.algorithms.sac import LRSAC
    from lrpg.algorithms.sappo import SAPPO

_LAZY: dict[str, str] = {
    "LRA2C": "lrpg.algorithms.a2c",
    "LRPPO": "lrpg.algorithms.ppo",
    "LRSAC": "lrpg.algorithms.sac",
    "SAPPO": "lrpg.algorithms.sappo",
}

__all__ = list(_LAZY)


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'lrpg.algorithms' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value
