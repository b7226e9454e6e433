"""The statistics of ``benchmarks/compare_jax_sb3_curves.py``, which decide whether the JAX
trainer's learning curves pass as SB3's (docs/jax.md quotes its verdicts): each agent's final
return and area under the curve, and the two-sided permutation test of their means. The training
itself is the trainers' own, tested elsewhere; these are the numbers the verdict is made of."""

from __future__ import annotations

import itertools

import numpy as np
from compare_jax_sb3_curves import permutation_p, scores


def test_the_final_return_is_the_last_tenth_and_the_area_counts_no_episode_as_zero():
    # 20 rollouts, 2 agents; agent 0 ends no episode in its first 5 rollouts (NaN), then
    # returns 0.5 until the last 2 rollouts (the last 10%), which return 0.9 and 1.0.
    agent0 = [np.nan] * 5 + [0.5] * 13 + [0.9, 1.0]
    agent1 = [0.2] * 20
    final, area = scores(np.array([agent0, agent1]).T)
    np.testing.assert_allclose(final, [0.95, 0.2])
    np.testing.assert_allclose(area, [(13 * 0.5 + 0.9 + 1.0) / 20, 0.2])


def test_the_final_return_of_fewer_than_ten_rollouts_is_the_last_one():
    final, area = scores(np.array([[0.1], [0.3], [0.8]]))
    np.testing.assert_allclose(final, [0.8])
    np.testing.assert_allclose(area, [0.4])


def test_the_permutation_p_value_counts_every_relabelling_of_a_small_sample():
    # Pooled [1, 2, 3, 4], two a side: of the 6 relabellings, {1, 2} against {3, 4} and its
    # mirror are as far apart as the observed split (|1.5 - 3.5| = 2): p = 2 / 6.
    assert permutation_p(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 2 / 6
    # 8 a side and every a below every b: only the observed split and its mirror are extreme.
    low, high = np.arange(8.0), np.arange(8.0) + 100
    assert permutation_p(low, high) == 2 / len(list(itertools.combinations(range(16), 8)))


def test_equal_samples_are_never_rejected_and_the_p_value_is_symmetric():
    rng = np.random.default_rng(3)
    a = rng.normal(size=5)
    assert permutation_p(a, a.copy()) == 1.0
    b = rng.normal(size=5) + 0.5
    assert permutation_p(a, b) == permutation_p(b, a)


def test_large_samples_are_drawn_and_a_clear_shift_is_rejected():
    # 20 a side (more than 16 pooled) takes the random relabellings: a shift of 3 standard
    # deviations is never matched, no shift gives a p-value far from 0.
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=20), rng.normal(size=20)
    assert permutation_p(a, b + 3.0, draws=2000) == 0.0
    p_same = permutation_p(a, b, draws=2000)
    assert 0.05 < p_same <= 1.0
