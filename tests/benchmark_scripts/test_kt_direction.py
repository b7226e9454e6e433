"""``benchmarks/kt_direction.py``, whose table (which K_T gradient makes a network policy robust)
docs/algorithms.md quotes: its K_T on a fixed batch of disturbed corridor cells, and one short
run of each of its three methods (PPO, LR-PPO with either gradient)."""

from __future__ import annotations

import math

import pytest
import torch as th
from kt_direction import corridor_model, k_t_on_fixed_batch, run


def test_k_t_of_a_policy_that_ignores_its_observation_is_zero():
    model = corridor_model("vanilla", seed=0)
    with th.no_grad():
        model.policy.action_net.weight.zero_()
    assert k_t_on_fixed_batch(model) == pytest.approx(0.0, abs=1e-7)


def test_k_t_on_the_fixed_batch_is_positive_and_the_same_every_time():
    model = corridor_model("vanilla", seed=0)
    first = k_t_on_fixed_batch(model)
    assert first > 0.0
    assert k_t_on_fixed_batch(model) == first


def test_each_method_trains_its_own_policy_and_reports_its_three_numbers():
    results = {
        method: run(method, seed=0, steps=512) for method in ("vanilla", "clean", "disturbed")
    }
    for result in results.values():
        assert set(result) == {"clean", "noisy", "k_t"}
        # A corridor episode returns 1/8 per move taken, so at most 1 and at least 0.
        assert 0.0 <= result["clean"] <= 1.0
        assert math.isclose(result["clean"] * 8, round(result["clean"] * 8))
        assert 0.0 <= result["noisy"] <= 1.0
        assert result["k_t"] >= 0.0
    # Same seed, same rollouts at first: only the robustness term and its gradient tell the three
    # apart, so three different K_T values mean each method reached its own update.
    assert len({result["k_t"] for result in results.values()}) == 3
