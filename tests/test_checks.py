"""The one validation helper for numbers (lrpg._checks)."""

from __future__ import annotations

import numpy as np
import pytest

from lrpg._checks import (
    NONNEGATIVE,
    POSITIVE,
    UNIT_INTERVAL,
    Bounds,
    check_nonnegative_int,
    check_number,
    check_positive,
    check_positive_int,
    matches_type,
)


@pytest.mark.parametrize(
    ("value", "bounds", "message"),
    [
        (-1, POSITIVE, "x must be a finite number > 0, got -1"),
        (float("nan"), NONNEGATIVE, "x must be a finite number >= 0, got nan"),
        (1.5, UNIT_INTERVAL, r"x must be a finite number in \[0, 1\], got 1.5"),
        (True, NONNEGATIVE, "x must be a finite number >= 0, got True"),
        ("1", NONNEGATIVE, "x must be a finite number >= 0, got '1'"),
        (0, Bounds(low=0, high=1, low_open=True), r"x must be a finite number in \(0, 1\], got 0"),
        (2.0, Bounds(low=1, integer=True), "x must be an integer >= 1, got 2.0"),
    ],
)
def test_messages_name_the_argument_the_expectation_and_the_value(value, bounds, message) -> None:
    with pytest.raises(ValueError, match=message):
        check_number("x", value, bounds)


def test_accepted_values_come_back_as_python_numbers() -> None:
    assert check_number("x", np.float32(0.5), UNIT_INTERVAL) == 0.5
    assert type(check_positive_int("n", np.int64(3))) is int
    assert check_nonnegative_int("seed", 0) == 0
    assert check_positive("eps", np.array(2.0)) == 2.0  # converted by float()
    with pytest.raises(ValueError, match="n must be an integer >= 1, got 0"):
        check_positive_int("n", 0)
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got -1"):
        check_nonnegative_int("seed", -1)


def test_bool_matches_only_where_named() -> None:
    assert not matches_type(True, (int, float))
    assert matches_type(True, (bool,))
    assert matches_type(3, (int,))
