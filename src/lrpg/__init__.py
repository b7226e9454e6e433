"""lrpg: bounded robustness in reinforcement learning via lexicographic objectives.

The working implementation of Jarne Ornia et al., "Bounded Robustness in Reinforcement
Learning via Lexicographic Objectives" (L4DC 2024).

Layers (lower never imports higher):

* :mod:`lrpg.theory` -- the exact tabular DOMDP engine (numpy only).
* :mod:`lrpg.policy_adapter` -- what an SB3 policy computes at an observation (one adapter).
* :mod:`lrpg.disturbances` -- noise kernels and adversarial attacks.
* :mod:`lrpg.lexicographic`, :mod:`lrpg.objectives`, :mod:`lrpg.algorithms` -- LRPG on SB3.
* :mod:`lrpg.evaluation` -- roll-outs under a perturbation, regret estimates.
* :mod:`lrpg.experiments` -- configs, runner, report.

Heavy names (anything that needs torch) are imported lazily, so ``import lrpg`` and
``lrpg.theory`` stay fast and torch-free.
"""

# ruff: noqa: F401 -- the TYPE_CHECKING imports are the lazy names, listed in __all__ via _LAZY
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the real names, for type checkers and editors (resolved lazily at run time)
    from lrpg.algorithms import LRA2C, LRPPO, LRSAC, SAPPO
    from lrpg.disturbances import (
        CriticAttack,
        CustomNoise,
        GaussianNoise,
        KLAttack,
        MatrixKernel,
        NoisyObservation,
        Perturbation,
        RandomAttack,
        UniformNoise,
    )
    from lrpg.evaluation import evaluate, evaluate_protocol, robustness_regret_estimate
    from lrpg.lexicographic import LexicographicConfig, LexicographicState
    from lrpg.nets import MiniGridCNN
    from lrpg.objectives import KD, KT

__version__ = "0.1.0"

# public name -> module that defines it
_LAZY: dict[str, str] = {
    # disturbances
    "Perturbation": "lrpg.disturbances",
    "UniformNoise": "lrpg.disturbances",
    "GaussianNoise": "lrpg.disturbances",
    "CustomNoise": "lrpg.disturbances",
    "MatrixKernel": "lrpg.disturbances",
    "KLAttack": "lrpg.disturbances",
    "RandomAttack": "lrpg.disturbances",
    "CriticAttack": "lrpg.disturbances",
    "NoisyObservation": "lrpg.disturbances",
    # evaluation
    "evaluate": "lrpg.evaluation",
    "robustness_regret_estimate": "lrpg.evaluation",
    "evaluate_protocol": "lrpg.evaluation",
    # algorithms and objectives
    "LexicographicState": "lrpg.lexicographic",
    "LexicographicConfig": "lrpg.lexicographic",
    "KT": "lrpg.objectives",
    "KD": "lrpg.objectives",
    "LRA2C": "lrpg.algorithms",
    "LRPPO": "lrpg.algorithms",
    "LRSAC": "lrpg.algorithms",
    "SAPPO": "lrpg.algorithms",
    "MiniGridCNN": "lrpg.nets",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'lrpg' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
