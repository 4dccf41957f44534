"""Arms mode against kinematic mode: wall time per episode on the same seeds, and the arms
cell's real-time factor at 140 particles.

Usage: python benchmarks/bench_arms.py [--seeds 0:2] [--particles 140]

Prints, per seed, each mode's wall time, delivered count, actions and link touches, then the
median wall-time ratio arms / kinematic (target <= 1.5), and the RTF (simulated seconds per
wall second, strokes including their arm planning; target >= 3) of herd strokes at 140
particles in both modes. Seeds 0.. are development seeds. The baseline (kinematic) runs in
its default, best configuration.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from planner.tasks.actions import Grasp, Herd
from twin.cell import CellConfig, HerdingCell
from twin.rollout import run_episode


def episode(seed: int, mode: str, particles: int) -> dict:
    t0 = time.perf_counter()
    row = run_episode(seed, "herd", particles, {"mode": mode})
    row["wall"] = time.perf_counter() - t0
    return row


def rtf(mode: str, particles: int, seed: int = 0) -> float:
    """Simulated seconds per wall second over a grasp and four herd strokes."""
    with HerdingCell(CellConfig(mode=mode, particles=particles)) as cell:
        cell.reset(seed=seed)
        sim = wall = 0.0
        strokes = [Grasp("left")] + [
            Herd("left", np.array([[-0.25, y], [-0.05, y + 0.02], [0.05, 0.0]]))
            for y in (-0.10, -0.03, 0.04, 0.10)
        ]
        for action in strokes:
            t0 = time.perf_counter()
            _, _, _, _, info = cell.step(action)
            wall += time.perf_counter() - t0
            sim += info["sim_time_s"]
    return sim / wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0:2")
    ap.add_argument("--particles", type=int, default=140)
    args = ap.parse_args()
    a, b = (int(v) for v in args.seeds.split(":"))
    ratios = []
    for seed in range(a, b):
        rows = {mode: episode(seed, mode, args.particles) for mode in ("kinematic", "arms")}
        for mode, r in rows.items():
            print(
                f"seed {seed} {mode:9s} wall {r['wall']:7.1f} s  delivered "
                f"{r['particles_in_box']}/{r['particles_total']}  actions {r['actions']}  "
                f"sim {r['sim_time_s']:.0f} s  link touches {r.get('link_touches', 0)}  "
                f"stop {r['stop_reason']}"
            )
        ratios.append(rows["arms"]["wall"] / rows["kinematic"]["wall"])
    print(f"wall per episode, arms / kinematic: median {statistics.median(ratios):.2f} (<= 1.5)")
    for mode in ("kinematic", "arms"):
        print(f"RTF {mode:9s} at {args.particles} particles: {rtf(mode, args.particles):.2f}")


if __name__ == "__main__":
    main()
