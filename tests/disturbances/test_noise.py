"""Noise kernels: moments and support against their definitions, seeding, bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lrpg.disturbances import CustomNoise, GaussianNoise, MatrixKernel, UniformNoise

N = 200_000  # samples for the moment checks: standard errors ~ 0.2% of the scale


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def test_uniform_noise_moments_and_support() -> None:
    b = 2.0
    x = torch.full((N, 3), 5.0)
    xi = (UniformNoise(b).perturb(x, generator=gen()) - x).numpy()
    assert np.abs(xi).max() <= b
    assert xi.min() < -0.999 * b and xi.max() > 0.999 * b  # the whole support is reached
    assert abs(xi.mean()) < 5 * (b / math.sqrt(3)) / math.sqrt(xi.size)
    assert xi.std() == pytest.approx(b / math.sqrt(3), rel=5e-3)  # var of U[-b, b] = b^2 / 3
    # flat density: each of 10 equal bins holds a tenth of the mass
    hist, _ = np.histogram(xi, bins=10, range=(-b, b))
    np.testing.assert_allclose(hist / xi.size, 0.1, atol=3e-3)


def test_gaussian_noise_moments() -> None:
    std = 0.5
    x = torch.zeros(N, 2)
    xi = GaussianNoise(std).perturb(x, generator=gen(1)).numpy()
    assert abs(xi.mean()) < 5 * std / math.sqrt(xi.size)
    assert xi.std() == pytest.approx(std, rel=5e-3)
    # normal tails: P(|xi| > 2 std) = 0.0455
    assert np.mean(np.abs(xi) > 2 * std) == pytest.approx(0.0455, abs=2e-3)


@pytest.mark.parametrize("kernel", [UniformNoise(1.0), GaussianNoise(0.5)])
def test_same_seed_same_samples_and_other_seed_differs(kernel) -> None:
    x = torch.arange(12, dtype=torch.float32).reshape(4, 3)
    a = kernel.perturb(x, generator=gen(7))
    b = kernel.perturb(x, generator=gen(7))
    c = kernel.perturb(x, generator=gen(8))
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    assert torch.equal(x, torch.arange(12, dtype=torch.float32).reshape(4, 3))  # input untouched


def test_dtypes_integer_images_become_float32_and_float64_is_kept() -> None:
    image = torch.randint(0, 10, (2, 3, 7, 7), dtype=torch.uint8)
    y = UniformNoise(2.0).perturb(image, generator=gen())
    assert y.dtype == torch.float32 and y.shape == image.shape
    assert (y - image.float()).abs().max() <= 2.0
    x64 = torch.zeros(3, 2, dtype=torch.float64)
    assert GaussianNoise(1.0).perturb(x64, generator=gen()).dtype == torch.float64


def test_clipping_to_a_box_and_to_bounds() -> None:
    box = gym.spaces.Box(0.0, 1.0, (4,), np.float32)
    x = torch.full((1000, 4), 0.5)
    y = GaussianNoise(3.0, clip=box).perturb(x, generator=gen())
    assert y.min() == 0.0 and y.max() == 1.0  # large noise hits both bounds exactly
    y2 = UniformNoise(2.0, clip=(-1.0, 1.5)).perturb(x, generator=gen())
    assert y2.min() >= -1.0 and y2.max() <= 1.5


def test_clipping_is_off_by_default() -> None:
    y = UniformNoise(2.0).perturb(torch.zeros(1000, 1), generator=gen())
    assert y.min() < -1.5 and y.max() > 1.5


@settings(max_examples=40, deadline=None)
@given(
    bound=st.floats(1e-3, 10.0),
    shape=st.lists(st.integers(1, 5), min_size=1, max_size=3),
    seed=st.integers(0, 2**31),
)
def test_uniform_noise_never_leaves_its_bound(bound: float, shape: list[int], seed: int) -> None:
    x = torch.randn(shape, generator=gen(seed))
    y = UniformNoise(bound).perturb(x, generator=gen(seed + 1))
    assert y.shape == x.shape
    assert (y - x).abs().max() <= bound * (1 + 1e-6)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "two", None])
def test_bad_bounds_and_std_raise(bad) -> None:
    with pytest.raises(ValueError, match="bound"):
        UniformNoise(bad)
    with pytest.raises(ValueError, match="std"):
        GaussianNoise(bad)


def test_bad_clip_raises() -> None:
    with pytest.raises(ValueError, match="clip"):
        UniformNoise(1.0, clip=(1.0, 0.0))
    with pytest.raises(ValueError, match="clip"):
        UniformNoise(1.0, clip="box")


def test_output_space_widens_bounds_and_is_float32() -> None:
    space = gym.spaces.Box(0, 10, (3, 7, 7), np.uint8)
    out = UniformNoise(2.0).output_space(space)
    assert out.dtype == np.float32 and out.shape == (3, 7, 7)
    assert out.low.min() == -2.0 and out.high.max() == 12.0
    assert np.isinf(GaussianNoise(0.5).output_space(space).high).all()
    with pytest.raises(ValueError, match="Box"):
        UniformNoise(1.0).output_space(gym.spaces.Discrete(3))


def test_custom_noise_uses_callable_and_generator() -> None:
    def flip_sign(x: torch.Tensor, g: torch.Generator | None) -> torch.Tensor:
        mask = torch.rand(x.shape, generator=g) < 0.5
        return torch.where(mask, -x, x)

    kernel = CustomNoise(flip_sign)
    x = torch.ones(1000, 2)
    y = kernel.perturb(x, generator=gen(3))
    assert set(y.unique().tolist()) == {-1.0, 1.0}
    assert torch.equal(y, kernel.perturb(x, generator=gen(3)))
    assert repr(kernel) == "CustomNoise(flip_sign)"


def test_custom_noise_rejects_wrong_shapes_and_non_callables() -> None:
    with pytest.raises(ValueError, match="shape"):
        CustomNoise(lambda x, g: x[0]).perturb(torch.zeros(3, 2))
    with pytest.raises(ValueError, match="callable"):
        CustomNoise(3.0)  # type: ignore[arg-type]


def test_matrix_kernel_samples_rows_of_T() -> None:
    T = np.array([[0.5, 0.5, 0.0], [0.1, 0.2, 0.7], [0.0, 0.0, 1.0]])
    kernel = MatrixKernel(T)
    for state in range(3):
        x = torch.full((50_000,), state, dtype=torch.int64)
        y = kernel.perturb(x, generator=gen(state))
        assert y.dtype == torch.int64
        freq = np.bincount(y.numpy(), minlength=3) / y.numel()
        np.testing.assert_allclose(freq, T[state], atol=0.01)
        assert np.all(freq[T[state] == 0] == 0)  # support is exactly the row's support
    batch = torch.tensor([[0, 1], [2, 2]])
    assert torch.equal(
        kernel.perturb(batch, generator=gen(5)), kernel.perturb(batch, generator=gen(5))
    )


def test_matrix_kernel_identity_is_identity_and_float_states_stay_float() -> None:
    kernel = MatrixKernel(np.eye(4))
    x = torch.tensor([3.0, 0.0, 2.0])
    assert torch.equal(kernel.perturb(x, generator=gen()), x)


@pytest.mark.parametrize(
    "T, match",
    [
        (np.ones((2, 3)) / 3, "square"),
        (np.array([[0.5, 0.6], [0.5, 0.5]]), "row 0"),
        (np.array([[1.5, -0.5], [0.5, 0.5]]), "non-negative"),
        (np.array([[np.nan, 1.0], [0.5, 0.5]]), "finite"),
    ],
)
def test_matrix_kernel_rejects_non_stochastic_matrices(T, match) -> None:
    with pytest.raises(ValueError, match=match):
        MatrixKernel(T)


def test_matrix_kernel_rejects_states_out_of_range_or_non_integral() -> None:
    kernel = MatrixKernel(np.eye(2))
    with pytest.raises(ValueError, match=r"\[0, 2\)"):
        kernel.perturb(torch.tensor([0, 2]))
    with pytest.raises(ValueError, match="integer"):
        kernel.perturb(torch.tensor([0.5]))
