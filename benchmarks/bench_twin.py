"""Benchmark of the twin's physics: steps/s and real-time factor while the tool ploughs.

For 74, 140 and 500 particles (a compact blob), one ``Push`` runs from behind the pile
through it to the gate in ``kinematic`` mode, with the project's tuned ``PhysicsSettings``
and with PyBullet's defaults (``PhysicsSettings.pybullet_defaults()``: 50 solver
iterations, reduced coordinates) on the same scene in the same run, alternating, ``--repeats``
times; medians are printed with the ratio tuned/default. RTF = simulated seconds of the
action (stroke plus settling) / wall-clock seconds. Also prints the time to render one
640x480 frame and, with ``--arms``, the RTF of the same push in ``arms`` mode.

Run: ``.venv/bin/python benchmarks/bench_twin.py [--repeats 3] [--counts 74,140,500]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from planner.tasks.actions import Grasp, Push
from twin.cell import CellConfig, HerdingCell
from twin.physics import PhysicsSettings


def plough(physics: PhysicsSettings, n: int, seed: int, mode: str = "kinematic"):
    """One push through a blob of ``n`` particles; returns (steps/s, RTF, delivered)."""
    cfg = CellConfig(mode=mode, physics=physics, particles=n, layout="blob")
    with HerdingCell(cfg) as cell:
        obs, _ = cell.reset(seed=seed)
        cell.step(Grasp("left" if obs.particles[:, 1].mean() >= 0 else "right"))
        arm = "left" if obs.particles[:, 1].mean() >= 0 else "right"
        c = obs.particles[:, :2].mean(axis=0)
        spread = float(np.ptp(obs.particles[:, 0])) / 2 + 0.03
        start = np.array([max(c[0] - spread, cell.workspace.table_x[0] + 0.01), c[1]])
        path = np.array([start, [c[0], c[1]], [0.21, 0.0]])
        t0 = time.perf_counter()
        obs, _, _, _, info = cell.step(Push(arm, path))
        wall = time.perf_counter() - t0
        steps = info["sim_time_s"] / physics.time_step_s
        return steps / wall, info["sim_time_s"] / wall, int(obs.in_box.sum())


def render_time(n: int, repeats: int) -> float:
    """Median seconds to render one frame with ``n`` particles on the table."""
    with HerdingCell(CellConfig(particles=n)) as cell:
        cell.reset(seed=0)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            cell.render()
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--counts", default="74,140,500")
    ap.add_argument("--arms", action="store_true", help="also time arms mode at 140")
    args = ap.parse_args()
    tuned, default = PhysicsSettings(), PhysicsSettings.pybullet_defaults()
    print(f"tuned:    {tuned}")
    print(f"defaults: {default}")
    print(f"{'n':>4} {'tuned steps/s':>14} {'tuned RTF':>10} {'default steps/s':>16} "
          f"{'default RTF':>12} {'ratio':>6} {'in box t/d':>11}")
    for n in (int(x) for x in args.counts.split(",")):
        rt, rd, bt, bd = [], [], [], []
        for k in range(args.repeats):
            st, r1, b1 = plough(tuned, n, seed=k)
            sd, r2, b2 = plough(default, n, seed=k)
            rt.append((st, r1))
            rd.append((sd, r2))
            bt.append(b1)
            bd.append(b2)
        st = statistics.median(s for s, _ in rt)
        r1 = statistics.median(r for _, r in rt)
        sd = statistics.median(s for s, _ in rd)
        r2 = statistics.median(r for _, r in rd)
        ratio = statistics.median(a[1] / b[1] for a, b in zip(rt, rd, strict=True))
        print(f"{n:>4} {st:>14.0f} {r1:>10.2f} {sd:>16.0f} {r2:>12.2f} {ratio:>6.2f} "
              f"{statistics.median(bt):>5.0f}/{statistics.median(bd):<5.0f}")
    if args.arms:
        arm_rtf = [plough(tuned, 140, seed=k, mode="arms")[1] for k in range(args.repeats)]
        print(f"arms mode, 140 particles: RTF {statistics.median(arm_rtf):.2f}")
    for n in (140, 500):
        print(f"render 640x480, {n} particles: {1000 * render_time(n, 5):.1f} ms (median)")


if __name__ == "__main__":
    main()
