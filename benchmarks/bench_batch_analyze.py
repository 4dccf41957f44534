"""Batched analysis: ``planner.batch.scenes_from_particles`` against a loop of
``planner.scene.scene_from_particles``, and ``POST /v1/analyze:batch`` against as many
single ``POST /v1/analyze`` requests, for 16 and 64 scenes of 140 particles.

Each scene is a 140-particle hexagonal pile (radius 6.5 mm) with 1 mm of jitter and its
own offset, so every scene differs (one group each at this jitter). The two variants of
each pair run interleaved, ``--repeats`` rounds, so they share the machine's drift
(NOTES.md); medians and their ratio are printed. OpenCV runs on one thread, as in ``sheepdog serve``
(``ServiceSettings.opencv_threads = 1``). The HTTP part starts ``sheepdog serve`` on
loopback (``bench_service.start_server``) and sends the requests one after another over
one keep-alive connection.

    .venv/bin/python benchmarks/bench_batch_analyze.py [--repeats 15] [--no-http]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import httpx
import numpy as np
from bench_service import RADIUS, free_port, pile, start_server


def scenes(count: int, seed: int = 0) -> list[np.ndarray]:
    """``count`` different 140-particle piles (metres, table frame)."""
    rng = np.random.default_rng(seed)
    base = pile(140, RADIUS, (-0.12, 0.03))
    return [
        base + rng.normal(scale=0.001, size=base.shape) + [0.002 * k, 0.0] for k in range(count)
    ]


def interleaved(
    a: Callable[[], object], b: Callable[[], object], repeats: int
) -> tuple[float, float]:
    """Median seconds of ``a`` and ``b``, run alternately ``repeats`` times after a warm-up."""
    a(), b()
    ta, tb = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        a()
        ta.append(time.perf_counter() - t)
        t = time.perf_counter()
        b()
        tb.append(time.perf_counter() - t)
    return statistics.median(ta), statistics.median(tb)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15, help="interleaved rounds per figure")
    ap.add_argument("--no-http", action="store_true", help="skip the HTTP part")
    ap.add_argument("--workers", type=int, default=2, help="service worker threads")
    args = ap.parse_args()

    import cv2

    cv2.setNumThreads(1)
    from planner.batch import scenes_from_particles
    from planner.scene import scene_from_particles

    print(f"in-process, median of {args.repeats} interleaved rounds (ms)")
    for count in (16, 64):
        states = scenes(count)
        groups = sum(len(s.groups) for s in scenes_from_particles(states, RADIUS))
        batched, loop = interleaved(
            lambda states=states: scenes_from_particles(states, RADIUS),
            lambda states=states: [scene_from_particles(p, RADIUS) for p in states],
            args.repeats,
        )
        print(
            f"  {count:3d} scenes ({groups} groups): batched {batched * 1e3:8.2f}   "
            f"loop {loop * 1e3:8.2f}   loop/batched {loop / batched:5.2f}x   "
            f"per scene {batched / count * 1e3:.2f} vs {loop / count * 1e3:.2f}"
        )
    if args.no_http:
        return 0
    port = free_port()
    proc = start_server(port, args.workers)
    hdr = {"content-type": "application/json"}
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120) as client:
            print(f"HTTP on 127.0.0.1 ({args.workers} worker threads), median (ms)")
            for count in (16, 64):
                bodies = [
                    {"particles": p.tolist(), "particle_radius": RADIUS} for p in scenes(count)
                ]
                batch_body = json.dumps({"scenes": bodies}).encode()
                singles = [json.dumps(b).encode() for b in bodies]

                def batch(body: bytes = batch_body) -> None:
                    r = client.post("/v1/analyze:batch", content=body, headers=hdr)
                    assert r.is_success, r.text

                def one_by_one(bodies: list[bytes] = singles) -> None:
                    for body in bodies:
                        assert client.post("/v1/analyze", content=body, headers=hdr).is_success

                b, s = interleaved(batch, one_by_one, args.repeats)
                print(
                    f"  {count:3d} scenes: 1 batch request {b * 1e3:8.2f}   "
                    f"{count} single requests {s * 1e3:8.2f}   singles/batch {s / b:5.2f}x"
                )
    finally:
        proc.terminate()
        proc.wait(timeout=15)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
