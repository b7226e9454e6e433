"""Observation disturbances: noise kernels (T~, T1, T2), attacks (T_adv) and a wrapper.

All implement :class:`Perturbation` -- ``perturb(obs, policy=None, generator=None)``, batched,
on the tensor's device, deterministic given a ``torch.Generator`` -- so the same object is used
inside training losses and around a policy at evaluation.

The paper's kernel sizes and conditions live in :mod:`lrpg.experiments.paper`; the names
``design_kernel``, ``evaluation_protocol``, ``PAPER_UNIFORM_BOUNDS``, ``PAPER_GAUSSIAN_STD`` and
``PAPER_ADVERSARIAL_EPS`` are re-exported here for users (looked up there when first used; the
library itself never reads them from this package).
"""

from typing import Any

from lrpg.disturbances.attacks import CriticAttack, KLAttack, RandomAttack
from lrpg.disturbances.base import Perturbation
from lrpg.disturbances.noise import CustomNoise, GaussianNoise, MatrixKernel, UniformNoise
from lrpg.disturbances.wrappers import NoisyObservation
from lrpg.policy_adapter import action_distributions, policy_kl

__all__ = [
    "Perturbation",
    "UniformNoise",
    "GaussianNoise",
    "CustomNoise",
    "MatrixKernel",
    "KLAttack",
    "RandomAttack",
    "CriticAttack",
    "NoisyObservation",
    "action_distributions",
    "policy_kl",
    "PAPER_UNIFORM_BOUNDS",
    "PAPER_GAUSSIAN_STD",
    "PAPER_ADVERSARIAL_EPS",
    "design_kernel",
    "evaluation_protocol",
]

#: user-facing names whose facts live in lrpg.experiments.paper (resolved on first use)
_PAPER_NAMES = frozenset(
    {
        "PAPER_UNIFORM_BOUNDS",
        "PAPER_GAUSSIAN_STD",
        "PAPER_ADVERSARIAL_EPS",
        "design_kernel",
        "evaluation_protocol",
    }
)


def __getattr__(name: str) -> Any:
    if name not in _PAPER_NAMES:
        raise AttributeError(f"module 'lrpg.disturbances' has no attribute {name!r}")
    import lrpg.experiments.paper as paper

    value = getattr(paper, name)
    globals()[name] = value
    return value
