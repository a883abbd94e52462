"""Means with 95 % intervals and seed counts of an ordering."""

from __future__ import annotations

import pytest

from teamsim.report import verdict
from teamsim.stats import mean_ci, ordered, seeds_holding, t95


def test_the_interval_is_students_t_on_the_mean() -> None:
    mean, lo, hi = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    # sd = sqrt(2.5), t(4) = 2.776: half-width 2.776 * 1.5811 / sqrt(5) = 1.963
    assert mean == 3.0
    assert (lo, hi) == (pytest.approx(3.0 - 1.963, abs=1e-3), pytest.approx(3.0 + 1.963, abs=1e-3))


def test_one_value_has_no_interval_and_none_is_an_error() -> None:
    assert mean_ci([7.0]) == (7.0, None, None)
    with pytest.raises(ValueError, match="values"):
        mean_ci([])


def test_t_quantiles_fall_with_the_degrees_of_freedom() -> None:
    qs = [t95(df) for df in range(1, 200)]
    assert qs == sorted(qs, reverse=True)
    assert t95(9) == 2.262 and t95(1000) == 1.960
    assert t95(22) == t95(20), "between tabulated rows the larger quantile is taken"


def test_an_ordering_counts_only_the_seeds_that_hold_it() -> None:
    assert ordered([3.0, 2.0, 1.0]) and not ordered([3.0, 3.0, 1.0])
    assert not ordered([3.0, None, 1.0])
    assert seeds_holding([[3, 2, 1], [3, 1, 2], [5, 4, 3], [1, 2, 3]]) == 2


def test_a_verdict_needs_an_interval_that_excludes_zero() -> None:
    assert verdict("later", [10.0, 12.0, 11.0], 3, 3) == "holds"
    assert verdict("later", [-10.0, -12.0, -11.0], 3, 3) == "does not hold"
    assert verdict("later", [10.0, -12.0, 1.0], 3, 3) == "not resolved at this N"
    assert verdict("later", [10.0], 1, 1) == "not resolved at this N"
    assert verdict("completes", [], 3, 3) == "holds"
    assert verdict("completes", [], 2, 3) == "does not hold"


def test_the_seeds_a_claim_would_need_follow_its_mean_and_spread() -> None:
    from teamsim.report import seeds_needed

    # mean 10, sd 20: (1.96 * 20 / 10)^2 = 15.4, so 16 seeds
    diffs = [-10.0, 30.0, -10.0, 30.0, 10.0]
    assert seeds_needed(diffs) == 16
    assert seeds_needed([5.0, -5.0]) is None, "a mean of zero is never resolved"
    assert seeds_needed([5.0]) is None and seeds_needed([3.0, 3.0]) is None
