"""Sets of robust policies: Theorem 1's inclusions, Corollary 1, the fixed-point dimension."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lrpg.theory import (
    classify,
    examples,
    fixed_point_dimension,
    fixed_point_projection,
    fixed_point_projector,
    is_constant,
    is_fixed_point,
    is_kappa_robust,
    optimal_policy,
    robustness_regret,
)

GAMMA = 0.9
SETTINGS = settings(max_examples=25, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def test_membership_predicates_by_hand() -> None:
    assert is_constant(np.array([[0.2, 0.8], [0.2, 0.8]]))
    assert not is_constant(np.array([[0.2, 0.8], [0.3, 0.7]]))
    block = np.array([[0.5, 0.5, 0, 0], [0.5, 0.5, 0, 0], [0, 0, 0.1, 0.9], [0, 0, 0.9, 0.1]])
    pi = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    assert is_fixed_point(pi, block) and not is_constant(pi)
    assert not is_fixed_point(pi, np.full((4, 4), 0.25))
    assert fixed_point_dimension(block) == 2
    assert fixed_point_dimension(np.full((4, 4), 0.25)) == 1
    # a periodic (cyclic) kernel is irreducible: dimension 1
    assert fixed_point_dimension(np.roll(np.eye(5), 1, axis=1)) == 1
    assert fixed_point_dimension(np.eye(3)) == 3


def test_example2_is_in_pi0_but_not_in_pi_d() -> None:
    """Example 2: the third inclusion of Theorem 1 is strict."""
    mdp = examples.appendix_a("example2", gamma=GAMMA)
    member = classify(mdp, examples.example2_policy())
    assert member.maximally_robust and not member.zero_disadvantage
    assert not member.fixed_point and not member.constant
    assert member.max_abs_disadvantage == pytest.approx(5.0)
    assert member.rho == pytest.approx(0.0, abs=1e-10)
    assert member.J == pytest.approx(50.0)


def test_example1_r2_only_fixed_points_are_maximally_robust() -> None:
    mdp = examples.appendix_a("R2", gamma=GAMMA)
    non_constant = np.array([[0.9, 0.1], [0.3, 0.7]])
    member = classify(mdp, non_constant)
    assert not member.maximally_robust
    assert member.rho == pytest.approx(50 * (0.9 - 0.6))
    assert classify(mdp, np.array([[0.3, 0.7], [0.3, 0.7]])).maximally_robust


def test_is_kappa_robust() -> None:
    mdp = examples.appendix_a("R2", gamma=GAMMA)
    pi = np.array([[0.9, 0.1], [0.3, 0.7]])  # rho = 15
    assert is_kappa_robust(mdp, pi, 15.0 + 1e-9)
    assert not is_kappa_robust(mdp, pi, 14.9)
    assert is_kappa_robust(mdp, pi, 0.0, T=np.eye(2))
    with pytest.raises(ValueError, match=r"kappa = nan must be a finite number"):
        is_kappa_robust(mdp, pi, float("nan"))


def _block_policy(rng: np.random.Generator, groups: list[np.ndarray], n_actions: int):
    pi = np.zeros((sum(len(g) for g in groups), n_actions))
    for group in groups:
        pi[group] = rng.dirichlet(np.ones(n_actions))
    return pi


@SETTINGS
@given(
    seed=seeds,
    n_states=st.integers(2, 6),
    n_actions=st.integers(2, 4),
    blocks=st.integers(1, 3),
)
def test_theorem1_inclusions_on_random_domdps(
    seed: int, n_states: int, n_actions: int, blocks: int
) -> None:
    """Pi-bar ⊆ Pi_T ⊆ Pi_D ⊆ Pi_0 on constant, block-constant and random policies."""
    blocks = min(blocks, n_states)
    mdp = examples.random_domdp(seed, n_states, n_actions, GAMMA, kernel_blocks=blocks)
    rng = np.random.default_rng(seed + 7)
    groups = np.array_split(np.arange(n_states), blocks)
    constant = np.tile(rng.dirichlet(np.ones(n_actions)), (n_states, 1))
    fixed = _block_policy(rng, groups, n_actions)
    other = rng.dirichlet(np.ones(n_actions), size=n_states)
    for pi in (constant, fixed, other, optimal_policy(mdp)):
        member = classify(mdp, pi)
        assert not member.constant or member.fixed_point
        assert not member.fixed_point or member.zero_disadvantage
        assert not member.zero_disadvantage or member.maximally_robust
    assert classify(mdp, constant).constant
    fixed_member = classify(mdp, fixed)
    assert fixed_member.fixed_point and fixed_member.maximally_robust
    assert abs(fixed_member.rho) < 1e-8 and fixed_member.k_t < 1e-20
    # Pi_T is convex: a mixture of two fixed points is a fixed point
    mixture = 0.3 * fixed + 0.7 * _block_policy(rng, groups, n_actions)
    assert is_fixed_point(mixture, mdp.T)


@SETTINGS
@given(seed=seeds, n_states=st.integers(1, 6), n_actions=st.integers(1, 4))
def test_optimal_policy_has_nonnegative_regret_for_any_kernel(
    seed: int, n_states: int, n_actions: int
) -> None:
    mdp = examples.random_domdp(seed, n_states, n_actions, GAMMA)
    kernel = np.random.default_rng(seed + 3).dirichlet(np.ones(n_states), size=n_states)
    pi_star = optimal_policy(mdp)
    assert robustness_regret(mdp, pi_star, kernel) >= -1e-9
    assert robustness_regret(mdp, pi_star) >= -1e-9


@SETTINGS
@given(seed=seeds, n_states=st.integers(2, 6), n_actions=st.integers(2, 4))
def test_corollary1_a_constant_reward_makes_every_policy_maximally_robust(
    seed: int, n_states: int, n_actions: int
) -> None:
    mdp = examples.constant_reward(examples.random_domdp(seed, n_states, n_actions, GAMMA), 2.5)
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(n_actions), size=n_states)
    kernel = rng.dirichlet(np.ones(n_states), size=n_states)
    member = classify(mdp, pi, kernel)
    assert member.J == pytest.approx(2.5 / (1 - GAMMA))
    assert member.zero_disadvantage and member.maximally_robust
    assert abs(member.rho) < 1e-9


@SETTINGS
@given(seed=seeds, n_states=st.integers(2, 6), n_actions=st.integers(2, 4))
def test_corollary1_b_separating_reward_leaves_only_fixed_points_robust(
    seed: int, n_states: int, n_actions: int
) -> None:
    base = examples.random_domdp(seed, n_states, n_actions, GAMMA)
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(n_actions), size=n_states)
    if is_fixed_point(pi, base.T, atol=1e-6):
        return  # measure-zero event; nothing to separate
    mdp = examples.separating_reward(base, pi, c=1.0)
    # a single non-zero reward entry of magnitude c
    assert np.count_nonzero(mdp.r) == 1 and np.abs(mdp.r).max() == 1.0
    member = classify(mdp, pi)
    assert member.rho > 1e-9 and not member.maximally_robust
    assert not member.fixed_point and not member.zero_disadvantage
    # fixed points of T stay maximally robust under the same reward
    constant = np.tile(rng.dirichlet(np.ones(n_actions)), (n_states, 1))
    assert classify(mdp, constant).maximally_robust


def test_separating_reward_rejects_fixed_points_and_zero_c() -> None:
    mdp = examples.random_domdp(0, 4, 2, GAMMA)
    constant = np.full((4, 2), 0.5)
    with pytest.raises(ValueError, match="same discounted occupancy"):
        examples.separating_reward(mdp, constant)
    with pytest.raises(ValueError, match=r"c = 0"):
        examples.separating_reward(mdp, np.eye(4, 2) + np.eye(4, 2, -2), c=0.0)


@st.composite
def kernels_with_known_classes(draw) -> tuple[np.ndarray, int]:
    """A row-stochastic T with k closed classes and some transient states, randomly permuted."""
    sizes = draw(st.lists(st.integers(1, 3), min_size=1, max_size=4))
    n_transient = draw(st.integers(0, 3))
    seed = draw(seeds)
    rng = np.random.default_rng(seed)
    n_recurrent = sum(sizes)
    n = n_recurrent + n_transient
    T = np.zeros((n, n))
    start = 0
    for size in sizes:  # dense positive blocks: irreducible closed classes
        block = rng.uniform(0.1, 1.0, (size, size))
        T[start : start + size, start : start + size] = block / block.sum(1, keepdims=True)
        start += size
    for row in range(n_recurrent, n):  # transient: leak into some class, maybe loop among them
        targets = rng.choice(n_recurrent, size=rng.integers(1, n_recurrent + 1), replace=False)
        T[row, targets] = rng.uniform(0.1, 1.0, len(targets))
        T[row, n_recurrent:] = rng.uniform(0.0, 1.0, n_transient) * rng.integers(0, 2)
        T[row] /= T[row].sum()
    order = rng.permutation(n)
    return T[np.ix_(order, order)], len(sizes)


@settings(max_examples=60, deadline=None)
@given(case=kernels_with_known_classes())
def test_fixed_point_dimension_counts_closed_classes(case: tuple[np.ndarray, int]) -> None:
    T, n_classes = case
    assert fixed_point_dimension(T) == n_classes
    # cross-check with linear algebra: the null space of I - T has that dimension
    singular = np.linalg.svd(np.eye(len(T)) - T, compute_uv=False)
    assert int(np.sum(singular < 1e-9)) == n_classes
    # the Cesàro projector onto {f : T f = f}
    E = fixed_point_projector(T)
    np.testing.assert_allclose(T @ E, E, atol=1e-10)
    np.testing.assert_allclose(E @ E, E, atol=1e-10)
    assert np.linalg.matrix_rank(E, tol=1e-8) == n_classes
    pi = np.random.default_rng(0).dirichlet(np.ones(3), size=len(T))
    assert is_fixed_point(fixed_point_projection(pi, T), T)


@settings(max_examples=25, deadline=None)
@given(seed=seeds, n_states=st.integers(1, 8))
def test_irreducible_kernel_has_only_constant_fixed_points(seed: int, n_states: int) -> None:
    T = np.random.default_rng(seed).dirichlet(np.ones(n_states), size=n_states)
    assert fixed_point_dimension(T) == 1
    pi = np.random.default_rng(seed + 1).dirichlet(np.ones(3), size=n_states)
    assert is_constant(fixed_point_projection(pi, T))


def test_fixed_point_dimension_rejects_bad_kernels() -> None:
    with pytest.raises(ValueError, match=r"T has shape \(3,\), expected \(X, X\)"):
        fixed_point_dimension(np.ones(3))
    with pytest.raises(ValueError, match=r"T\[0, :\] sums to 2"):
        fixed_point_dimension(np.ones((2, 2)))
