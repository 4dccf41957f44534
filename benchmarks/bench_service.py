"""HTTP service overhead and latency on loopback (``sheepdog serve`` in a subprocess).

Measured side by side in one run (the machine drifts, so compare the ratios):

1. ``POST /v1/analyze`` with a 140-particle JSON state at 1 and 16 concurrent clients:
   requests/s, p50, p99; and the same work called directly in this process
   (``planner.scene.scene_from_particles`` + ``scene_to_dict``). Target: service p50 at
   concurrency 1 at most 2x the direct call.
2. ``POST /v1/plan`` (scene, rule decision, action tree, MPC) at 1 and 16 clients, against
   the direct calls (``scene_from_particles``, the rule planner, ``plan_motion`` with a warm
   ``MPCRefiner``).
3. ``GET /healthz`` p99 while 8 clients keep MPC solves (``/v1/refine``) running. Target:
   under 50 ms.
4. A decompression bomb (PNG declaring 20000x20000): time to the 4xx answer and the
   server's peak-RSS growth (``/proc/PID/status`` VmHWM after ``clear_refs``). Targets:
   under 100 ms, under 50 MB.

The load generator is a bounded pool of threads, each with its own keep-alive
``httpx.Client`` (fixed request counts, no open-ended loops). httpx tops out near 400-550
requests/s on this machine (NOTES.md), far above the planning routes' rates, so it bounds
only the /healthz figures.

    .venv/bin/python benchmarks/bench_service.py [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time
import zlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np

from planner.synthetic import hex_pile

ROOT = Path(__file__).resolve().parents[1]
GATE_WALLS = [[[0.2, 0.075], [0.2, 0.28]], [[0.2, -0.28], [0.2, -0.075]]]
RADIUS = 0.0065


def pile(n: int, radius: float, centre: tuple[float, float]) -> np.ndarray:
    """``n`` touching particles on a hexagonal grid around ``centre`` (metres)."""
    pts = hex_pile(n, radius)
    return pts - pts.mean(axis=0) + np.asarray(centre)


def png_bomb(width: int, height: int) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    comp = zlib.compressobj(9)
    idat = b"".join(comp.compress(b"\x00" * (width + 1)) for _ in range(64)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int, workers: int) -> subprocess.Popen:
    env = dict(os.environ, SHEEPDOG_EVALUATIONS="false", SHEEPDOG_WORKERS=str(workers))
    proc = subprocess.Popen(
        [sys.executable, "-m", "sheepdog.cli", "serve", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"server exited with {proc.returncode}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return proc
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    proc.kill()
    raise SystemExit("server did not become ready")


def percentiles(samples_s: list[float]) -> tuple[float, float]:
    arr = np.array(samples_s) * 1000
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


def load(
    base: str, method: str, path: str, body: bytes | None, clients: int, total: int
) -> dict[str, float]:
    """``total`` requests from ``clients`` threads; every answer must be 200."""
    per = [total // clients + (1 if i < total % clients else 0) for i in range(clients)]
    latencies: list[float] = []
    lock = threading.Lock()
    headers = {"content-type": "application/json"}

    def worker(n: int) -> None:
        with httpx.Client(base_url=base, timeout=120) as c:
            own = []
            for _ in range(n):
                t = time.perf_counter()
                r = c.request(method, path, content=body, headers=headers)
                own.append(time.perf_counter() - t)
                if r.status_code != 200:
                    raise RuntimeError(f"{path}: {r.status_code} {r.text[:200]}")
            with lock:
                latencies.extend(own)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(clients) as ex:
        for f in [ex.submit(worker, n) for n in per if n]:
            f.result()
    wall = time.perf_counter() - t0
    p50, p99 = percentiles(latencies)
    return {"rps": total / wall, "p50_ms": p50, "p99_ms": p99}


def paired(
    fn: Callable[[], object], base: str, path: str, body: bytes, total: int, block: int = 10
) -> tuple[dict[str, float], dict[str, float]]:
    """Concurrency 1, interleaved in blocks: ``block`` direct calls, then ``block`` requests
    doing the same work over HTTP, until ``total`` of each, so both sides see the same
    machine load (it drifts by 2x within minutes). Blocks rather than strict alternation:
    OpenCV's worker threads spin briefly after each direct call and would slow the server's
    next request on this 2-core machine."""
    d_times: list[float] = []
    s_times: list[float] = []
    headers = {"content-type": "application/json"}
    with httpx.Client(base_url=base, timeout=120) as c:
        while len(s_times) < total:
            k = min(block, total - len(s_times))
            for _ in range(k):
                t = time.perf_counter()
                fn()
                d_times.append(time.perf_counter() - t)
            time.sleep(0.05)
            for _ in range(k):
                t = time.perf_counter()
                r = c.post(path, content=body, headers=headers)
                s_times.append(time.perf_counter() - t)
                if r.status_code != 200:
                    raise RuntimeError(f"{path}: {r.status_code} {r.text[:200]}")
    out = []
    for times in (d_times, s_times):
        p50, p99 = percentiles(times)
        out.append(
            {"rps": total / sum(times), "p50_ms": p50, "p99_ms": p99, "min_ms": min(times) * 1e3}
        )
    return out[0], out[1]


def healthz_under_solves(base: str, total: int, solvers: int = 8) -> dict[str, float]:
    """/healthz latency while ``solvers`` clients keep posting a refine that converges
    (``optimal``) near the gate walls, so both worker threads stay busy solving."""
    body = json.dumps(
        {
            "waypoints": [[-0.2, 0.0], [0.0, 0.05], [0.15, 0.0]],
            "start": [-0.25, 0.0, 0.0],
            "walls": GATE_WALLS,
            "clearance": 0.01,
            "horizon": 50,
        }
    ).encode()
    stop = threading.Event()
    solved = [0]
    lock = threading.Lock()

    def solve_loop() -> None:
        with httpx.Client(base_url=base, timeout=120) as c:
            while not stop.is_set():
                r = c.post("/v1/refine", content=body, headers={"content-type": "application/json"})
                if r.status_code != 200:
                    raise RuntimeError(f"refine: {r.status_code} {r.text[:200]}")
                with lock:
                    solved[0] += 1

    threads = [threading.Thread(target=solve_loop) for _ in range(solvers)]
    for t in threads:
        t.start()
    time.sleep(0.5)
    lat = []
    with httpx.Client(base_url=base, timeout=30) as c:
        for _ in range(total):
            t = time.perf_counter()
            assert c.get("/healthz").status_code == 200
            lat.append(time.perf_counter() - t)
            time.sleep(0.01)
    stop.set()
    for t in threads:
        t.join()
    p50, p99 = percentiles(lat)
    return {"p50_ms": p50, "p99_ms": p99, "max_ms": max(lat) * 1000, "solves": solved[0]}


def peak_rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return -1


def bomb(base: str, pid: int, repeats: int) -> dict[str, float]:
    data = png_bomb(20000, 20000)
    times, growth = [], []
    with httpx.Client(base_url=base, timeout=30) as c:
        t = time.perf_counter()  # the first upload also imports Pillow's plugins: timed apart
        c.post("/v1/analyze", files={"image": ("bomb.png", data, "image/png")})
        first_ms = (time.perf_counter() - t) * 1000
        for _ in range(repeats):
            with contextlib.suppress(OSError):
                Path(f"/proc/{pid}/clear_refs").write_text("5")
            before = peak_rss_kb(pid)
            t = time.perf_counter()
            r = c.post("/v1/analyze", files={"image": ("bomb.png", data, "image/png")})
            times.append(time.perf_counter() - t)
            growth.append((peak_rss_kb(pid) - before) / 1024)
            if not 400 <= r.status_code < 500:
                raise RuntimeError(f"bomb answered {r.status_code}")
    return {
        "size_kb": len(data) / 1024,
        "first_ms": first_ms,
        "p50_ms": statistics.median(times) * 1000,
        "max_ms": max(times) * 1000,
        "rss_growth_mb_max": max(growth),
    }


def fmt(name: str, r: dict[str, float]) -> str:
    return f"  {name:<34} " + "  ".join(f"{k} {v:8.2f}" for k, v in r.items())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer requests (smoke run)")
    ap.add_argument("--workers", type=int, default=2, help="service worker threads")
    ap.add_argument(
        "--only", choices=("analyze", "batch", "plan", "healthz", "bomb"), help="one part"
    )
    args = ap.parse_args()
    q = 0.25 if args.quick else 1.0
    n = lambda k: max(4, int(k * q))  # noqa: E731

    import cv2

    # The same OpenCV threading as `sheepdog serve` (ServiceSettings.opencv_threads = 1), so
    # the direct calls and the service do the same work the same way.
    cv2.setNumThreads(1)

    from planner.mpc import MPCRefiner, MPCSettings
    from planner.pipeline import plan_motion
    from planner.scene import scene_from_particles, scene_to_dict
    from planner.tasks.knowledge_graph import observe
    from planner.tasks.rules import RulePlanner
    from planner.tasks.state import TaskState
    from planner.workspace import default_workspace

    state = pile(140, RADIUS, (-0.12, 0.03))
    analyze_body = json.dumps({"particles": state.tolist(), "particle_radius": RADIUS}).encode()
    plan_body = json.dumps(
        {
            "particles": state.tolist(),
            "particle_radius": RADIUS,
            "gate": [0.2, 0.0],
            "walls": GATE_WALLS,
        }
    ).encode()
    ws = default_workspace()
    refiner = MPCRefiner(MPCSettings(horizon=50, deadline_s=1.0))
    refiner.warm_up()

    def direct_analyze() -> None:
        scene = scene_from_particles(state, RADIUS)
        json.dumps(scene_to_dict(scene))

    def direct_plan() -> None:
        scene = scene_from_particles(state, RADIUS)
        graph = observe(scene, ws, TaskState(holding=("left", "right")))
        decision = RulePlanner().decide(graph)
        action = decision.action if decision.action in ("herd", "push") else "herd"
        plan_motion(scene.groups[0], ws, action, None, refiner)

    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_server(port, args.workers)
    parts = [args.only] if args.only else ["analyze", "batch", "plan", "healthz", "bomb"]
    try:
        load(base, "POST", "/v1/analyze", analyze_body, 1, 5)  # warm the connection path
        load(base, "POST", "/v1/plan", plan_body, 2, 4)
        print(
            f"service: 127.0.0.1:{port}, {args.workers} worker threads, "
            f"{os.cpu_count()} cores; latencies in ms"
        )
        if "analyze" in parts:
            print("/v1/analyze, 140 particles (JSON)")
            dA, a1 = paired(direct_analyze, base, "/v1/analyze", analyze_body, n(100))
            a16 = load(base, "POST", "/v1/analyze", analyze_body, 16, n(160))
            report_pair("direct (scene + scene_to_dict)", dA, a1, a16, target=2.0)
        if "batch" in parts:
            print("/v1/analyze:batch, 16 scenes of 140 particles, vs 16 single requests")
            scenes = [
                {"particles": (state + [0.001 * i, 0.0]).tolist(), "particle_radius": RADIUS}
                for i in range(16)
            ]
            batch_body = json.dumps({"scenes": scenes}).encode()
            singles = [json.dumps(sc).encode() for sc in scenes]
            b_t, s_t = [], []
            with httpx.Client(base_url=base, timeout=120) as c:
                hdr = {"content-type": "application/json"}
                for _ in range(n(8)):
                    t = time.perf_counter()
                    assert c.post("/v1/analyze:batch", content=batch_body, headers=hdr).is_success
                    b_t.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    for one in singles:
                        assert c.post("/v1/analyze", content=one, headers=hdr).is_success
                    s_t.append(time.perf_counter() - t)
            b, s1 = statistics.median(b_t) * 1e3, statistics.median(s_t) * 1e3
            print(f"  batch {b:8.2f} ms   16 singles {s1:8.2f} ms   singles/batch {s1 / b:.2f}x")
        if "plan" in parts:
            print("/v1/plan, 140 particles (scene + rules + action tree + MPC)")
            dP, p1 = paired(direct_plan, base, "/v1/plan", plan_body, n(40))
            p16 = load(base, "POST", "/v1/plan", plan_body, 16, n(48))
            report_pair("direct (warm refiner)", dP, p1, p16, target=None)
        if "healthz" in parts:
            print("/healthz while 8 clients keep MPC solves (/v1/refine) running")
            hz = healthz_under_solves(base, n(200))
            print(fmt("healthz", hz))
            print(
                f"  p99 {hz['p99_ms']:.1f} ms (target < 50 ms: "
                f"{'met' if hz['p99_ms'] < 50 else 'MISSED'})"
            )
        if "bomb" in parts:
            print("decompression bomb: PNG declaring 20000x20000")
            b = bomb(base, proc.pid, n(20))
            print(fmt("bomb", b))
            print(
                f"  rejected in {b['max_ms']:.1f} ms max after the first upload "
                f"(target < 100 ms: {'met' if b['max_ms'] < 100 else 'MISSED'}), peak RSS "
                f"growth {b['rss_growth_mb_max']:.1f} MB (target < 50 MB: "
                f"{'met' if b['rss_growth_mb_max'] < 50 else 'MISSED'})"
            )
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
    return 0


def report_pair(
    label: str,
    d: dict[str, float],
    s1: dict[str, float],
    s16: dict[str, float],
    target: float | None,
) -> None:
    print(fmt(label, d))
    print(fmt("service, 1 client (interleaved)", s1))
    print(fmt("service, 16 clients", s16))
    ratio = s1["p50_ms"] / d["p50_ms"]
    best = s1["min_ms"] / d["min_ms"]
    verdict = "" if target is None else f" (target <= {target:g}x: "
    if target is not None:
        verdict += "met)" if ratio <= target else "MISSED)"
    print(
        f"  concurrency 1: p50 service/direct = {ratio:.2f}x{verdict}; "
        f"min/min = {best:.2f}x; 16-client throughput / direct = {s16['rps'] / d['rps']:.2f}x"
    )


if __name__ == "__main__":
    sys.exit(main())
