"""A real two-node Ray cluster on this machine, a node killed mid-job: nothing lost or doubled.

The head (``ray start --head``, 1 CPU) and a second node (``ray start --address``, 2 CPUs) run
on 127.0.0.1 from a private temp dir; the driver is this test process. While small rollouts
(``twin.batch.testing.fake_rollout`` sleeping 0.4 s each) run, node 2's raylet and its workers
are SIGKILLed. The store must end with every task's result exactly once, each equal to an
independent call of the task function, and at least one task must have been run again.

Teardown never calls ``ray stop``: that kills every Ray process on the machine, other users'
too. It kills exactly the processes whose command line names this cluster's temp dir, and
their descendants (workers and agents rename themselves ``ray::...``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from twin.batch import JobSpec
from twin.batch.testing import fake_rollout

ray = pytest.importorskip("ray")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]
RAY_CLI = str(Path(sys.executable).with_name("ray"))
# Fast node-death detection by the GCS (defaults take ~30 s); read by `ray start --head`.
FAST_HEALTH = {
    "RAY_health_check_initial_delay_ms": "1000",
    "RAY_health_check_period_ms": "500",
    "RAY_health_check_timeout_ms": "1000",
    "RAY_health_check_failure_threshold": "3",
    "RAY_USAGE_STATS_ENABLED": "0",
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _processes() -> dict[int, tuple[int, str]]:
    """``{pid: (ppid, command line)}`` of every process, read from /proc."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        out[int(entry)] = (ppid, cmd)
    return out


def _tree(roots: set[int], procs: dict[int, tuple[int, str]]) -> set[int]:
    """``roots`` and all their descendants."""
    found, frontier = set(roots), set(roots)
    while frontier:
        frontier = {p for p, (pp, _) in procs.items() if pp in frontier} - found
        found |= frontier
    return found


def _kill(pids: set[int]) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)


@dataclass(frozen=True)
class Cluster:
    address: str
    temp_dir: Path
    node2_port: int

    def owned(self) -> set[int]:
        """This cluster's processes (command line names its temp dir) and their children."""
        procs = _processes()
        mine = {p for p, (_, cmd) in procs.items() if str(self.temp_dir) in cmd}
        return _tree(mine, procs) - {os.getpid()}

    def node2(self) -> set[int]:
        """Node 2's raylet and everything under it (its workers and agents)."""
        procs = _processes()
        flag = f"--node_manager_port={self.node2_port}"
        raylets = {
            p
            for p, (_, cmd) in procs.items()
            if str(self.temp_dir) in cmd and "raylet" in cmd and flag in cmd
        }
        return _tree(raylets, procs)


def _ray_start(args: list[str], env: dict[str, str]) -> None:
    done = subprocess.run(
        [RAY_CLI, "start", *args], env=env, capture_output=True, text=True, timeout=120
    )
    if done.returncode != 0:
        raise RuntimeError(f"ray start {args} failed:\n{done.stdout}\n{done.stderr}")


@pytest.fixture
def cluster():
    if ray.is_initialized():
        ray.shutdown()
    temp_dir = Path(tempfile.mkdtemp(prefix="sdray-", dir="/tmp"))  # short: socket paths
    port, node2_port = _free_port(), _free_port()
    env = dict(os.environ, **FAST_HEALTH)
    env.pop("RAY_ADDRESS", None)
    c = Cluster(f"127.0.0.1:{port}", temp_dir, node2_port)
    common = ["--node-ip-address=127.0.0.1", f"--temp-dir={temp_dir}", "--disable-usage-stats"]
    common.append("--object-store-memory=78643200")  # 75 MiB per node: the machine is shared
    try:
        _ray_start(
            [
                "--head",
                f"--port={port}",
                "--num-cpus=1",
                "--include-dashboard=false",
                f"--dashboard-port={_free_port()}",
                *common,
            ],
            env,
        )
        _ray_start(
            [
                f"--address={c.address}",
                "--num-cpus=2",
                f"--node-manager-port={node2_port}",
                *common,
            ],
            env,
        )
        yield c
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for _ in range(3):  # a dying raylet may still fork; sweep until nothing is left
            pids = c.owned()
            if not pids:
                break
            _kill(pids)
            time.sleep(0.5)
        leftover = c.owned()
        shutil.rmtree(temp_dir, ignore_errors=True)
        assert not leftover, f"ray processes left running: {sorted(leftover)}"


def test_two_node_cluster_loses_a_node_mid_job_and_keeps_every_result_once(
    cluster, make_engine, tmp_path
):
    calls = tmp_path / "calls"
    calls.mkdir()
    spec = JobSpec(
        seeds=(0, 12),
        strategies=("herd",),
        particles=(40, 60),
        task="twin.batch.testing:fake_rollout",
        params={"sleep_s": [0.4], "calls_dir": [str(calls)]},
        job_id="two-node",
    )
    engine = make_engine(backend="ray", ray_address=cluster.address, lease_s=10.0, heartbeat_s=1.0)
    engine.submit(spec)
    ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
    assert len([n for n in ray.nodes() if n["Alive"]]) == 2
    assert ray.cluster_resources()["CPU"] == 3

    victims: set[int] = set()

    def kill_node2() -> None:  # as soon as a rollout runs in one of node 2's workers
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            node2 = cluster.node2()
            if any(int(f.name.split("-")[2]) in node2 for f in calls.iterdir()):
                victims.update(node2)
                _kill(victims)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_node2, daemon=True)
    killer.start()
    st = engine.run("two-node", timeout_s=240)
    killer.join(timeout=5)

    assert victims, "node 2's raylet was not found"
    assert st.status == "completed" and st.done == 12 and st.failed == 0
    ran_on_node2 = [f for f in calls.iterdir() if int(f.name.split("-")[2]) in victims]
    assert ran_on_node2, "no rollout ran on node 2 before it was killed"
    assert st.retried >= 1  # a rollout on the killed node was run again
    # nothing lost, nothing twice: one stored row per task, each the task function's own
    with contextlib.closing(sqlite3.connect(engine.store.path)) as db:
        stored = db.execute(
            "SELECT t.seed, t.particles, count(r.task_id) FROM tasks t LEFT JOIN results r "
            "ON r.job_id=t.job_id AND r.task_id=t.task_id WHERE t.job_id=? GROUP BY t.task_id",
            ("two-node",),
        ).fetchall()
    assert sorted(s for s, _, _ in stored) == list(range(12))
    assert all(n == 1 for _, _, n in stored)
    rows = {r["seed"]: r for r in st.results["episodes"]}
    for seed, particles, _ in stored:
        want = fake_rollout(seed, "herd", particles, {"sleep_s": 0})
        got = rows[seed]
        for key in ("particles_in_box", "actions", "cohesion", "success"):
            assert got[key] == want[key]
    assert len(list(calls.iterdir())) > 12  # the killed attempts ran, their rows were not kept
