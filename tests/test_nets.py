import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

from lrpg.envs import make_vec_env
from lrpg.nets import MaxPool2x2, MiniGridCNN, minigrid_policy_kwargs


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


@pytest.mark.parametrize("shape", [(64, 16, 6, 6), (5, 3, 8, 8), (2, 4, 5, 7), (1, 1, 2, 2)])
def test_maxpool2x2_equals_maxpool2d_bit_for_bit(shape: tuple[int, ...]) -> None:
    """Values and gradients, with ties (repeated values, zeros after ReLU) and odd sizes."""
    gen = torch.Generator().manual_seed(sum(shape))
    x = torch.relu(torch.randn(shape, generator=gen)).round(decimals=1)  # many ties
    x.view(-1)[:: max(1, x.numel() // 3)] = float("nan")  # NaNs propagate as in max_pool2d
    reference_input = x.clone().requires_grad_(True)
    ours_input = x.clone().requires_grad_(True)
    reference = torch.nn.MaxPool2d(2)(reference_input)
    ours = MaxPool2x2()(ours_input)
    assert ours.is_contiguous() and torch.equal(ours.isnan(), reference.isnan())
    assert torch.equal(ours.nan_to_num(-1.0), reference.nan_to_num(-1.0))
    grad = torch.randn(reference.shape, generator=gen)
    reference.backward(grad)
    ours.backward(grad)
    assert torch.equal(ours_input.grad, reference_input.grad)


def test_minigrid_cnn_equals_the_maxpool2d_network_bit_for_bit() -> None:
    space = spaces.Box(0.0, 10.0, shape=(3, 7, 7), dtype=np.float32)
    torch.manual_seed(0)
    ours = MiniGridCNN(space)
    reference = MiniGridCNN(space)
    reference.load_state_dict(ours.state_dict())
    reference.cnn[2] = torch.nn.MaxPool2d(kernel_size=2)
    obs = torch.randint(0, 11, (64, 3, 7, 7), generator=torch.Generator().manual_seed(1)).float()
    out_ours, out_ref = ours(obs), reference(obs)
    assert torch.equal(out_ours, out_ref)
    out_ours.square().sum().backward()
    out_ref.square().sum().backward()
    for (name, p), q in zip(ours.named_parameters(), reference.parameters(), strict=True):
        assert torch.equal(p.grad, q.grad), name


def test_maxpool2x2_refuses_other_ranks() -> None:
    with pytest.raises(ValueError, match="4-d"):
        MaxPool2x2()(torch.zeros(3, 4, 4))
