"""The report row's cohesion figures follow the spec's definitions (hand-computed here)."""

import math

import pytest

from twin.episode import ActionRecord, EpisodeConfig, ObservationRecord, report_row


def obs(t, on_table, in_box, coh, clusters=1):
    return ObservationRecord(t, on_table, in_box, on_table, clusters, on_table, coh, 1.0, coh, 0.1)


OBSERVATIONS = [
    obs(0.0, 100, 0, 0.40, clusters=3),
    obs(1.0, 80, 20, 0.60),
    obs(2.0, 50, 50, 0.80, clusters=2),  # still herding phase: in_box * 2 <= total
    obs(3.0, 30, 70, 0.90),
    obs(4.0, 10, 90, 0.50),  # last with >= 10 on the table
    obs(5.0, 4, 96, 0.95),
]


def test_cohesion_summary_follows_spec_definitions():
    row = report_row(
        EpisodeConfig(seed=3, strategy="herd", particles=100),
        OBSERVATIONS,
        [ActionRecord("grasp", "left", "", "rules", 0.0, 100, 0)],
        particles_total=100,
        particles_in_box=96,
        sim_time_s=5.0,
        wall_time_s=1.0,
        layout="blob",
        stop_reason="budget: actions",
    )
    c = row["cohesion"]
    assert c["initial"] == pytest.approx(0.40)
    assert c["mean"] == pytest.approx((0.40 + 0.60 + 0.80) / 3)
    assert c["min"] == pytest.approx(0.40)
    assert c["peak"] == pytest.approx(0.95)
    assert c["final"] == pytest.approx(0.50)
    assert row["clusters_max"] == 3
    assert row["success"] is False
    assert row["actions"] == 1
    assert row["cohesion_trace"] == [0.4, 0.6, 0.8, 0.9, 0.5, 0.95]
    for key in ("seed", "strategy", "particles_total", "particles_in_box", "sim_time_s",
                "wall_time_s", "action_trace"):  # fmt: skip
        assert key in row


def test_nan_observations_are_skipped_not_propagated():
    nan = float("nan")
    records = [ObservationRecord(0.0, 5, 0, 0, 0, 0, nan, nan, nan, nan)]
    row = report_row(
        EpisodeConfig(), records, [], particles_total=5, particles_in_box=0,
        sim_time_s=0.0, wall_time_s=0.0, layout="blob", stop_reason="done",
    )  # fmt: skip
    assert row["cohesion"]["mean"] is None
    assert row["cohesion_trace"] == [None]
    assert not any(isinstance(v, float) and math.isnan(v) for v in row["cohesion"].values())


def test_push_efficiency():
    a = ActionRecord("push", "left", "", "rules", 2.0, 40, 10)
    assert a.push_efficiency == pytest.approx(0.25)
    assert ActionRecord("push", "left", "", "rules", 2.0, 0, 0).push_efficiency == 0.0
