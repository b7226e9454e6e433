"""Tests of the PB-LRL bookkeeping (eq. 1, Appendix C): exact arithmetic on hand-fed K1 sequences."""

from __future__ import annotations

import pickle

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lrpg.lexicographic import LexicographicConfig, LexicographicState, multiplier_step


def test_defaults() -> None:
    c = LexicographicConfig()
    # the paper's betas and tolerance; eta and the window suit a K1 that is a return
    assert (c.beta1, c.beta2, c.eta, c.tolerance, c.window) == (2.0, 1.0, 1.0, 0.01, 5)
    assert c.warmup_fraction == pytest.approx(1 / 3)
    assert (c.k1_estimate, c.reference, c.violation_scale, c.weighting) == (
        "return",
        "best",
        "reference",
        "normalised",
    )


def test_authors_code_settings() -> None:
    c = LexicographicConfig.authors_code(tolerance=0.05)
    assert (c.eta, c.window, c.tolerance) == (0.002, 25, 0.05)
    assert (c.k1_estimate, c.reference, c.violation_scale) == ("surrogate", "mean", "none")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"beta1": -1.0}, "beta1"),
        ({"beta2": float("nan")}, "beta2"),
        ({"eta": -0.1}, "eta"),
        ({"tolerance": -0.01}, "tolerance"),
        ({"beta1": 0.0, "beta2": 0.0}, "beta1 \\+ beta2"),
        ({"window": 0}, "window"),
        ({"window": 2.5}, "window"),
        ({"warmup_fraction": 1.5}, "warmup_fraction"),
        ({"k1_estimate": "value"}, "k1_estimate"),
        ({"reference": "last"}, "reference"),
        ({"violation_scale": "std"}, "violation_scale"),
        ({"weighting": "sum"}, "weighting"),
    ],
)
def test_config_validation_names_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LexicographicConfig(**kwargs)


def test_from_value() -> None:
    assert LexicographicConfig.from_value(None) == LexicographicConfig()
    assert LexicographicConfig.from_value({"eta": 0.5}).eta == 0.5
    c = LexicographicConfig(window=3)
    assert LexicographicConfig.from_value(c) is c
    with pytest.raises(ValueError, match="unknown keys \\['etta'\\]"):
        LexicographicConfig.from_value({"etta": 0.5})
    with pytest.raises(ValueError, match="lexicographic must be"):
        LexicographicConfig.from_value(3)  # type: ignore[arg-type]


def test_hand_fed_sequence_exact() -> None:
    # eta = 1/2, tau = 1/2, window = 2: every number below is exact in binary floating point.
    s = LexicographicState(LexicographicConfig(eta=0.5, tolerance=0.5, window=2))
    expected = [
        # (k1, lambda after, k1_hat after)
        (4.0, 0.0, 4.0),  # no reference yet: k1_hat <- K1
        (4.0, 0.0, 4.0),  # threshold 2 < 4: v = -1/2, stays at 0 (projection)
        (1.0, 0.125, 4.0),  # v = (2 - 1) / 4: +0.5 * 0.25; the reference does not fall
        (1.0, 0.25, 4.0),
        (0.0, 0.5, 4.0),  # v = (2 - 0) / 4
        (8.0, 0.0, 4.0),  # v = -6/4, clipped to -1: -0.5, then projected onto lambda >= 0
        (8.0, 0.0, 8.0),  # the mean of the last two estimates is 8: the reference rises
    ]
    for k1, lam, k1_hat in expected:
        assert s.step(k1) == lam
        assert s.lam == lam
        assert s.k1_hat == k1_hat
    assert s.n_updates == 6


def test_authors_code_sequence_exact() -> None:
    # reference = moving mean, violation in K1's units: eq. 1 as the authors' code runs it
    config = LexicographicConfig(
        eta=0.5, tolerance=0.5, window=2, reference="mean", violation_scale="none"
    )
    s = LexicographicState(config)
    expected = [
        (4.0, 0.0, 4.0),  # no reference yet
        (4.0, 0.0, 4.0),  # threshold 2 < 4: stays at 0 (projection)
        (1.0, 0.5, 2.5),  # threshold 2 > 1: +0.5 * (2 - 1)
        (1.0, 0.625, 1.0),  # k1_hat 2.5, threshold 1.25: +0.5 * 0.25
        (1.0, 0.375, 1.0),  # k1_hat 1, threshold 0.5: -0.5 * 0.5
        (1.0, 0.125, 1.0),
        (1.0, 0.0, 1.0),  # projected onto lambda >= 0
    ]
    for k1, lam, k1_hat in expected:
        assert s.step(k1) == lam
        assert s.k1_hat == k1_hat
    assert s.n_updates == 6


@pytest.mark.parametrize("unit", [1e-3, 1.0, 250.0, 1e5])
def test_a_sustained_violation_raises_lambda_to_order_one_whatever_the_units(unit: float) -> None:
    # reference 10 units; K1 then stays 20% below it (the tolerance is 1%): v = 0.19 per step
    s = LexicographicState(LexicographicConfig(window=1))
    s.step(10.0 * unit, active=False)
    for _ in range(10):
        s.step(8.0 * unit)
    assert s.lam == pytest.approx(10 * 0.19)
    assert s.k1_hat == 10.0 * unit  # the reference did not follow K1 down
    # slack: back at the reference, with a 30% tolerance the constraint is slack by 0.3 per step
    s.config.tolerance = 0.3
    steps = 0
    while s.lam > 0.0:
        s.step(10.0 * unit)
        steps += 1
    assert steps == 7  # 1.9 / 0.3 = 6.33: back to exactly 0 after 7 steps


def test_violation_scaling_and_clipping() -> None:
    s = LexicographicState(LexicographicConfig(tolerance=0.0, window=1))
    assert s.violation(1.0) is None  # no reference yet
    s.observe_k1(-2.0)
    assert s.violation(-3.0) == 0.5  # (-2 - (-3)) / |-2|
    assert s.violation(-100.0) == 1.0  # clipped
    assert s.violation(100.0) == -1.0
    z = LexicographicState(LexicographicConfig(tolerance=0.0, window=1))
    z.observe_k1(0.0)
    assert z.violation(-0.25) == 0.25  # a zero reference counts as 1
    raw = LexicographicState(LexicographicConfig(tolerance=0.0, window=1, violation_scale="none"))
    raw.observe_k1(-2.0)
    assert raw.violation(-100.0) == 98.0


def test_multiplier_step_is_eq_1() -> None:
    assert multiplier_step(0.5, 0.25, 2.0) == 1.0
    assert multiplier_step(0.5, -1.0, 2.0) == 0.0


def test_negative_k1_hat_threshold_is_a_relaxation() -> None:
    s = LexicographicState(LexicographicConfig(tolerance=0.5, window=4, reference="mean"))
    s.observe_k1(-4.0)
    assert s.threshold == -6.0  # below k1_hat, not above it as 0.5 * k1_hat would be
    s.observe_k1(4.0)
    assert s.k1_hat == 0.0 and s.threshold == 0.0


def test_inactive_steps_fill_the_window_only() -> None:
    s = LexicographicState(LexicographicConfig(window=3))
    for k1 in (5.0, 1.0, -3.0, 0.5):
        assert s.step(k1, active=False) == 0.0
    assert list(s.history) == [1.0, -3.0, 0.5]
    assert s.n_updates == 0
    assert s.k1_hat == 5.0  # the best smoothed K1 so far: the first estimate


def test_weights() -> None:
    s = LexicographicState(LexicographicConfig(weighting="paper"))
    assert s.weights() == (2.0, 1.0)
    s.lam = 1.0
    assert s.weights() == (3.0, 1.0)
    n = LexicographicState(LexicographicConfig(weighting="normalised"))
    assert n.weights() == (1.0, 0.5)
    n.lam = 2.0
    assert n.weights() == (1.0, 0.25)
    z = LexicographicState(LexicographicConfig(beta1=0.0, beta2=1.0))
    assert z.weights() == (0.0, 1.0)


def test_robust_active_warmup() -> None:
    s = LexicographicState(LexicographicConfig(warmup_fraction=0.25))
    assert not s.robust_active(250, 1000)
    assert s.robust_active(251, 1000)
    assert LexicographicState(LexicographicConfig(warmup_fraction=0.0)).robust_active(1, 10)
    assert not LexicographicState(LexicographicConfig(warmup_fraction=1.0)).robust_active(10, 10)
    with pytest.raises(ValueError, match="num_timesteps"):
        s.robust_active(-1, 10)


def test_state_dict_and_pickle_round_trip() -> None:
    s = LexicographicState(LexicographicConfig(eta=0.25, window=3, tolerance=0.0))
    for k1 in (3.0, 2.0, 1.0, 0.0):
        s.step(k1)
    copy = LexicographicState()
    copy.load_state_dict(s.state_dict())
    assert copy.state_dict() == s.state_dict()
    assert copy.config == s.config and copy.history.maxlen == 3
    clone = pickle.loads(pickle.dumps(s))
    assert clone.state_dict() == s.state_dict()
    with pytest.raises(ValueError, match="missing keys"):
        copy.load_state_dict({"lam": 1.0})
    with pytest.raises(ValueError, match="lam must be >= 0"):
        copy.load_state_dict({"lam": -1.0, "history": []})
    with pytest.raises(ValueError, match="k1 must be finite"):
        s.step(float("inf"))
    # a snapshot written before k1_hat was stored takes it from the window
    old = {"lam": 0.5, "history": [1.0, 3.0], "config": {"window": 3}}
    copy.load_state_dict(old)
    assert copy.k1_hat == 2.0 and copy.lam == 0.5


finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=1, max_size=60), st.floats(0.0, 0.5), st.integers(1, 10))
def test_lambda_is_never_negative_and_rises_exactly_when_below_threshold(
    values: list[float], tolerance: float, window: int
) -> None:
    s = LexicographicState(LexicographicConfig(eta=0.01, tolerance=tolerance, window=window))
    for k1 in values:
        before, threshold, k1_hat = s.lam, s.threshold, s.k1_hat
        s.step(k1)
        assert s.lam >= 0.0
        if k1_hat is not None:
            assert s.k1_hat >= k1_hat  # the reference never falls
        if threshold is not None and k1 < threshold:
            assert s.lam > before or s.lam == before + 0.01 * s.violation(k1)  # rises
        elif threshold is not None and before == 0.0:
            assert s.lam == 0.0


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=1, max_size=60), st.floats(0.0, 0.5), st.integers(1, 10))
def test_lambda_stays_zero_while_k1_does_not_decrease(
    values: list[float], tolerance: float, window: int
) -> None:
    s = LexicographicState(LexicographicConfig(eta=0.1, tolerance=tolerance, window=window))
    for k1 in sorted(values):
        s.step(k1)
        assert s.lam == 0.0


def test_module_doctests() -> None:
    import doctest

    import lrpg.lexicographic

    result = doctest.testmod(lrpg.lexicographic, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
