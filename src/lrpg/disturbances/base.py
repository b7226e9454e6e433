"""The one interface every observation disturbance implements.

A :class:`Perturbation` maps a batch of observations ``x`` to disturbed observations
``x~``. Random kernels (the paper's design kernels T~ and evaluation kernels T1, T2) ignore the
policy; attacks (T_adv) need it. The same object is used inside training losses (eq. 6-7,
SA-PPO's regulariser) and around a policy at evaluation.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from lrpg._checks import (  # noqa: F401  (re-exported for the disturbances and evaluation)
    check_nonnegative_int,
    check_positive,
    check_positive_int,
)


class Perturbation(ABC):
    """Base class of noise kernels and attacks.

    Subclasses implement :meth:`perturb`. It must be batched over the first dimension, return
    a tensor on the same device with the same shape as ``obs``, and be deterministic given a
    ``torch.Generator``. Floating observations keep their dtype; integer observations (e.g.
    MiniGrid's uint8 images) come back as ``float32``, except for :class:`MatrixKernel`, whose
    states are integers by definition.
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

    def output_space(self, space: gym.Space) -> gym.Space:
        """The space the disturbed observations live in, given the clean ``space``.

        Used by :class:`~lrpg.disturbances.NoisyObservation` to update ``observation_space``.
        The default is an unbounded ``float32`` box of the same shape; kernels with bounded
        support override it with tighter bounds.
        """
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(
                f"{type(self).__name__} perturbs Box observations, got observation space {space}; "
                "for dict observations (raw MiniGrid) apply minigrid.wrappers.ImgObsWrapper first"
            )
        return gym.spaces.Box(-np.inf, np.inf, shape=space.shape, dtype=np.float32)


def as_float(obs: torch.Tensor) -> torch.Tensor:
    """``obs`` detached, in a floating dtype; not copied when it is floating already.

    For kernels that build their output with out-of-place operations and never write into
    their input (the additive noise kernels); the others use :func:`float_copy`.
    """
    if not isinstance(obs, torch.Tensor):
        raise ValueError(f"obs must be a torch.Tensor, got {type(obs).__name__}")
    obs = obs.detach()
    return obs if obs.is_floating_point() else obs.to(torch.float32)


def float_copy(obs: torch.Tensor) -> torch.Tensor:
    """Detached copy of ``obs`` in a floating dtype (integer observations become float32)."""
    x = as_float(obs)
    return x.clone() if x.dtype == obs.dtype else x  # the float32 conversion is a copy already


def sample_like(kind: str, like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Draw ``torch.rand`` (``kind="uniform"``, U[0, 1)) or ``torch.randn`` (``"normal"``) noise
    shaped, typed and placed like ``like``.

    The draw happens on the generator's device and is moved afterwards, so a CPU generator
    gives the same samples whether the observations live on the CPU or a GPU.
    """
    device = like.device if generator is None else generator.device
    draw = torch.rand if kind == "uniform" else torch.randn
    sample = draw(like.shape, generator=generator, device=device, dtype=like.dtype)
    return sample.to(like.device)
