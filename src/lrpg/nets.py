"""Network pieces of the paper's experiments.

:class:`MiniGridCNN` is the shared observation encoder of Table 2 (Appendix C): three 2x2
convolutions with 16, 32 and 64 channels and ReLU. As in the MiniGrid reference models the
authors' DeepRL code follows (rl-starter-files), a 2x2 max-pool follows the first convolution,
so a 7x7 view becomes a 1x1x64 map: 64 features, which feed linear actor and critic heads
("a fully connected layer with 64 features as input", Appendix C).

The max-pool is :class:`MaxPool2x2`, which computes exactly what ``nn.MaxPool2d(2)`` computes
(values and gradients, bit for bit) two to four times faster on the CPU for these small maps.
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.autograd.function import once_differentiable
from torch.nn import functional as F


class _MaxPool2x2Function(torch.autograd.Function):
    """2x2 max-pool with stride 2: channels-last forward, scatter backward (see :class:`MaxPool2x2`)."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> torch.Tensor:
        out, indices = F.max_pool2d(
            x.contiguous(memory_format=torch.channels_last), 2, return_indices=True
        )
        ctx.save_for_backward(indices)
        ctx.input_shape = x.shape
        return out.contiguous()

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad_out: torch.Tensor) -> torch.Tensor:
        (indices,) = ctx.saved_tensors
        n, c, h, w = ctx.input_shape
        grad_in = grad_out.new_zeros((n, c, h * w))
        # the windows do not overlap (stride = kernel size): every input cell receives at most
        # one gradient, the one of the window whose maximum it is, as in max_pool2d_backward
        grad_in.scatter_(
            2, indices.contiguous().view(n, c, -1), grad_out.contiguous().view(n, c, -1)
        )
        return grad_in.view(n, c, h, w)


class MaxPool2x2(nn.Module):
    """``nn.MaxPool2d(kernel_size=2)`` (stride 2, no padding) for 4-d inputs, bit for bit, faster.

    PyTorch's CPU max-pool on contiguous (NCHW) tensors works plane by plane, which for the
    many tiny 6x6 planes of :class:`MiniGridCNN` costs far more than the comparisons. This
    module is about three times faster forward, and about 1.6 times with backward, on 64 or 128
    observations (``benchmarks/bench_joint_pass.py``, ``docs/performance.md``). It pools a
    channels-last copy (the kernel then runs over the channels in one go) and returns a
    contiguous result; its backward scatters the gradient to the recorded argmax positions. A maximum is an exact selection and
    ties go to the same (first) position, so values and gradients equal ``nn.MaxPool2d(2)``'s
    exactly; ``tests/test_nets.py`` checks it, ties and NaNs included. Not twice differentiable.
    On other devices than the CPU it is ``F.max_pool2d(x, 2)``.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 4:
            raise ValueError(
                f"MaxPool2x2 expects a 4-d (N, C, H, W) input, got shape {tuple(x.shape)}"
            )
        if not x.is_cpu:
            return F.max_pool2d(x, 2)
        return _MaxPool2x2Function.apply(x)

    def extra_repr(self) -> str:
        return "kernel_size=2, stride=2"


class MiniGridCNN(BaseFeaturesExtractor):
    """Table 2's encoder for channel-first MiniGrid observations (see :mod:`lrpg.envs`).

    :param observation_space: a ``Box`` of shape (C, H, W), H and W at least 5.
    :param features_dim: size of the output; when the convolutions do not produce exactly this
        many features (views other than 7x7), a linear layer with ReLU maps them to it.
    """

    def __init__(self, observation_space: spaces.Box, features_dim: int = 64) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 3:
            raise ValueError(
                "MiniGridCNN expects a channel-first Box observation space (C, H, W), got "
                f"{observation_space!r}; build MiniGrid environments with lrpg.envs.make_vec_env"
            )
        channels, height, width = observation_space.shape
        if min(height, width) < 5:
            raise ValueError(f"MiniGridCNN needs views of at least 5x5, got {height}x{width}")
        super().__init__(observation_space, features_dim)
        self.cnn = nn.Sequential(
            nn.Conv2d(channels, 16, kernel_size=2),
            nn.ReLU(),
            MaxPool2x2(),
            nn.Conv2d(16, 32, kernel_size=2),
            nn.ReLU(),
            nn.Conv2d(32, 64, kernel_size=2),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flatten = self.cnn(torch.zeros(1, *observation_space.shape)).shape[1]
        self.linear: nn.Module = (
            nn.Identity()
            if n_flatten == features_dim
            else nn.Sequential(nn.Linear(n_flatten, features_dim), nn.ReLU())
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.linear(self.cnn(observations))


def minigrid_policy_kwargs(features_dim: int = 64, **overrides: Any) -> dict[str, Any]:
    """``policy_kwargs`` of the paper's MiniGrid agents: the shared CNN and linear heads."""
    kwargs: dict[str, Any] = {
        "features_extractor_class": MiniGridCNN,
        "features_extractor_kwargs": {"features_dim": features_dim},
        "net_arch": [],
    }
    kwargs.update(overrides)
    return kwargs
