"""Arms mode against kinematic mode on the same seeds: wall time, sim time and where it goes.

Usage: python benchmarks/bench_arms.py [--seeds 0:3] [--particles N] [--rtf-repeats 3]
[--against DIR]

Per seed, both modes run the same closed-loop episode (herd strategy, camera perception,
the particle count ``sheepdog eval`` draws for that seed unless ``--particles`` is given)
one after the other. Printed side by side: wall and CPU seconds, simulated seconds, actions,
delivered, link touches and the stop reason, and the ratios arms / kinematic (target: wall
<= 1.5x). The split (CPU seconds of the episode's thread, exclusive: a part excludes the
timed parts it calls) shows where each mode spends its time:

the parts of ``episode_split.PATCHES`` (physics, dormancy, settling, tool motion, arm
planning: IK and ``planner.feasibility``; arm play: joint resets and the air moves' checks;
clear view; render, perception, planning, MPC; other: the rest).

With ``--against DIR`` each seed's two episodes also run in the checkout at ``DIR`` (its
``.venv`` and its ``benchmarks/bench_arms.py``, in a subprocess, right after this checkout's):
printed are that checkout's rows and ratio too, this checkout's arms wall over that one's,
and whether the two checkouts' report rows agree field by field (wall and CPU fields aside:
a bit-identical change gives ``same``).

Then the arms cell's real-time factor at 140 particles on a grasp and four herd strokes
(``rtf``): stepped simulated seconds over the CPU seconds of the physics steps alone
(``physics RTF``, target >= 3; physics here: the steps, settling and dormancy), all
simulated seconds (with the air moves' skipped steps) over the same, and over the whole
actions (IK, planning and touch counting included), for both modes in the same run
(kinematic is the baseline, in its default configuration).
Seeds 1000.. are test seeds, 0..49 development seeds. Times are CPU time of this thread
where said (robust to other jobs on the shared machine); wall is printed too.

Measured (test seeds 1000..1002, machine loaded to 6-9 on 2 cores, so wall is noisy):
main at 1dd37a8: arms / kinematic CPU 5.20x and 2.44x (seeds 1000, 1001), sim 3.42x and
2.00x, arm planning 32.7 s and physics 21.2 s of the arms episode's CPU. This branch: CPU
1.55x / 1.26x / 1.14x (median 1.26x), wall 1.08x median, sim 2.29x / 1.99x / 1.90x, arm
planning 2.0 s, physics 15.7 s (kinematic 13.5 s); physics RTF at 140: arms 7.97 (stepped
seconds), 10.9 with the skipped air moves, whole actions 9.5 (kinematic 8.25 / 7.87).

Measured 2026-12-24 (development seeds 3..5, load 7-10 on 2 cores, branch phys3: frozen
particles out of the static pairs, the arms' checks batched): arms / kinematic CPU 1.68x /
1.84x / 1.73x (median 1.73x), wall median 1.63x, sim 1.80x / 2.01x / 2.53x; every candy in
the box in both modes on all three. Split on seeds 3, 4 (median, CPU s, kinematic / arms):
physics 4.38 / 6.00, dormancy 2.20 / 2.84, arm planning 0 / 3.96, arm play 0 / 1.54, MPC
1.12 / 1.16. Physics RTF at 140: arms 7.92 (stepped seconds), 10.86 with the skipped air
moves, whole actions 9.20 (kinematic 6.79 / 6.37).

Measured 2026-12-25 (development seeds 3..5, ``--rtf-repeats 1``, main at 9c9b565 and branch
armwall run back to back twice, A B A B, load 3.5-6.6 on 2 cores): wall median arms /
kinematic main 1.85x then 1.60x, this branch 1.46x then 1.31x (per seed 1.15 / 1.46 / 1.51x
and 1.18 / 1.81 / 1.31x; CPU 1.49x and 1.34x against main's 1.81x and 1.67x). Arms split
(CPU s, median, main -> branch in the first pair): arm planning 2.88 -> 1.27 (batched IK
chains, the path's IK shared by the branches' checks, coarse checks without unused detail,
the scored check kept for execution), physics 6.13 -> 5.04 and dormancy 2.02 -> 1.74 (air
moves skip their steps by the settling rule and near the walls only, rack legs skipped; the
arms episodes now step fewer times than kinematic ones, seed 5 13901 against 15905 steps,
but each costs more: a settled 140-candy cell steps in 43 us with the two UR3 multibodies,
16 us without them). Kinematic rows are unchanged. Seed 4 stays the slowest (65 arms
actions against 57, 408 simulated seconds against 178).

Measured 2026-12-25 (branch armcost: the UR3 multibodies asleep in Bullet, the clearance's
boxes batched; ``--against /work/main``, development seeds 3..5, ``--rtf-repeats 1``, load
7-10 on 2 cores, so wall is noise): arms / kinematic here wall 1.14 / 1.89 / 1.27x (median
1.27x), CPU 1.19 / 1.75 / 1.31x (median 1.31x); main in the same run wall 1.77 / 1.53 /
1.04x (median 1.53x), CPU 1.22 / 1.75 / 1.25x; an earlier run of the sleep alone gave here
wall median 1.72x, main 1.16x: at this load the episode ratios are noise either way.
Kinematic reports identical to main's; arms reports differ (the arms' sleep probably changes
the solver's batches, so the episodes part: seed 4 69 actions and 406 s against main's 61
and 366 s). Paired by physics alone (``rtf("arms")``, main and this branch alternated three
times, load 5-6): physics RTF 9.88 / 9.76 / 8.60 on main against 10.62 / 11.17 / 10.97 here,
whole actions 12.8 / 12.8 / 11.1 against 13.7 / 14.6 / 14.3; a settled 140-candy cell's step
41-67 us on main against 18-26 us here. The simulated seconds arms add are air moves
(transit, drop, lift, park beside the table: ~6 s a stroke, teleports in kinematic mode),
mostly skipped by ``ArmRig._play``; what costs wall is the number of actions.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
from episode_split import SplitTimer, json_from_checkout, patched

from planner.tasks.actions import Grasp, Herd
from twin import cell
from twin.batch.spec import JobSpec
from twin.episode import EpisodeConfig
from twin.rollout import EpisodeRunner

MODES = ("kinematic", "arms")
TIMING_FIELDS = ("wall_time_s",)
ACTION_TIMING_FIELDS = ("mpc_solve_s",)
"""Report fields, and fields of the ``action_trace`` entries, that measure the run rather
than the episode (left out by ``report_differences``)."""


def episode(seed: int, mode: str, particles: int) -> tuple[dict[str, Any], dict[str, float]]:
    """One episode: (report row, split with ``cpu``, ``wall`` and ``other``)."""
    split = SplitTimer()
    config = EpisodeConfig(seed=seed, strategy="herd", particles=particles, mode=mode)
    with patched(split):
        t0, w0 = time.thread_time(), time.perf_counter()
        row = EpisodeRunner(config).run().row
        cpu, wall = time.thread_time() - t0, time.perf_counter() - w0
    out = split.split(cpu)
    out["cpu"], out["wall"] = cpu, wall
    return row, out


def episode_in(checkout: Path, seed: int, mode: str, particles: int) -> tuple[dict, dict]:
    """``episode(seed, mode, particles)`` run by the checkout at ``checkout`` (its ``.venv``
    and its ``benchmarks/bench_arms.py``) in a subprocess: the same pair, through JSON."""
    code = (
        "import json, bench_arms; "
        f"print(json.dumps(bench_arms.episode({seed}, {mode!r}, {particles}), default=str))"
    )
    row, split = json_from_checkout(checkout, code)
    return row, split


def report_differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """The report fields in which rows ``a`` and ``b`` differ, compared as JSON text (a row
    read back from a subprocess compares equal to the one it was made from), the fields
    that time the run left out (``TIMING_FIELDS``, ``ACTION_TIMING_FIELDS``)."""

    def text(row: dict[str, Any], key: str) -> str:
        value = row.get(key)
        if key == "action_trace" and isinstance(value, list):
            value = [
                {k: v for k, v in e.items() if k not in ACTION_TIMING_FIELDS}
                if isinstance(e, dict)
                else e
                for e in value
            ]
        return json.dumps(value, default=str, sort_keys=True)

    keys = sorted((set(a) | set(b)) - set(TIMING_FIELDS))
    return [k for k in keys if text(a, k) != text(b, k)]


def rtf(mode: str, particles: int = 140, seed: int = 0) -> tuple[float, float, float]:
    """(physics RTF, physics RTF with skipped steps, action RTF) over a grasp and four herd
    strokes: the simulated seconds that were stepped per CPU second of the physics steps;
    all simulated seconds (those the arms' moves through the air skip too) per CPU second
    of the physics steps; and all simulated seconds per CPU second of the whole ``step``
    calls (IK, planning and touch counting included)."""
    split = SplitTimer()
    with patched(split), cell.HerdingCell(cell.CellConfig(mode=mode, particles=particles)) as c:
        c.reset(seed=seed)
        split.totals.clear()
        sim = cpu = 0.0
        strokes = [Grasp("left")] + [
            Herd("left", np.array([[-0.25, y], [-0.05, y + 0.02], [0.05, 0.0]]))
            for y in (-0.10, -0.03, 0.04, 0.10)
        ]
        for action in strokes:
            t0 = time.thread_time()
            _, _, _, _, info = c.step(action)
            cpu += time.thread_time() - t0
            sim += info["sim_time_s"]
        skipped = getattr(c._rig, "skipped_steps", 0) * c.config.physics.time_step_s
    phys = sum(v for k, v in split.totals.items() if k.startswith("physics") or k == "dormancy")
    return (sim - skipped) / phys, sim / phys, sim / cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:3", help="A:B, development seeds 0..49")
    ap.add_argument("--particles", type=int, default=None, help="default: as sheepdog eval")
    ap.add_argument("--rtf-repeats", type=int, default=3)
    ap.add_argument("--no-episodes", action="store_true", help="only the RTF")
    ap.add_argument("--against", type=Path, help="also run each seed in this checkout")
    args = ap.parse_args()
    a, b = (int(v) for v in args.seeds.split(":"))
    spec = JobSpec(seeds=(a, b))
    ratios: dict[str, list[float]] = {"wall": [], "cpu": [], "sim": []}
    against: dict[str, list[float]] = {"wall": [], "arms/against": []}
    splits: dict[str, list[dict[str, float]]] = {m: [] for m in MODES}
    for seed in [] if args.no_episodes else range(a, b):
        n = args.particles or spec.particle_count(seed)
        rows = {}
        for mode in MODES:
            row, split = episode(seed, mode, n)
            rows[mode] = (row, split)
            splits[mode].append(split)
            print(
                f"seed {seed} {mode:9s} wall {split['wall']:6.1f} s  cpu {split['cpu']:6.1f} s  "
                f"sim {row['sim_time_s']:6.1f} s  actions {row['actions']:3d}  delivered "
                f"{row['particles_in_box']}/{row['particles_total']}  link touches "
                f"{row.get('link_touches', 0)}  stop {row['stop_reason']}",
                flush=True,
            )
        (rk, sk), (ra, sa) = rows["kinematic"], rows["arms"]
        r = {
            "wall": sa["wall"] / sk["wall"],
            "cpu": sa["cpu"] / sk["cpu"],
            "sim": ra["sim_time_s"] / rk["sim_time_s"],
        }
        for k, v in r.items():
            ratios[k].append(v)
        print(
            f"seed {seed} arms / kinematic: wall {r['wall']:.2f}x  cpu {r['cpu']:.2f}x  "
            f"sim {r['sim']:.2f}x",
            flush=True,
        )
        if args.against:
            other = {m: episode_in(args.against, seed, m, n) for m in MODES}
            for mode in MODES:
                row, split = other[mode]
                diff = report_differences(rows[mode][0], row)
                print(
                    f"seed {seed} {mode:9s} against: wall {split['wall']:6.1f} s  cpu "
                    f"{split['cpu']:6.1f} s  sim {row['sim_time_s']:6.1f} s  report "
                    + ("same" if not diff else "differs in " + ", ".join(diff)),
                    flush=True,
                )
            ok, oa = other["kinematic"][1], other["arms"][1]
            against["wall"].append(oa["wall"] / ok["wall"])
            against["arms/against"].append(sa["wall"] / oa["wall"])
            print(
                f"seed {seed} against arms / kinematic: wall {against['wall'][-1]:.2f}x;  "
                f"arms wall here / against {against['arms/against'][-1]:.2f}x",
                flush=True,
            )
    if ratios["wall"]:
        print(
            "median arms / kinematic: "
            + "  ".join(f"{k} {statistics.median(v):.2f}x" for k, v in ratios.items())
            + "  (target: wall <= 1.5x)"
        )
        if against["wall"]:
            print(
                f"median against arms / kinematic: wall {statistics.median(against['wall']):.2f}x"
                f"  arms wall here / against {statistics.median(against['arms/against']):.2f}x"
            )
        parts = sorted({p for m in MODES for s in splits[m] for p in s} - {"cpu", "wall"})
        parts.sort(key=lambda p: -statistics.median(s.get(p, 0.0) for s in splits["arms"]))
        print("per-episode split, median over seeds (CPU seconds of the episode's thread)")
        print(f"{'part':>14} {'kinematic':>10} {'arms':>10}")
        for part in [*parts, "cpu", "wall"]:
            k, m = (statistics.median(s.get(part, 0.0) for s in splits[mode]) for mode in MODES)
            print(f"{part:>14} {k:10.2f} {m:10.2f}")
    for mode in MODES:
        runs = [rtf(mode) for _ in range(args.rtf_repeats)]
        phys, skip, act = (statistics.median(r[i] for r in runs) for i in range(3))
        print(
            f"RTF {mode:9s} at 140 particles: physics {phys:.2f} (>= 3; stepped seconds), "
            f"with skipped air moves {skip:.2f}, whole actions {act:.2f}"
        )


if __name__ == "__main__":
    main()
