"""The one interface every observation disturbance implements.

A :class:`Perturbation` maps a batch of observations ``x`` to disturbed observations
``x~``. Random kernels (the paper's design kernels T~ and evaluation kernels T1, T2) ignore the
policy; attacks (T_adv) need it. The same object is used inside training losses (eq. 6-7,
SA-PPO's regulariser) and around a policy at evaluation.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch


class Perturbation(ABC):
    """Base class of noise kernels and attacks.

    Subclasses implement :meth:`perturb`. It must be batched over the first dimension, return
    a tensor on the same device with the same shape as ``obs``, and be deterministic given a
    ``torch.Generator``.
    """

    #: True when :meth:`perturb` needs the policy (attacks); False for random kernels.
    requires_policy: bool = False

    @abstractmethod
    def perturb(
        self,
        obs: torch.Tensor,
        policy: Any | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Return disturbed observations, same shape, dtype (floating) and device as ``obs``."""

    def __call__(
        self,
        obs: torch.Tensor,
        policy: Any | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        return self.perturb(obs, policy=policy, generator=generator)
