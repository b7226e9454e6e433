"""Random noise kernels: the paper's design kernels T~ and evaluation kernels T1, T2.

Section 4 (eqs. 6-7) trains against a design kernel T~ whose only fixed points are the
constant policies; Appendix C uses additive uniform noise T~^u (``x~ = x + xi``,
``||xi||_inf <= b``) and Gaussian noise T~^g (``N(0, 0.5)``), and evaluates against
``T1 = T~^u`` and ``T2 = T~^g``. :class:`MatrixKernel` is the tabular kernel ``T(y | x)`` of
Definition 1, so the exact engine (:mod:`lrpg.theory`) and the deep code share one abstraction.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from lrpg.disturbances.base import Perturbation, as_float, check_positive, float_copy, sample_like

#: What ``clip`` accepts: a Box (its bounds are used) or a ``(low, high)`` pair of scalars/arrays.
ClipSpec = gym.spaces.Box | tuple[Any, Any] | None


class _AdditiveNoise(Perturbation):
    """Shared part of the additive kernels: optional clipping to the observation bounds."""

    def __init__(self, clip: ClipSpec = None) -> None:
        if clip is None:
            self._clip: tuple[np.ndarray, np.ndarray] | None = None
        elif isinstance(clip, gym.spaces.Box):
            self._clip = (np.asarray(clip.low, np.float64), np.asarray(clip.high, np.float64))
        elif isinstance(clip, tuple) and len(clip) == 2:
            low, high = (np.asarray(bound, np.float64) for bound in clip)
            if np.isnan(low).any() or np.isnan(high).any() or (low > high).any():
                raise ValueError(f"clip must be (low, high) with low <= high, got {clip!r}")
            self._clip = (low, high)
        else:
            raise ValueError(
                f"clip must be None, a gymnasium Box or a (low, high) pair, got {clip!r}"
            )

    def _noise(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        raise NotImplementedError

    def perturb(
        self,
        obs: torch.Tensor,
        policy: Any | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Return ``obs + xi`` (clipped to the bounds when ``clip`` was given)."""
        x = as_float(obs)  # read only: the sum below is a new tensor
        y = x + self._noise(x, generator)
        if self._clip is not None:
            low = torch.as_tensor(self._clip[0], dtype=y.dtype, device=y.device)
            high = torch.as_tensor(self._clip[1], dtype=y.dtype, device=y.device)
            y = torch.clamp(y, low, high)
        return y

    def _widened(self, space: gym.Space, margin: float) -> gym.spaces.Box:
        base = super().output_space(space)  # validates Box
        assert isinstance(space, gym.spaces.Box)
        if self._clip is not None:
            low, high = self._clip
        else:
            low, high = (
                space.low.astype(np.float64) - margin,
                space.high.astype(np.float64) + margin,
            )
        low = np.broadcast_to(low, base.shape).astype(np.float32)
        high = np.broadcast_to(high, base.shape).astype(np.float32)
        return gym.spaces.Box(low, high, shape=base.shape, dtype=np.float32)


class UniformNoise(_AdditiveNoise):
    """Additive uniform noise ``x~ = x + xi``, ``xi ~ U[-bound, bound]^d`` (the paper's T~^u).

    :param bound: the half-width ``b`` of the noise, ``||xi||_inf <= b``. Appendix C uses 2
        (LavaGap, DynamicObstacles), 1.5 (LavaCrossing), 0.1 (MountainCar, LunarLander) and
        0.05 (BipedalWalker); see :mod:`lrpg.experiments.paper`.
    :param clip: clip ``x~`` to a Box's bounds or a ``(low, high)`` pair. Off by default, as in
        the paper.
    """

    def __init__(self, bound: float, clip: ClipSpec = None) -> None:
        self.bound = check_positive("bound", bound)
        super().__init__(clip)

    def _noise(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        # (2 u - 1) * bound, in place on the fresh sample (the same arithmetic, fewer tensors)
        return sample_like("uniform", x, generator).mul_(2.0).sub_(1.0).mul_(self.bound)

    def output_space(self, space: gym.Space) -> gym.Space:
        """The clean bounds widened by ``bound`` (or the clip bounds), as ``float32``."""
        return self._widened(space, self.bound)

    def __repr__(self) -> str:
        return f"UniformNoise(bound={self.bound:g})"


class GaussianNoise(_AdditiveNoise):
    """Additive Gaussian noise ``x~ = x + xi``, ``xi ~ N(0, std^2 I)`` (the paper's T~^g).

    :param std: the standard deviation. The paper writes ``N(0, 0.5)``; we read 0.5 as the
        standard deviation (``../shared/DESIGN.md``), the preset default.
    :param clip: clip ``x~`` to a Box's bounds or a ``(low, high)`` pair. Off by default.
    """

    def __init__(self, std: float, clip: ClipSpec = None) -> None:
        self.std = check_positive("std", std)
        super().__init__(clip)

    def _noise(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        return sample_like("normal", x, generator).mul_(self.std)

    def output_space(self, space: gym.Space) -> gym.Space:
        """Unbounded ``float32`` (or the clip bounds)."""
        return self._widened(space, np.inf)

    def __repr__(self) -> str:
        return f"GaussianNoise(std={self.std:g})"


class CustomNoise(Perturbation):
    """A kernel from a callable ``fn(obs, generator) -> disturbed obs``.

    The callable receives a floating copy of the batch (integer observations as float32) and
    the ``torch.Generator`` (or None); it must return a tensor of the same shape. Use the
    generator for every random draw so that results are reproducible.

    >>> import torch
    >>> salt = CustomNoise(lambda x, g: torch.where(torch.rand(x.shape, generator=g) < 0.1, 9.0, x))
    >>> salt(torch.zeros(2, 3), generator=torch.Generator().manual_seed(0)).shape
    torch.Size([2, 3])

    :param fn: the kernel.
    :param name: shown by ``repr`` (and in evaluation results); defaults to ``fn.__name__``.
    """

    def __init__(
        self,
        fn: Callable[[torch.Tensor, torch.Generator | None], torch.Tensor],
        name: str | None = None,
    ) -> None:
        if not callable(fn):
            raise ValueError(f"fn must be callable, got {fn!r}")
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "custom")

    def perturb(
        self,
        obs: torch.Tensor,
        policy: Any | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Apply ``fn`` to a floating copy of ``obs`` and check the result's shape."""
        x = float_copy(obs)
        y = self.fn(x, generator)
        if not isinstance(y, torch.Tensor) or y.shape != x.shape:
            got = tuple(y.shape) if isinstance(y, torch.Tensor) else type(y).__name__
            raise ValueError(
                f"CustomNoise fn {self.name!r} must return a tensor of shape {tuple(x.shape)}, "
                f"got {got}"
            )
        return y.to(device=x.device, dtype=x.dtype)

    def __repr__(self) -> str:
        return f"CustomNoise({self.name})"


class MatrixKernel(Perturbation):
    """Tabular kernel: sample ``y ~ T(. | x)`` for integer states ``x`` (Definition 1).

    ``T`` is a row-stochastic ``|X| x |X|`` matrix, ``T[x, y] = T(y | x)``, exactly the
    object :mod:`lrpg.theory` takes, so a tabular policy can be evaluated by roll-outs under
    the same kernel whose exact regret the theory engine computes.

    :param T: row-stochastic matrix (array-like), non-negative, rows summing to 1 (atol 1e-8).
    """

    def __init__(self, T: Any) -> None:
        matrix = np.asarray(T, dtype=np.float64)
        if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] == 0:
            raise ValueError(f"T must be a non-empty square matrix, got shape {matrix.shape}")
        if not np.isfinite(matrix).all() or (matrix < 0).any():
            raise ValueError("T must have finite, non-negative entries")
        row_sums = matrix.sum(axis=1)
        if not np.allclose(row_sums, 1.0, rtol=0.0, atol=1e-8):
            worst = int(np.argmax(np.abs(row_sums - 1.0)))
            raise ValueError(
                f"T must be row-stochastic, but row {worst} sums to {row_sums[worst]!r}"
            )
        self.matrix = matrix
        self._probs = torch.tensor(matrix)

    @property
    def n_states(self) -> int:
        """Number of states ``|X|``."""
        return self.matrix.shape[0]

    def perturb(
        self,
        obs: torch.Tensor,
        policy: Any | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Replace every state ``x`` in ``obs`` (any shape) by a draw ``y ~ T(. | x)``.

        The result has ``obs``'s dtype (integer states stay integers).
        """
        if not isinstance(obs, torch.Tensor):
            raise ValueError(f"obs must be a torch.Tensor, got {type(obs).__name__}")
        states = obs.detach()
        if states.is_floating_point() and not torch.equal(states, torch.round(states)):
            raise ValueError("MatrixKernel needs integer states, got non-integral observations")
        index = states.reshape(-1).long()
        if index.numel() and (index.min() < 0 or index.max() >= self.n_states):
            raise ValueError(
                f"MatrixKernel states must lie in [0, {self.n_states}), "
                f"got values in [{int(index.min())}, {int(index.max())}]"
            )
        device = states.device if generator is None else generator.device
        rows = self._probs.to(device)[index.to(device)]
        if rows.shape[0] == 0:
            return obs.detach().clone()
        draws = torch.multinomial(rows, 1, generator=generator).reshape(states.shape)
        return draws.to(device=obs.device, dtype=obs.dtype)

    def output_space(self, space: gym.Space) -> gym.Space:
        """The state space itself (a kernel maps states to states)."""
        if isinstance(space, gym.spaces.Discrete):
            if space.n != self.n_states:
                raise ValueError(
                    f"MatrixKernel has {self.n_states} states but the space is {space}"
                )
            return space
        return space

    def __repr__(self) -> str:
        return f"MatrixKernel(n_states={self.n_states})"
