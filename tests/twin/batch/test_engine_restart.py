"""The engine process killed with -9 mid-job and started again on the same store."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.batch.store import JobStore

pytestmark = pytest.mark.timeout(180)


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


def _results(path: Path) -> dict[str, tuple[str, float]]:
    JobStore(path)  # creates the tables if the engine has not yet
    with sqlite3.connect(path) as db:
        rows = db.execute("SELECT task_id, row, finished FROM results WHERE job_id='job-k'")
        return {tid: (row, fin) for tid, row, fin in rows}


def _engine(store: Path) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "twin.batch.testing",
        str(store),
        "job-k",
        "0",
        "12",
        "--workers",
        "1",
        "--lease",
        "1.0",
        "--sleep",
        "0.25",
    ]
    return subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


def test_engine_killed_minus_nine_resumes_without_loss_or_duplicates(tmp_path):
    store = tmp_path / "jobs.sqlite"
    first = _engine(store)
    procs = [first]
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            if store.exists() and len(_results(store)) >= 3:
                break
            assert first.poll() is None, first.stderr.read().decode()
            time.sleep(0.05)
        workers = _children(first.pid)
        assert workers, "the engine should have spawned worker processes"
        os.kill(first.pid, signal.SIGKILL)
        first.wait(timeout=10)
        before = _results(store)
        assert 3 <= len(before) < 12
        # orphaned workers notice that their engine died and exit by themselves
        deadline = time.monotonic() + 20
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in workers)

        second = _engine(store)
        procs.append(second)
        assert second.wait(timeout=120) == 0, second.stderr.read().decode()
        after = _results(store)
        assert len(after) == 12  # every rollout, each exactly once (task_id is the key)
        for tid, value in before.items():
            assert after[tid] == value  # finished results untouched
        st = JobStore(store)
        assert st.job_ids() == ["job-k"]
        counts = st.counts("job-k")
        assert counts["done"] == 12 and counts["failed"] == 0
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
