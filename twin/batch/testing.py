"""Small task functions for tests and benchmarks of the engine (no PyBullet).

Each has the rollout signature ``fn(seed, strategy, particles, params) -> row`` and returns a
row with the spec's report fields, deterministic in (seed, strategy, particles, work params)
and independent of ``PYTHONHASHSEED``. Optional ``params``:

- ``work_iters``: CPU-bound busy loop of that many iterations (benchmarks);
- ``sleep_s``: sleep before returning;
- ``calls_dir``: write one file per call there (to count executions);
- ``kill_dir`` (:func:`kill_once_rollout`): marker folder of the SIGKILL-once behaviour;
- ``bad_seed`` (:func:`crashing_rollout`, :func:`kill_once_rollout`): the seed affected.

``python -m twin.batch.testing STORE JOB_ID A B`` runs one job in an engine (the
kill-the-engine test starts it as a subprocess).
"""

from __future__ import annotations

import argparse
import os
import signal
import time
import uuid
import zlib
from pathlib import Path
from typing import Any

import numpy as np


def _busy(iters: int) -> int:
    acc = 0
    for i in range(iters):
        acc = (acc * 31 + i) % 1_000_003
    return acc


def fake_rollout(seed: int, strategy: str, particles: int, params: dict) -> dict[str, Any]:
    """A deterministic stand-in for ``twin.rollout.run_episode``."""
    t0 = time.perf_counter()
    if params.get("calls_dir"):
        name = f"s{seed}-{strategy}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        (Path(params["calls_dir"]) / name).touch()
    checksum = _busy(int(params.get("work_iters", 0)))
    if params.get("sleep_s"):
        time.sleep(float(params["sleep_s"]))
    rng = np.random.default_rng([seed, zlib.crc32(strategy.encode()), particles, checksum])
    in_box = max(0, particles - int(rng.integers(0, 3)))
    actions = int(rng.integers(5, 30))
    trace = [float(x) for x in rng.uniform(0.4, 0.9, size=actions)]
    half = max(1, actions // 2)
    return {
        "seed": seed,
        "strategy": strategy,
        "particles_total": particles,
        "particles_in_box": in_box,
        "success": in_box == particles,
        "actions": actions,
        "sim_time_s": 2.5 * actions,
        "wall_time_s": time.perf_counter() - t0,
        "cohesion": {
            "initial": trace[0],
            "final": trace[-1],
            "mean": float(np.mean(trace[:half])),
            "min": float(np.min(trace[:half])),
            "peak": float(np.max(trace)),
            "density_mean": float(rng.uniform(0.5, 0.8)),
            "regularity_mean": float(rng.uniform(0.8, 1.0)),
        },
        "clusters_max": int(rng.integers(1, 4)),
        "cohesion_trace": trace,
        "action_trace": [
            {"action": "herd", "arm": ("left", "right")[i % 2]} for i in range(actions)
        ],
    }


def crashing_rollout(seed: int, strategy: str, particles: int, params: dict) -> dict[str, Any]:
    """Raises every time for ``params["bad_seed"]`` (default 3); else :func:`fake_rollout`."""
    if seed == int(params.get("bad_seed", 3)):
        raise RuntimeError(f"simulated physics blow-up at seed {seed}")
    return fake_rollout(seed, strategy, particles, params)


def kill_once_rollout(seed: int, strategy: str, particles: int, params: dict) -> dict[str, Any]:
    """SIGKILLs its own process on the first attempt of ``bad_seed`` (a marker file in
    ``params["kill_dir"]`` remembers it), as a segfault or OOM kill would."""
    if seed == int(params.get("bad_seed", 1)):
        marker = Path(params["kill_dir"]) / f"killed-s{seed}-{strategy}"
        if not marker.exists():
            marker.touch()
            os.kill(os.getpid(), signal.SIGKILL)
    return fake_rollout(seed, strategy, particles, params)


def succeeding_rollout(seed: int, strategy: str, particles: int, params: dict) -> dict[str, Any]:
    """:func:`fake_rollout` with every particle delivered: every episode is a success."""
    row = fake_rollout(seed, strategy, particles, params)
    return dict(row, particles_in_box=particles, success=True)


def sleepy_rollout(seed: int, strategy: str, particles: int, params: dict) -> dict[str, Any]:
    """:func:`fake_rollout` after sleeping ``params["sleep_s"]`` (default 0.3 s)."""
    return fake_rollout(seed, strategy, particles, {"sleep_s": 0.3, **params})


def main(argv: list[str] | None = None) -> int:
    """Run one job to completion: ``STORE JOB_ID A B [--workers K] [--lease S] ...``."""
    from twin.batch.engine import EvaluationEngine
    from twin.batch.spec import JobSpec

    p = argparse.ArgumentParser(prog="python -m twin.batch.testing")
    p.add_argument("store")
    p.add_argument("job_id")
    p.add_argument("a", type=int)
    p.add_argument("b", type=int)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--lease", type=float, default=1.0)
    p.add_argument("--task", default="twin.batch.testing:sleepy_rollout")
    p.add_argument("--sleep", type=float, default=0.3)
    args = p.parse_args(argv)
    spec = JobSpec(
        seeds=(args.a, args.b),
        strategies=("herd",),
        particles=(10, 20),
        params={"sleep_s": [args.sleep]},
        job_id=args.job_id,
        task=args.task,
    )
    with EvaluationEngine(
        args.store, workers=args.workers, lease_s=args.lease, poll_s=0.05
    ) as engine:
        engine.submit(spec)
        st = engine.run(args.job_id, timeout_s=300)
    return 0 if st.status == "completed" else 1


if __name__ == "__main__":
    raise SystemExit(main())
