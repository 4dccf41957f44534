"""The engine end to end with local worker processes: nothing lost, nothing run twice."""

from __future__ import annotations

import time

import pytest

from twin.batch import BackendUnavailable, InvalidJobSpec, JobConflict, JobNotFound, JobSpec
from twin.batch.engine import TERMINAL
from twin.batch.worker import WorkerSettings

pytestmark = pytest.mark.timeout(120)
FAKE = "twin.batch.testing:fake_rollout"


def metrics_only(episodes):
    """Episode rows without wall time (the only field allowed to differ between runs)."""
    return [{k: v for k, v in e.items() if k != "wall_time_s"} for e in episodes]


def _spec(**kw):
    kw.setdefault("seeds", (0, 6))
    kw.setdefault("strategies", ("herd", "direct"))
    kw.setdefault("particles", (74, 140))
    kw.setdefault("task", FAKE)
    return JobSpec(**kw)


def test_a_job_runs_to_completion_with_results_and_progress(make_engine):
    engine = make_engine(workers=2)
    info = engine.submit(_spec())
    assert info.status == "queued"
    seen = []
    st = engine.run(info.id, progress=seen.append, timeout_s=60)
    assert st.status == "completed" and st.done == st.total == 12 and st.failed == 0
    assert st.rollouts_per_s > 0 and st.eta_s == 0.0
    assert seen[-1].results is not None and seen[-1].done == 12
    assert [s.done for s in seen] == sorted(s.done for s in seen)
    eps = st.results["episodes"]
    assert [(e["seed"], e["strategy"]) for e in eps] == [
        (s, k) for s in range(6) for k in ("herd", "direct")
    ]
    assert set(st.results["aggregates"]) == {"herd", "direct"}
    assert st.results["aggregates"]["herd"]["episodes"] == 6
    m = engine.metrics()
    assert m["rollouts_done"] == 12 and m["rollouts_failed"] == 0 and m["jobs"] == 1


def test_resubmitting_returns_the_same_job_and_runs_nothing_twice(make_engine, tmp_path):
    calls = tmp_path / "calls"
    calls.mkdir()
    engine = make_engine(workers=2)
    spec = _spec(job_id="exp-1", params={"calls_dir": [str(calls)]})
    first = engine.submit(spec)
    again = engine.submit(spec)
    assert again.id == first.id == "exp-1" and again.created == first.created
    engine.run("exp-1", timeout_s=60)
    assert engine.submit(spec).status == "completed"
    engine.run("exp-1", timeout_s=60)  # nothing left: returns at once
    keyed = _spec(idempotency_key="client-key-7", params={"calls_dir": [str(calls)]}, seeds=(6, 8))
    k1 = engine.submit(keyed)
    assert engine.submit(keyed).id == k1.id
    engine.run(k1.id, timeout_s=60)
    names = sorted(p.name.rsplit("-", 2)[0] for p in calls.iterdir())
    assert names == sorted(f"s{s}-{k}" for s in range(8) for k in ("herd", "direct"))
    assert engine.metrics()["rollouts_done"] == 16
    with pytest.raises(JobConflict, match="exp-1"):
        engine.submit(_spec(job_id="exp-1", seeds=(0, 7)))


def test_a_rollout_crashing_every_time_fails_after_three_attempts(make_engine):
    engine = make_engine(workers=2)
    info = engine.submit(
        _spec(task="twin.batch.testing:crashing_rollout", params={"bad_seed": [3]})
    )
    st = engine.run(info.id, timeout_s=60)
    assert st.status == "partial"
    assert st.failed == 2 and st.done == 10  # seed 3 under both strategies
    fails = st.results["failures"]
    assert {f["task_id"].split("-p")[0] for f in fails} == {"s3-herd", "s3-direct"}
    for f in fails:
        assert f["attempts"] == 3
        assert "RuntimeError: simulated physics blow-up at seed 3" in f["error"]
    assert st.retried == 4
    assert st.results["aggregates"]["herd"]["failed"] == 1
    assert st.results["aggregates"]["herd"]["episodes"] == 5
    assert engine.metrics()["rollouts_failed"] == 2


def test_a_job_where_everything_fails_is_failed(make_engine):
    engine = make_engine(workers=1, max_attempts=1)
    info = engine.submit(
        _spec(seeds=(3, 4), strategies=("herd",), task="twin.batch.testing:crashing_rollout")
    )
    assert engine.run(info.id, timeout_s=60).status == "failed"


def test_a_worker_sigkilled_mid_rollout_is_replaced_and_its_task_retried(make_engine, tmp_path):
    engine = make_engine(workers=1, lease_s=1.0, heartbeat_s=0.2)
    info = engine.submit(
        _spec(
            task="twin.batch.testing:kill_once_rollout",
            params={"kill_dir": [str(tmp_path)], "bad_seed": [1]},
        )
    )
    st = engine.run(info.id, timeout_s=90)
    assert (tmp_path / "killed-s1-herd").exists() and (tmp_path / "killed-s1-direct").exists()
    assert st.status == "completed" and st.done == 12 and st.failed == 0
    assert st.retried == 2  # exactly the two killed attempts
    assert len({e["task_id"] for e in st.results["episodes"]}) == 12


def test_one_and_two_workers_and_a_rerun_give_identical_metrics(make_engine, tmp_path):
    spec = dict(seeds=(0, 8), strategies=("herd", "direct"), params={"work_iters": [2000, 5000]})
    runs = []
    for i, workers in enumerate((1, 2, 2)):
        engine = make_engine(workers=workers, store=tmp_path / f"s{i}.sqlite")
        info = engine.submit(_spec(**spec))
        runs.append(engine.run(info.id, timeout_s=90).results)
    assert metrics_only(runs[0]["episodes"]) == metrics_only(runs[1]["episodes"])
    assert metrics_only(runs[1]["episodes"]) == metrics_only(runs[2]["episodes"])
    for key in runs[0]["aggregates"]:
        a, b = runs[0]["aggregates"][key], runs[1]["aggregates"][key]
        assert {k: v for k, v in a.items() if k != "wall_time_s"} == {
            k: v for k, v in b.items() if k != "wall_time_s"
        }


def test_background_service_mode_runs_jobs_and_cancels(make_engine):
    engine = make_engine(workers=2)
    engine.start()
    quick = engine.submit(_spec(seeds=(0, 3)))
    slow = engine.submit(
        _spec(seeds=(0, 40), task="twin.batch.testing:sleepy_rollout", params={"sleep_s": [0.2]})
    )
    assert engine.run(quick.id, timeout_s=60).status == "completed"
    deadline = time.monotonic() + 30
    while engine.status(slow.id).done < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    st = engine.cancel(slow.id)
    assert st.status in ("cancelled", "running")
    final = engine.run(slow.id, timeout_s=30)
    assert final.status == "cancelled"
    assert 2 <= final.done < final.total
    assert len(final.results["episodes"]) == final.done
    engine.stop()
    assert engine.status(slow.id).status == "cancelled"


def test_status_while_running_has_rate_and_eta(make_engine):
    engine = make_engine(workers=1)
    engine.start()
    info = engine.submit(
        _spec(
            seeds=(0, 25),
            strategies=("herd",),
            task="twin.batch.testing:sleepy_rollout",
            params={"sleep_s": [0.1]},
        )
    )
    deadline = time.monotonic() + 30
    st = engine.status(info.id)
    while st.done < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
        st = engine.status(info.id)
    assert st.status == "running" and st.results is None
    assert st.rollouts_per_s > 0 and st.eta_s is not None and st.eta_s > 0
    assert engine.run(info.id, timeout_s=60).status in TERMINAL


def test_bad_requests_raise_specific_errors(make_engine):
    engine = make_engine()
    with pytest.raises(JobNotFound, match="nope"):
        engine.status("nope")
    with pytest.raises(JobNotFound):
        engine.run("nope")
    with pytest.raises(InvalidJobSpec, match="cannot be found"):
        engine.submit(_spec(task="no_such_module_xyz:run"))
    with pytest.raises(InvalidJobSpec, match="JobSpec"):
        engine.submit({"seeds": [0, 2]})
    with pytest.raises(InvalidJobSpec, match="backend"):
        make_engine(backend="slurm")
    with pytest.raises(InvalidJobSpec, match="workers"):
        make_engine(workers=0)
    with pytest.raises(InvalidJobSpec, match="lease_s"):
        WorkerSettings(lease_s=0)


def test_a_task_function_that_is_missing_fails_the_rollouts_cleanly(make_engine):
    engine = make_engine(max_attempts=1, check_task=False)
    info = engine.submit(
        _spec(seeds=(0, 2), strategies=("herd",), task="twin.batch.testing:no_such_function")
    )
    st = engine.run(info.id, timeout_s=60)
    assert st.status == "failed"
    assert "no callable 'no_such_function'" in st.results["failures"][0]["error"]


def test_ray_backend_without_ray_installed_is_reported(make_engine, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    engine = make_engine(backend="ray")
    info = engine.submit(_spec(seeds=(0, 1)))
    with pytest.raises(BackendUnavailable, match="pip install 'sheepdog\\[ray\\]'"):
        engine.run(info.id, timeout_s=30)
    assert engine.status(info.id).status == "queued"


def test_a_hung_rollout_times_out_and_the_job_still_finishes(make_engine):
    engine = make_engine(workers=1, max_attempts=2, task_timeout_s=0.6, heartbeat_s=0.1)
    info = engine.submit(
        _spec(
            seeds=(0, 2),
            strategies=("herd",),
            task="twin.batch.testing:sleepy_rollout",
            params={"sleep_s": [30.0]},
        )
    )
    st = engine.run(info.id, timeout_s=60)
    assert st.status == "failed" and st.failed == 2
    for f in st.results["failures"]:
        assert f["attempts"] == 2 and "task_timeout_s=0.6" in f["error"]
