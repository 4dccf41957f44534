"""Aggregates: values checked against textbook tables and the standard library."""

from __future__ import annotations

import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.batch.aggregate import aggregate, summarize, summarize_proportion, t_quantile_975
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
