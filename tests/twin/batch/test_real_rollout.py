"""Two real short twin episodes (``twin.rollout:run_episode``) through the engine."""

from __future__ import annotations

import pytest

from twin.batch import JobSpec

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_two_short_real_episodes_run_through_the_engine(make_engine, spec_report_fields):
    pytest.importorskip("pybullet")
    engine = make_engine(workers=2, lease_s=60.0)
    spec = JobSpec(
        seeds=(0, 1), strategies=("herd", "direct"), particles=(74, 74), params={"max_actions": [2]}
    )
    assert spec.task == "twin.rollout:run_episode"
    st = engine.run(engine.submit(spec).id, timeout_s=540)
    assert st.status == "completed", st.results["failures"]
    eps = st.results["episodes"]
    assert [(e["seed"], e["strategy"]) for e in eps] == [(0, "herd"), (0, "direct")]
    for e in eps:
        for key in spec_report_fields:
            assert key in e
        assert e["particles_total"] == 74 and 1 <= e["actions"] <= 2
        assert set(e["cohesion"]) >= {"initial", "final", "mean", "min", "peak"}
    herd = st.results["aggregates"]["herd"]
    assert herd["episodes"] == 1
    assert herd["cohesiveness"]["n"] == 1 and 0 < herd["cohesiveness"]["mean"] <= 1
    assert herd["density"]["n"] == 1 and herd["regularity"]["n"] == 1
