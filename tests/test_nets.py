import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

from lrpg.envs import make_vec_env
from lrpg.nets import MiniGridCNN, minigrid_policy_kwargs


def test_table2_encoder_gives_64_features_from_a_7x7_view() -> None:
    space = spaces.Box(0.0, 10.0, shape=(3, 7, 7), dtype=np.float32)
    net = MiniGridCNN(space)
    convs = [m for m in net.cnn if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [16, 32, 64]
    assert all(c.kernel_size == (2, 2) for c in convs)
    assert isinstance(net.linear, torch.nn.Identity)
    assert net(torch.zeros(4, 3, 7, 7)).shape == (4, 64)


def test_other_view_sizes_are_projected_to_features_dim() -> None:
    space = spaces.Box(0.0, 10.0, shape=(3, 9, 9), dtype=np.float32)
    assert MiniGridCNN(space, features_dim=64)(torch.zeros(2, 3, 9, 9)).shape == (2, 64)


def test_bad_observation_space_is_refused() -> None:
    with pytest.raises(ValueError, match="channel-first"):
        MiniGridCNN(spaces.Box(0.0, 1.0, shape=(4,), dtype=np.float32))


def test_ppo_with_minigrid_cnn_has_linear_heads_and_runs() -> None:
    env = make_vec_env("MiniGrid-LavaGapS6-v0", n_envs=2, seed=0)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=16,
        batch_size=16,
        n_epochs=1,
        policy_kwargs=minigrid_policy_kwargs(),
        seed=0,
        device="cpu",
    )
    assert model.policy.action_net.in_features == 64
    model.learn(32)
    action, _ = model.predict(env.reset(), deterministic=True)
    assert action.shape == (2,)
