"""Benchmark of one closed-loop episode's wall time, split by what it is spent on.

Runs ``twin.rollout.EpisodeRunner`` episodes (herd strategy, 140 candies by default,
kinematic mode, perception from the image) in two configurations on the same seeds in the
same run, alternating: with ``--compare physics`` (the default) ``before`` (the tuned physics
as it was: no dormant particles, settling on velocities; ``PhysicsSettings(dormancy=False,
settle_on_displacement=False)``) and ``after`` (the tuned physics, ``twin.dormancy``); with
``--compare renderer`` the renderer ``tiny`` (PyBullet's TinyRenderer) and ``raster``
(``twin.raster``). Timers wrap the loop's parts from outside
(nothing in the twin is changed) and are exclusive: a part's time excludes the parts it
calls, so the split adds up to the episode's wall time:

- ``physics``: ``HerdingCell._step_physics`` (every ``stepSimulation`` of a stroke, a grasp
  and the settling waits);
- ``reset``: building the world and its settling steps (``HerdingCell.reset``);
- ``settle checks``: ``twin.world.particle_max_speed``; ``state reads``:
  ``twin.world.particle_positions``;
- ``tool motion``: the rigs' ``follow``/``check_reachable``/``park`` (targets, constraints, IK);
- ``render``: ``TopDownCamera.render``; ``perception``: detection, homography and scene
  (``perceive_image``, ``perceive``, ``VisionCheck.check``);
- ``task planning``: knowledge graph and task planner (``TaskSession.decide``);
  ``strategy``: the strategy's ``plan`` without the MPC; ``MPC``: ``MPCRefiner.refine``;
  ``stroke planning``: ``planner.stroke.plan_stroke`` (the timed stroke the loop executes);
- ``other``: the rest (bookkeeping, records, Python).

It also checks whether the two configurations' report rows agree apart from wall times (and
says where they differ: dormancy changes the chaotic granular flow a little, and the
renderers' frames differ in shading and a few boundary pixels, so the loop may take another
path). Times are CPU seconds of
the episode's thread (robust to the other jobs on a shared machine; wall and the CPU time of
worker threads are printed too); the ratio is measured side by side. Table I projects 320
episodes (the paper's strategies x 50 seeds at the current mode) x the median episode CPU
time (all threads) / 2 workers (NOTES.md: two processes on the 2 cores give 1.56-1.87x one,
so the real wall is up to ~25 % longer).

Run: ``.venv/bin/python benchmarks/bench_episode.py [--seeds 0,1] [--particles 140]
[--compare physics|renderer]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any

from planner.loop import plan_step as one_loop
from planner.mpc import MPCRefiner
from planner.tasks import vision
from planner.tasks.session import TaskSession
from twin import arms, camera, cell, rollout, tools, world
from twin.episode import EpisodeConfig
from twin.physics import PhysicsSettings
from twin.rollout import EpisodeRunner

TABLE1_EPISODES = 320

VARIANTS: dict[str, dict[str, cell.CellConfig]] = {
    "physics": {
        "before": cell.CellConfig(
            physics=PhysicsSettings(dormancy=False, settle_on_displacement=False)
        ),
        "after": cell.CellConfig(),
    },
    "renderer": {"tiny": cell.CellConfig(renderer="tiny"), "raster": cell.CellConfig()},
}
"""The configurations each ``--compare`` runs side by side (baseline first)."""


class SplitTimer:
    """Exclusive CPU time per part: a part's own time, minus the timed parts it calls.

    CPU time of the episode's thread (``time.thread_time``), not wall: the machine is
    shared, and wall time charges other jobs' load to whichever part happened to be running;
    not the process's either, whose spinning BLAS/OpenCV worker threads would be charged to
    whatever runs next (their time is printed as ``other threads``). Physics
    inside ``HerdingCell._settle`` is booked as ``physics, settling``.
    """

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self.calls = 0
        self._stack: list[list[float]] = []
        self._settling = 0
        self.overhead_s = 0.0
        self.overhead_s = self._calibrate()

    def _calibrate(self, n: int = 20000) -> float:
        """CPU seconds one timed call costs its caller outside the callee's own window (the
        clock reads and bookkeeping): charged to ``timer overhead``, not to the caller."""
        inner = self.wrap("_inner", lambda: None)

        def outer() -> None:
            for _ in range(n):
                inner()

        self.wrap("_outer", outer)()
        per_call = max(0.0, self.totals["_outer"] / n)
        self.totals.clear()
        self.calls = 0
        return per_call

    def wrap(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._stack.append([0.0])
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.thread_time() - t0
                inner = self._stack.pop()[0]
                name = "physics, settling" if part == "physics" and self._settling else part
                self.totals[name] += dt - inner
                self.calls += 1
                if self._stack:
                    self._stack[-1][0] += dt + self.overhead_s

        return timed

    def settling(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def marked(*args: Any, **kwargs: Any) -> Any:
            self._settling += 1
            try:
                return fn(*args, **kwargs)
            finally:
                self._settling -= 1

        return marked


PATCHES: list[tuple[str, Any, str]] = [
    ("physics", cell.HerdingCell, "_step_physics"),
    ("reset", cell.HerdingCell, "reset"),
    ("settle checks", world, "particle_max_speed"),
    ("state reads", world, "particle_positions"),
    ("tool motion", tools.KinematicRig, "follow"),
    ("tool motion", tools.KinematicRig, "park"),
    ("tool motion", tools.KinematicRig, "check_reachable"),
    ("tool motion", arms.ArmRig, "follow"),
    ("tool motion", arms.ArmRig, "park"),
    ("tool motion", arms.ArmRig, "check_reachable"),
    ("render", camera.TopDownCamera, "render"),
    ("perception", rollout, "perceive_image"),
    ("perception", rollout, "perceive"),
    ("perception", vision.VisionCheck, "check"),
    ("perception", TaskSession, "check"),
    ("task planning", one_loop, "observe"),
    ("task planning", TaskSession, "decide"),
    ("stroke planning", one_loop, "plan_stroke"),
    ("MPC", MPCRefiner, "refine"),
]


@contextmanager
def patched(timer: SplitTimer):
    """Wrap every part in ``PATCHES`` with ``timer`` for the duration."""
    saved = []
    for part, owner, name in PATCHES:
        original = owner.__dict__[name]
        saved.append((owner, name, original))
        setattr(owner, name, timer.wrap(part, original))
    original = cell.HerdingCell.__dict__["_settle"]
    saved.append((cell.HerdingCell, "_settle", original))
    cell.HerdingCell._settle = timer.settling(original)  # type: ignore[method-assign]
    try:
        yield
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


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
    split = dict(timer.totals)
    split["timer overhead"] = timer.calls * timer.overhead_s
    split["other"] = total - sum(split.values())
    split["total"] = total
    split["other threads"] = process - total
    split["wall"] = wall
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
    ap.add_argument("--mode", default="kinematic", choices=("kinematic", "arms"))
    ap.add_argument("--max-actions", type=int, default=80)
    ap.add_argument(
        "--compare",
        default="physics",
        choices=("physics", "renderer"),
        help="physics: without vs with dormant particles (raster renderer); renderer: tiny vs "
        "raster (tuned physics)",
    )
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    variants = VARIANTS[args.compare]
    splits: dict[str, list[dict]] = {name: [] for name in variants}
    for seed in seeds:
        rows = {}
        for name, config in variants.items():
            row, split = run(seed, args.particles, config, args.mode, args.max_actions)
            rows[name] = row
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
