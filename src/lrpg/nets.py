"""Network pieces of the paper's experiments.

:class:`MiniGridCNN` is the shared observation encoder of Table 2 (Appendix C): three 2x2
convolutions with 16, 32 and 64 channels and ReLU. As in the MiniGrid reference models the
authors' DeepRL code follows (rl-starter-files), a 2x2 max-pool follows the first convolution,
so a 7x7 view becomes a 1x1x64 map: 64 features, which feed linear actor and critic heads
("a fully connected layer with 64 features as input", Appendix C).
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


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
            nn.MaxPool2d(kernel_size=2),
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
