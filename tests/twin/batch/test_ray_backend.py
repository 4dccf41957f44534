"""The Ray backend on a local Ray instance: same results as local workers, same guarantees.

Skipped when Ray is not installed (it is an optional extra: ``pip install 'sheepdog[ray]'``).
"""

from __future__ import annotations

import pytest

from twin.batch import JobSpec

ray = pytest.importorskip("ray")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]
FAKE = "twin.batch.testing:fake_rollout"


@pytest.fixture(scope="module", autouse=True)
def _ray_session():
    yield
    if ray.is_initialized():
        ray.shutdown()


def _strip(eps):
    return [{k: v for k, v in e.items() if k != "wall_time_s"} for e in eps]


def test_ray_and_local_backends_give_identical_results(make_engine, tmp_path):
    spec = JobSpec(
        seeds=(0, 6), strategies=("herd", "direct"), task=FAKE, params={"work_iters": [1000]}
    )
    local = make_engine(workers=2, store=tmp_path / "local.sqlite")
    a = local.run(local.submit(spec).id, timeout_s=120)
    remote = make_engine(backend="ray", ray_num_cpus=2, store=tmp_path / "ray.sqlite")
    info = remote.submit(spec)
    b = remote.run(info.id, timeout_s=240)
    assert b.status == "completed" and b.done == 12
    assert _strip(a.results["episodes"]) == _strip(b.results["episodes"])
    assert remote.metrics()["rollouts_done"] == 12
    assert remote.run(info.id, timeout_s=60).done == 12  # exactly once, nothing re-run


def test_ray_crashes_and_killed_workers_follow_the_store_rules(make_engine, tmp_path):
    engine = make_engine(backend="ray", ray_num_cpus=2, lease_s=5.0, heartbeat_s=0.5)
    crash = engine.submit(
        JobSpec(
            seeds=(0, 5),
            strategies=("herd",),
            particles=(20, 20),
            task="twin.batch.testing:crashing_rollout",
            params={"bad_seed": [2]},
        )
    )
    st = engine.run(crash.id, timeout_s=240)
    assert st.status == "partial" and st.failed == 1 and st.done == 4
    assert st.results["failures"][0]["attempts"] == 3
    assert "simulated physics blow-up" in st.results["failures"][0]["error"]
    kill = engine.submit(
        JobSpec(
            seeds=(0, 4),
            strategies=("herd",),
            particles=(20, 20),
            task="twin.batch.testing:kill_once_rollout",
            params={"kill_dir": [str(tmp_path)], "bad_seed": [1]},
        )
    )
    st = engine.run(kill.id, timeout_s=240)
    assert (tmp_path / "killed-s1-herd").exists()
    assert st.status == "completed" and st.done == 4 and st.retried == 1
