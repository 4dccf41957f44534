"""Benchmark of the twin's physics: steps/s and real-time factor while the tool ploughs.

For 74, 140, 500 and 1000 particles (a compact blob), one ``Push`` runs from behind the pile
through it to the gate in ``kinematic`` mode, with the project's tuned ``PhysicsSettings``,
with the previous tuned settings (``--previous grid``, the default: the near test of the
dormant particles on the 5 mm grid alone at every size, as on main at 706fba1;
``--previous clearance``: the 2 cm dormant clearance option; ``--previous pairs``: frozen
particles keep their pairs with the table and each other, ``dormant_pairs_filtered=False``,
as on main at 22d3a55; ``--previous dormancy``: no dormant particles and settling on velocities,
``twin.dormancy``) and with PyBullet's defaults (``PhysicsSettings.pybullet_defaults()``:
1/240 s, 50 solver iterations, reduced coordinates, no sleeping) on the same scene in the same
run, alternating, ``--repeats`` times (a third of them above 200 particles); medians are
printed with the ratios tuned/previous and tuned/default, the particles each
delivered and the largest overlap of two particles while the tool moved (how far the
solver lets candies of 13 mm interpenetrate: the realism check of the settings).
RTF = simulated seconds of the action (stroke plus settling) / CPU seconds of this process
(PyBullet runs on one thread, so this is "on one core" and is robust to the other jobs
sharing the machine); the wall-clock RTF is printed too. Above ``--baseline-max`` particles
(default 500) the defaults do not run (they take minutes a push at 1000). Also
prints the CPU time to render one 640x480 frame at 140 and 500 particles with PyBullet's
TinyRenderer (the baseline) and ``twin.raster`` (alternating, same scene) and their ratio and,
with ``--arms``, the RTF of the same push in ``arms`` mode.

With ``--against DIR`` the same pushes (tuned settings) also run in the checkout at ``DIR``
(with its own ``.venv``, in a subprocess, alternating with this checkout's on the same
seeds): the figure to compare code changes that no setting reproduces (e.g. ``--against
/path/to/main``); its RTF and the median ratio this/DIR are printed per count, and
``--no-previous`` skips the previous settings to save time.

Run: ``.venv/bin/python benchmarks/bench_twin.py [--repeats 3] [--counts 74,140,500,1000]
[--against DIR]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from episode_split import json_from_checkout

from planner.tasks.actions import Grasp, Push
from twin.cell import CellConfig, HerdingCell
from twin.physics import PhysicsSettings
from twin.world import particle_positions


def plough(physics: PhysicsSettings, n: int, seed: int, mode: str = "kinematic"):
    """One push through a blob of ``n`` particles.

    Returns:
        (steps per CPU second, RTF on CPU time, particles delivered, RTF on wall time).
    """
    cfg = CellConfig(mode=mode, physics=physics, particles=n, layout="blob")
    with HerdingCell(cfg) as cell:
        obs, _ = cell.reset(seed=seed)
        c = obs.particles[:, :2].mean(axis=0)
        spread = float(np.ptp(obs.particles[:, 0])) / 2 + 0.03
        start = np.array([max(c[0] - spread, cell.workspace.table_x[0] + 0.01), c[1]])
        path = np.array([start, [c[0], c[1]], [0.21, 0.0]])
        arm = (cell.reachable_arms(path) or ("left",))[0]
        cell.step(Grasp(arm))
        overlap = OverlapProbe(cell)
        t0, w0 = time.process_time(), time.perf_counter()
        obs, _, _, _, info = cell.step(Push(arm, path))
        cpu = time.process_time() - t0 - overlap.cpu_s
        wall = time.perf_counter() - w0 - overlap.wall_s
        steps = info["sim_time_s"] / physics.time_step_s
        return (
            steps / cpu,
            info["sim_time_s"] / cpu,
            int(obs.in_box.sum()),
            info["sim_time_s"] / wall,
            overlap.max_mm,
        )


def plough_in(checkout: Path, n: int, seed: int, mode: str = "kinematic") -> tuple:
    """``plough(PhysicsSettings(), n, seed, mode)`` run by the checkout at ``checkout``
    (its ``.venv`` and its ``benchmarks/bench_twin.py``) in a subprocess: the same tuple."""
    code = (
        "import json, bench_twin; from twin.physics import PhysicsSettings; "
        f"print(json.dumps(bench_twin.plough(PhysicsSettings(), {n}, {seed}, mode={mode!r})))"
    )
    return tuple(json_from_checkout(checkout, code))


class OverlapProbe:
    """Largest overlap of two particles (2 r - centre distance, mm) while the tool moves,
    sampled every ``every`` physics steps; its own time is kept apart so the RTF excludes it.
    """

    def __init__(self, cell: HerdingCell, every: int = 24) -> None:
        self.cell, self.every, self.count = cell, every, 0
        self.max_mm, self.cpu_s, self.wall_s = 0.0, 0.0, 0.0
        rig = cell._rig
        self._inner = rig._step
        rig._step = self._step

    def _step(self, n: int = 1) -> None:
        self._inner(n)
        self.count += n
        if self.count % self.every:
            return
        t0, w0 = time.process_time(), time.perf_counter()
        p = particle_positions(self.cell.client, self.cell._world.particles)
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
        np.fill_diagonal(d, np.inf)
        gap = 2 * self.cell.workspace.particle_radius_m - float(d.min())
        self.max_mm = max(self.max_mm, 1000 * gap)
        self.cpu_s += time.process_time() - t0
        self.wall_s += time.perf_counter() - w0


def render_times(n: int, repeats: int, mode: str = "kinematic") -> dict[str, float]:
    """Median CPU seconds to render one frame with ``n`` particles, per renderer (alternating
    on the same scene; the raster renderer's cached static layer is built before timing)."""
    with HerdingCell(CellConfig(particles=n, mode=mode)) as cell:
        cell.reset(seed=0)
        cell.camera.render(cell.client, "raster")
        times: dict[str, list[float]] = {"tiny": [], "raster": []}
        for _ in range(repeats):
            for name, out in times.items():
                t0 = time.process_time()
                cell.camera.render(cell.client, name)
                out.append(time.process_time() - t0)
    return {name: statistics.median(t) for name, t in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--counts", default="74,140,500,1000")
    ap.add_argument("--baseline-max", type=int, default=500, help="no default-physics run above")
    ap.add_argument(
        "--previous", default="grid", choices=("grid", "clearance", "pairs", "dormancy")
    )
    ap.add_argument("--no-render", action="store_true", help="skip the render timings")
    ap.add_argument("--arms", action="store_true", help="also time arms mode at 140")
    ap.add_argument("--shapes", action="store_true", help="also time disc particles at 140")
    ap.add_argument("--against", type=Path, help="also run the tuned pushes in this checkout")
    ap.add_argument("--no-previous", action="store_true", help="skip the previous settings")
    args = ap.parse_args()
    tuned, default = PhysicsSettings(), PhysicsSettings.pybullet_defaults()
    if args.previous == "grid":
        previous = tuned.with_changes(dormant_exact_min_particles=10**6)
        print(f"tuned:    {tuned}")
        print("previous: the same with the grid near test alone (main 706fba1)")
    elif args.previous == "clearance":
        previous = tuned.with_changes(dormant_clearance_m=0.02)
        print(f"tuned:    {tuned}")
        print("previous: the same with the 2 cm dormant clearance option")
    elif args.previous == "pairs":
        previous = tuned.with_changes(dormant_pairs_filtered=False)
        print(f"tuned:    {tuned}")
        print("previous: the same with the frozen particles' static pairs kept (main 22d3a55)")
    else:
        previous = tuned.with_changes(dormancy=False, settle_on_displacement=False)
        print(f"tuned:    {tuned}")
        print("previous: the same without dormancy and with velocity settling")
    print(f"defaults: {default}")
    print(
        f"{'n':>4} {'tuned RTF':>10} {'prev RTF':>9} {'t/p':>5} {'default RTF':>12} "
        f"{'t/d':>6} {'tuned steps/s':>14} {'in box t/p/d':>15} {'wall RTF t/p':>13} "
        f"{'overlap mm t/p/d':>17}"
        + (f" {'against RTF':>12} {'t/a':>5} {'in box a':>8}" if args.against else "")
    )
    for n in (int(x) for x in args.counts.split(",")):
        reps = args.repeats if n <= 200 else max(1, args.repeats // 3)
        rows: dict[str, list] = {"t": [], "p": [], "d": [], "a": []}
        for k in range(reps):  # alternate the settings on the same seeds
            rows["t"].append(plough(tuned, n, seed=k))
            if args.against:
                rows["a"].append(plough_in(args.against, n, seed=k))
            if not args.no_previous:
                rows["p"].append(plough(previous, n, seed=k))
            if n <= args.baseline_max and not args.no_previous:
                rows["d"].append(plough(default, n, seed=k))

        def med(key: str, i: int, rows: dict[str, list] = rows) -> float:
            return statistics.median(r[i] for r in rows[key]) if rows[key] else float("nan")

        def ratio(a: str, b: str, rows: dict[str, list] = rows) -> float:
            if not rows[b]:
                return float("nan")
            return statistics.median(x[1] / y[1] for x, y in zip(rows[a], rows[b], strict=True))

        print(
            f"{n:>4} {med('t', 1):>10.2f} {med('p', 1):>9.2f} {ratio('t', 'p'):>5.2f} "
            f"{med('d', 1):>12.2f} {ratio('t', 'd'):>6.2f} {med('t', 0):>14.0f} "
            f"{med('t', 2):>5.0f}/{med('p', 2):<4.0f}/{med('d', 2):<4.0f} "
            f"{med('t', 3):>6.2f}/{med('p', 3):<6.2f} "
            f"{med('t', 4):>5.2f}/{med('p', 4):<5.2f}/{med('d', 4):<5.2f}"
            + (
                f" {med('a', 1):>12.2f} {ratio('t', 'a'):>5.2f} {med('a', 2):>8.0f}"
                if args.against
                else ""
            )
        )
    if args.arms:
        arm_rtf = [plough(tuned, 140, seed=k, mode="arms")[1] for k in range(args.repeats)]
        kin_rtf = [plough(tuned, 140, seed=k)[1] for k in range(args.repeats)]
        print(f"kinematic mode, 140 particles: RTF {statistics.median(kin_rtf):.2f}")
        print(f"arms mode, 140 particles: RTF {statistics.median(arm_rtf):.2f}")
    if args.shapes:
        disc = tuned.with_changes(particle_shape="cylinder")
        pairs = [(plough(tuned, 140, seed=k)[1], plough(disc, 140, seed=k)[1]) for k in range(2)]
        print(
            f"140 particles, sphere RTF {statistics.median(a for a, _ in pairs):.2f}, disc RTF "
            f"{statistics.median(b for _, b in pairs):.2f}, sphere/disc "
            f"{statistics.median(a / b for a, b in pairs):.2f}"
        )
    for n, mode in (
        () if args.no_render else ((140, "kinematic"), (500, "kinematic"), (140, "arms"))
    ):
        t = render_times(n, 7, mode)
        print(
            f"render 640x480, {n} particles, {mode}: TinyRenderer {1000 * t['tiny']:.1f} ms, "
            f"raster {1000 * t['raster']:.1f} ms (CPU medians), tiny/raster "
            f"{t['tiny'] / t['raster']:.1f}x"
        )


if __name__ == "__main__":
    main()
