"""Observation disturbances: noise kernels (T~, T1, T2), attacks (T_adv) and a wrapper.

All implement :class:`Perturbation` -- ``perturb(obs, policy=None, generator=None)``, batched,
on the tensor's device, deterministic given a ``torch.Generator`` -- so the same object is used
inside training losses and around a policy at evaluation.
"""

from lrpg.disturbances.attacks import CriticAttack, KLAttack, RandomAttack
from lrpg.disturbances.base import Perturbation
from lrpg.disturbances.noise import CustomNoise, GaussianNoise, MatrixKernel, UniformNoise
from lrpg.disturbances.presets import (
    PAPER_ADVERSARIAL_EPS,
    PAPER_GAUSSIAN_STD,
    PAPER_UNIFORM_BOUNDS,
    design_kernel,
    evaluation_protocol,
)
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
