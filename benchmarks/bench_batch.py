"""Batch throughput: rollouts per minute with 1 and 2 local workers, and Ray vs local.

Runs the same job (seeds 0..N-1, strategy herd, 74 particles, a short action budget) through
``twin.batch.EvaluationEngine`` with 1 local worker, 2 local workers and (if Ray is installed)
the Ray backend on a local 2-CPU instance, interleaving the configurations over ``--repeats``
rounds so they share the machine's drift. Prints medians and the ratios side by side:
target ``local x2 / local x1 >= 1.8`` on this 2-core machine. Wall time counts from submit to
the last result. "In flight" (sum of rollout wall times / job wall time) shows the concurrency
the engine achieved, whatever CPU share the machine gives it: with Linux autogroup scheduling
all processes of one session share one session's CPU share, so on a machine loaded by other
sessions two workers run concurrently but each at about half speed. By default the workers
are warm (started, and one short rollout each run first: the service's steady state);
``--cold`` times worker start-up too (what a one-off ``sheepdog eval`` sees).

    .venv/bin/python benchmarks/bench_batch.py              # real short episodes
    .venv/bin/python benchmarks/bench_batch.py --fake       # CPU-bound stand-in task
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from twin.batch import EvaluationEngine, JobSpec


def strip_timing(value: Any) -> Any:
    """The row without measured durations (``wall_time_s``, ``*_solve_s``, ``*solve_time_s``),
    which depend on the machine's load; everything else must match across configurations."""
    if isinstance(value, dict):
        return {
            k: strip_timing(v)
            for k, v in value.items()
            if not (
                k.endswith("wall_time_s") or k.endswith("solve_s") or k.endswith("solve_time_s")
            )
        }
    if isinstance(value, list):
        return [strip_timing(v) for v in value]
    return value


def first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """Dotted path and values of the first place two rows differ (None when equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else k)
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {str(a)[:80]} != {str(b)[:80]}"


def run_once(
    config: str, spec: JobSpec, warmup: JobSpec | None, folder: Path
) -> tuple[float, list[dict]]:
    """Wall time of ``spec`` on ``config``. With ``warmup``, the workers are started and run
    that job first (imports, caches), so the timing is steady-state throughput as the service
    sees it; without, it includes worker start-up as ``sheepdog eval`` sees it."""
    backend, workers = ("ray", None) if config == "ray" else ("local", int(config[-1]))
    store = folder / f"{config}-{time.monotonic_ns()}.sqlite"
    engine = EvaluationEngine(
        store, backend=backend, workers=workers or 1, lease_s=120.0, poll_s=0.05, ray_num_cpus=2
    )
    with engine:
        if warmup is not None:
            engine.start()
            engine.run(engine.submit(warmup).id, timeout_s=3600)
        t0 = time.perf_counter()
        info = engine.submit(spec)
        st = engine.run(info.id, timeout_s=3600)
        wall = time.perf_counter() - t0
    if st.status != "completed":
        raise SystemExit(f"{config}: job ended {st.status}: {st.results['failures'][:1]}")
    return wall, st.results["episodes"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rollouts", type=int, default=8)
    p.add_argument("--max-actions", type=int, default=2)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--fake", action="store_true", help="CPU-bound fake task, no PyBullet")
    p.add_argument("--work-iters", type=int, default=3_000_000, help="fake task work")
    p.add_argument("--no-ray", action="store_true")
    p.add_argument(
        "--cold",
        action="store_true",
        help="include worker start-up in the timing (default: warm workers)",
    )
    args = p.parse_args()
    if args.fake:
        task, params = "twin.batch.testing:fake_rollout", {"work_iters": [args.work_iters]}
    else:
        task, params = "twin.rollout:run_episode", {"max_actions": [args.max_actions]}
    spec = JobSpec(
        seeds=(0, args.rollouts), strategies=("herd",), particles=(74, 74), params=params, task=task
    )
    warm_params = {"max_actions": [1]} if not args.fake else {"work_iters": [1000]}
    warmup = None
    if not args.cold:  # one short rollout per worker before the timed job
        warmup = JobSpec(
            seeds=(1000, 1002),
            strategies=("herd",),
            particles=(74, 74),
            params=warm_params,
            task=task,
        )
    configs = ["local1", "local2"]
    if not args.no_ray:
        try:
            import ray  # noqa: F401

            configs.append("ray")
        except ImportError:
            print("ray not installed: Ray backend skipped")
    if "ray" in configs:  # start the local Ray instance outside the timed runs
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        print(f"ray.init (local, 2 CPUs): {time.perf_counter() - t0:.1f} s, not in the timings")
    load0 = os.getloadavg()[0]
    walls: dict[str, list[float]] = {c: [] for c in configs}
    rows: dict[str, list[dict]] = {}
    print(
        f"task {task}, {args.rollouts} rollouts x {args.repeats} rounds, configs {configs}, "
        f"{'cold (worker start-up timed)' if args.cold else 'warm workers (steady state)'}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for c in configs:
                wall, eps = run_once(c, spec, warmup, Path(tmp))
                walls[c].append(wall)
                rows.setdefault(c, eps)
                per = statistics.median(e["wall_time_s"] for e in eps)
                busy = sum(e["wall_time_s"] for e in eps) / wall  # rollouts in flight on average
                print(
                    f"round {r} {c:7s}: {wall:7.1f} s  {60 * args.rollouts / wall:6.1f} "
                    f"rollouts/min  (median rollout {per:.1f} s, {busy:.2f} in flight)",
                    flush=True,
                )
    print(
        f"load average (1 min) at start {load0:.1f}, at end {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores: a loaded machine caps the 2-worker speed-up"
    )
    rate = {c: 60 * args.rollouts / statistics.median(w) for c, w in walls.items()}
    print("\nmedian rollouts/min: " + ", ".join(f"{c} {v:.1f}" for c, v in rate.items()))
    speedup = rate["local2"] / rate["local1"]
    print(
        f"local x2 / local x1 = {speedup:.2f}x (target >= 1.8x): "
        f"{'met' if speedup >= 1.8 else 'NOT met'}"
    )
    if "ray" in rate:
        print(
            f"ray (2 CPUs) / local x2 = {rate['ray'] / rate['local2']:.2f}x, "
            f"ray / local x1 = {rate['ray'] / rate['local1']:.2f}x"
        )

    same = True
    for c in rows:
        for e, ref in zip(strip_timing(rows[c]), strip_timing(rows["local1"]), strict=True):
            diff = first_difference(ref, e)
            if diff:
                same = False
                print(f"{c} differs from local1 at seed {e.get('seed')}: {diff}")
    print(f"identical rows across configurations (timings excluded): {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
