"""Aggregates: values checked against textbook tables and the standard library."""

from __future__ import annotations

import statistics
from decimal import Decimal, localcontext

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.batch.aggregate import (
    aggregate,
    summarize,
    summarize_proportion,
    t_quantile_975,
    wilson_interval,
)
from twin.batch.testing import fake_rollout


@pytest.mark.parametrize(
    # two-sided 95 % Student-t critical values from standard tables
    ("df", "t"),
    [
        (1, 12.706),
        (2, 4.303),
        (5, 2.571),
        (10, 2.228),
        (30, 2.042),
        (40, 2.021),
        (60, 2.000),
        (120, 1.980),
        (10**6, 1.960),
    ],
)
def test_t_quantiles_match_the_table(df, t):
    assert t_quantile_975(df) == pytest.approx(t, abs=1.5e-3)


@settings(max_examples=50)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=2, max_size=60))
def test_mean_std_and_interval_agree_with_statistics(xs):
    s = summarize(xs)
    assert s["n"] == len(xs)
    assert s["mean"] == pytest.approx(statistics.fmean(xs), rel=1e-9, abs=1e-6)
    assert s["std"] == pytest.approx(statistics.stdev(xs), rel=1e-7, abs=1e-6)
    lo, hi = s["ci95"]
    assert lo <= s["mean"] <= hi


def test_small_samples():
    assert summarize([]) == {"n": 0, "mean": None, "std": None, "ci95": None}
    assert summarize([2.5]) == {"n": 1, "mean": 2.5, "std": 0.0, "ci95": None}
    s = summarize([1.0, 3.0])  # mean 2, s = sqrt(2), half = 12.706 * sqrt(2) / sqrt(2)
    assert s["ci95"] == pytest.approx([2 - 12.706, 2 + 12.706])


@pytest.mark.parametrize(
    # Wilson score intervals (95 %) from Newcombe 1998, Table I, and hand computation
    ("k", "n", "lo", "hi"),
    [
        (4, 10, 0.1682, 0.6873),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (81, 263, 0.2553, 0.3662),
    ],
)
def test_success_rate_gets_the_wilson_interval(k, n, lo, hi):
    s = summarize_proportion([True] * k + [False] * (n - k))
    assert s["mean"] == pytest.approx(k / n)
    assert s["ci95"] == pytest.approx([lo, hi], abs=2e-4)


def test_aggregate_groups_by_strategy_and_parameter_set():
    rows = []
    for strategy in ("herd", "direct"):
        for k in (3, 5):
            for seed in range(4):
                row = fake_rollout(seed, strategy, 80, {})
                row["params"] = {"k": k}
                rows.append(row)
    failures = [{"strategy": "herd", "params": {"k": 3}, "error": "x"}]
    agg = aggregate(rows, failures, single_set=False)
    assert list(agg) == ["herd[k=3]", "herd[k=5]", "direct[k=3]", "direct[k=5]"]
    herd3 = agg["herd[k=3]"]
    assert herd3["episodes"] == 4 and herd3["failed"] == 1 and herd3["params"] == {"k": 3}
    mine = [
        r["cohesion"]["mean"] for r in rows if r["strategy"] == "herd" and r["params"]["k"] == 3
    ]
    assert herd3["cohesiveness"]["mean"] == pytest.approx(statistics.fmean(mine))
    assert herd3["density"]["n"] == 4 and herd3["regularity"]["n"] == 4
    single = aggregate([r for r in rows if r["params"]["k"] == 3], single_set=True)
    assert list(single) == ["herd", "direct"]


def test_missing_fields_are_skipped_not_crashed():
    agg = aggregate([{"strategy": "herd", "params": {}, "success": True, "cohesion": None}])
    assert agg["herd"]["success_rate"]["mean"] == 1.0
    assert agg["herd"]["cohesiveness"]["n"] == 0


def _wilson_roots(k: int, n: int) -> tuple[Decimal, Decimal]:
    """The Wilson bounds as the roots of ``n (k/n - p)^2 = z^2 p (1 - p)`` in p, solved with
    the quadratic formula in 50-digit decimals (independent of the code under test)."""
    with localcontext() as ctx:
        ctx.prec = 50
        z2 = Decimal("1.959963984540054") ** 2
        N, K = Decimal(n), Decimal(k)
        a, b, c = N + z2, -(2 * K + z2), K * K / N
        root = (b * b - 4 * a * c).sqrt()
        return (-b - root) / (2 * a), (-b + root) / (2 * a)


@settings(max_examples=300)
@given(st.integers(1, 10**6).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_contains_its_estimate_and_solves_the_score_equation(kn):
    k, n = kn
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    rlo, rhi = _wilson_roots(k, n)
    assert lo == pytest.approx(float(rlo), abs=1e-12)
    assert hi == pytest.approx(float(rhi), abs=1e-12)


@pytest.mark.parametrize("n", [1, 2, 10, 13, 20, 263, 10**5])
def test_all_or_no_successes_end_exactly_at_one_or_zero(n):
    """The defect: 10/10 and 13/13 ended at 0.9999999999999999, below the mean 1.0."""
    full = summarize_proportion([True] * n)
    assert full["mean"] == 1.0 and full["ci95"][1] == 1.0
    none = summarize_proportion([False] * n)
    assert none["mean"] == 0.0 and none["ci95"][0] == 0.0


@pytest.mark.parametrize(("k", "n"), [(-1, 3), (4, 3), (0, 0)])
def test_wilson_interval_refuses_impossible_counts(k, n):
    with pytest.raises(ValueError):
        wilson_interval(k, n)
