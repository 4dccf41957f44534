"""Benchmark of one closed-loop episode's wall time, split by what it is spent on.

Runs ``twin.rollout.EpisodeRunner`` episodes (herd strategy, 140 candies by default,
``--mode`` arms by default, perception from the image) in two configurations on the same
seeds in the same run, alternating: with ``--compare clearance`` ``before`` (a dormant
clearance of 3 cm, as on main at 9c9b565) and ``after`` (2 cm); with ``--compare pairs``
(the default) ``before`` (the
tuned physics as on main at 22d3a55: frozen particles keep their pairs with the table and
each other, ``PhysicsSettings(dormant_pairs_filtered=False)``) and ``after`` (the tuned
physics: frozen particles out of the static pairs, ``twin.dormancy``); with ``--compare
physics`` ``before`` without dormant particles and settling on velocities
(``PhysicsSettings(dormancy=False, settle_on_displacement=False)``) and ``after`` the tuned
physics; with ``--compare renderer`` the renderer ``tiny`` (PyBullet's TinyRenderer) and
``raster`` (``twin.raster``). The split's parts, timed from outside and exclusive (they add
up to the episode's time), are those of ``episode_split.PATCHES`` (physics, dormancy,
settling, tool motion, arm planning and play, clear view, render, perception, planning,
MPC, other).

It also checks whether the two configurations' report rows agree apart from wall times (and
says where they differ: dormancy changes the chaotic granular flow a little, and the
renderers' frames differ in shading and a few boundary pixels, so the loop may take another
path). Times are CPU seconds of
the episode's thread (robust to the other jobs on a shared machine; wall and the CPU time of
worker threads are printed too); the ratio is measured side by side. Table I projects 320
episodes (the paper's strategies x 50 seeds at the current mode) x the median episode CPU
time (all threads) / 2 workers (NOTES.md: two processes on the 2 cores give 1.56-1.87x one,
so the real wall is up to ~25 % longer).

With ``--against DIR`` the two configurations are instead the checkout at ``DIR`` (its
``.venv`` and ``benchmarks/``, in a subprocess, its default ``CellConfig``) and this one
(default ``CellConfig``): the comparison for code changes that no setting reproduces (e.g.
``--against /path/to/main``).

Run: ``.venv/bin/python benchmarks/bench_episode.py [--seeds 0,1] [--particles 140]
[--mode arms|kinematic] [--compare pairs|physics|renderer] [--against DIR]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

from episode_split import SplitTimer, json_from_checkout, patched

from twin import cell
from twin.episode import EpisodeConfig
from twin.physics import PhysicsSettings
from twin.rollout import EpisodeRunner

TABLE1_EPISODES = 320

VARIANTS: dict[str, dict[str, cell.CellConfig]] = {
    "clearance": {
        "before": cell.CellConfig(physics=PhysicsSettings(dormant_clearance_m=0.03)),
        "after": cell.CellConfig(),
    },
    "pairs": {
        "before": cell.CellConfig(physics=PhysicsSettings(dormant_pairs_filtered=False)),
        "after": cell.CellConfig(),
    },
    "physics": {
        "before": cell.CellConfig(
            physics=PhysicsSettings(dormancy=False, settle_on_displacement=False)
        ),
        "after": cell.CellConfig(),
    },
    "renderer": {"tiny": cell.CellConfig(renderer="tiny"), "raster": cell.CellConfig()},
}
"""The configurations each ``--compare`` runs side by side (baseline first)."""


def run(
    seed: int, particles: int, cell_config: cell.CellConfig, mode: str, max_actions: int = 80
) -> tuple[dict[str, Any], dict]:
    """One episode: (report row, {part: CPU seconds} with ``total``, ``other`` and ``wall``)."""
    timer = SplitTimer()
    config = EpisodeConfig(
        seed=seed, strategy="herd", particles=particles, mode=mode, max_actions=max_actions
    )
    with patched(timer):
        runner = EpisodeRunner(config, cell_config)
        runner.strategy.plan = timer.wrap("strategy", runner.strategy.plan)  # type: ignore[method-assign]
        runner.task_planner.decide = timer.wrap("task planning", runner.task_planner.decide)  # type: ignore[method-assign]
        t0, p0, w0 = time.thread_time(), time.process_time(), time.perf_counter()
        row = runner.run().row
        total = time.thread_time() - t0
        process, wall = time.process_time() - p0, time.perf_counter() - w0
    split = timer.split(total)
    split["total"] = total
    split["other threads"] = process - total
    split["wall"] = wall
    return row, split


def run_in(
    checkout: Path, seed: int, particles: int, mode: str, max_actions: int = 80
) -> tuple[dict[str, Any], dict]:
    """``run`` with the default ``CellConfig`` in the checkout at ``checkout`` (its ``.venv``
    and ``benchmarks/bench_episode.py``), in a subprocess: (report row, split)."""
    code = (
        "import json, bench_episode; from twin import cell; "
        f"row, split = bench_episode.run({seed}, {particles}, cell.CellConfig(), {mode!r}, "
        f"{max_actions}); print(json.dumps([row, split], default=str))"
    )
    row, split = json_from_checkout(checkout, code)
    return row, split


def strip_wall(row: dict[str, Any]) -> dict[str, Any]:
    """The row without wall-clock fields (what must not depend on speed)."""
    out = {k: v for k, v in row.items() if k != "wall_time_s"}
    out["action_trace"] = [
        {k: v for k, v in a.items() if k not in ("mpc_solve_s",)} for a in row["action_trace"]
    ]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--particles", type=int, default=140)
    ap.add_argument("--mode", default="arms", choices=("kinematic", "arms"))
    ap.add_argument("--max-actions", type=int, default=80)
    ap.add_argument(
        "--compare",
        default="pairs",
        choices=tuple(VARIANTS),
        help="clearance: dormant clearance 3 vs 2 cm; pairs: frozen particles with vs without "
        "their static pairs; physics: without vs "
        "with dormant particles; renderer: tiny vs raster (tuned physics)",
    )
    ap.add_argument("--against", type=Path, help="compare with the checkout at this path")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    variants: dict[str, Any] = VARIANTS[args.compare]
    if args.against:
        variants = {"against": args.against, "this": cell.CellConfig()}
    splits: dict[str, list[dict]] = {name: [] for name in variants}
    for seed in seeds:
        rows = {}
        for name, config in variants.items():
            if isinstance(config, Path):
                row, split = run_in(config, seed, args.particles, args.mode, args.max_actions)
            else:
                row, split = run(seed, args.particles, config, args.mode, args.max_actions)
            rows[name] = json.loads(json.dumps(row, default=str))  # as run_in's rows
            splits[name].append(split)
            print(
                f"seed {seed} {name:>6}: {split['total']:6.1f} s CPU ({split['wall']:.1f} s "
                f"wall), sim "
                f"{row['sim_time_s']:6.1f} s, in box {row['particles_in_box']}/"
                f"{row['particles_total']}, actions {row['actions']}, {row['stop_reason']}"
            )
        first, second = variants
        a, b = strip_wall(rows[first]), strip_wall(rows[second])
        diff = sorted(k for k in a if a[k] != b[k])
        verdict = "identical" if not diff else "differ in " + ", ".join(diff)
        print(f"seed {seed}: rows {first} vs {second} {verdict}")
    first, second = variants
    skip = {"total", "wall", "other threads"}
    parts = sorted({p for s in splits[first] + splits[second] for p in s} - skip)
    parts.sort(key=lambda p: -statistics.median(s.get(p, 0.0) for s in splits[first]))
    print(f"\nper-episode split, median over seeds {seeds} (CPU seconds, share)")
    print(f"{'part':>17} {first:>14} {second:>14}")
    for part in [*parts, "total", "other threads"]:
        cells = []
        for name in variants:
            v = statistics.median(s.get(part, 0.0) for s in splits[name])
            tot = statistics.median(s["total"] for s in splits[name])
            cells.append(f"{v:7.2f} {100 * v / tot:5.1f}%")
        print(f"{part:>17} {cells[0]:>14} {cells[1]:>14}")

    def cpu(s: dict) -> float:
        return s["total"] + s["other threads"]

    ratio = statistics.median(
        cpu(a) / cpu(b) for a, b in zip(splits[first], splits[second], strict=True)
    )
    for name in variants:
        med = statistics.median(cpu(s) for s in splits[name])
        print(
            f"Table I projected ({name}): {TABLE1_EPISODES} x {med:.1f} s CPU / 2 workers = "
            f"{TABLE1_EPISODES * med / 2 / 60:.1f} min"
        )
    print(f"episode CPU time (all threads) {first}/{second}: {ratio:.2f}x")


if __name__ == "__main__":
    main()
