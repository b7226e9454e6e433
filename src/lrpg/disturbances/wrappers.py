"""A gymnasium wrapper that puts a noise kernel inside the environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from lrpg.disturbances.base import Perturbation


class NoisyObservation(gym.ObservationWrapper):
    """Disturb every observation with a random kernel: the agent sees ``x~ ~ T(. | x)``.

    For users who want the noise in the environment rather than around the policy (for the
    paper's protocol use :func:`lrpg.evaluate`, which also handles VecNormalize and attacks).
    The kernel's random stream is derived from ``env.np_random`` at every ``reset`` -- a jumped
    copy of its bit generator, so the environment's own random stream is not consumed and the
    wrapped dynamics stay those of the unwrapped environment. ``reset(seed=s)`` therefore
    reproduces both the episode and its noise. ``observation_space`` becomes the kernel's
    output space: MiniGrid's ``uint8`` images become ``float32``.

    Example (MiniGrid, the paper's T1 for LavaGap):

    >>> import gymnasium as gym
    >>> import minigrid  # registers the MiniGrid environments
    >>> from minigrid.wrappers import ImgObsWrapper
    >>> from lrpg.disturbances import NoisyObservation, UniformNoise
    >>> env = ImgObsWrapper(gym.make("MiniGrid-LavaGapS6-v0"))
    >>> env.observation_space.dtype
    dtype('uint8')
    >>> noisy = NoisyObservation(env, UniformNoise(2.0))
    >>> noisy.observation_space.dtype, float(noisy.observation_space.high.max())
    (dtype('float32'), 257.0)
    >>> obs, _ = noisy.reset(seed=0)
    >>> obs.dtype, obs.shape
    (dtype('float32'), (7, 7, 3))
    >>> again, _ = noisy.reset(seed=0)
    >>> bool((obs == again).all())
    True

    :param env: the environment (Box or, for :class:`MatrixKernel`, Discrete observations).
    :param kernel: a random kernel (attacks need a policy and are rejected).
    """

    def __init__(self, env: gym.Env, kernel: Perturbation) -> None:
        if not isinstance(kernel, Perturbation):
            raise ValueError(f"kernel must be a Perturbation, got {type(kernel).__name__}")
        if kernel.requires_policy:
            raise ValueError(
                f"kernel {kernel!r} needs the policy; use lrpg.evaluate(model, env, kernel) for attacks"
            )
        super().__init__(env)
        self.kernel = kernel
        self.observation_space = kernel.output_space(env.observation_space)
        self._generator = torch.Generator()
        self._reseed()

    def _reseed(self) -> None:
        bit_generator = self.env.np_random.bit_generator
        if hasattr(bit_generator, "jumped"):
            stream = np.random.Generator(bit_generator.jumped())
        else:  # bit generators without jumps: consume one draw of the env's stream
            stream = self.env.np_random
        self._generator.manual_seed(int(stream.integers(0, 2**63 - 1)))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment, re-derive the kernel's stream, return the disturbed obs."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._reseed()
        return self.observation(obs), info

    def observation(self, observation: Any) -> Any:
        """Return one disturbed observation (numpy, dtype of ``observation_space``)."""
        x = torch.as_tensor(np.asarray(observation)).unsqueeze(0)
        y = self.kernel.perturb(x, generator=self._generator)[0].numpy()
        if isinstance(self.observation_space, gym.spaces.Discrete):
            return int(y)
        return y.astype(self.observation_space.dtype, copy=False)
