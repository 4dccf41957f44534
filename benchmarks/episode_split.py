"""Where an episode's time goes: the split timer, the table of timed parts, ``patched()``.

Shared by ``bench_episode.py`` and ``bench_arms.py`` (both import it as a sibling module:
they run as scripts from ``benchmarks/``). Timers wrap the loop's parts from outside
(nothing in the twin or the planner is changed) and are exclusive: a part's time excludes
the timed parts it calls, so the split adds up to the episode's time. The parts
(``PATCHES``):

- ``physics``: ``HerdingCell._step_physics`` (every ``stepSimulation`` of a stroke, a grasp,
  an arm's motion and the settling waits; inside ``HerdingCell._settle`` booked as
  ``physics, settling``);
- ``dormancy``: ``Dormancy.update`` (freezing and waking particles, every few steps);
- ``reset``: building the world and its settling steps (``HerdingCell.reset``);
- ``settle checks``: ``twin.world.particle_max_speed``; ``state reads``:
  ``twin.world.particle_positions``;
- ``tool motion``: the rigs' ``follow``/``check_reachable``/``park`` (targets, constraints and
  the arms' trajectory play-back);
- ``arm planning``: ``ArmRig.stroke_check``/``transit_joints``/``_vertical``/``park_route``
  and ``ArmKinematics.park_joints`` (IK and ``planner.feasibility``);
- ``arm play``: ``ArmRig._set_q``, ``_count_touches``, ``_at_rest``, ``_clears`` and
  ``_near_particles`` (per-step joint resets and the checks of the moves through the air);
- ``clear view``: ``ArmRig.hides_view`` (the arms' shapes projected onto the table);
- ``render``: ``TopDownCamera.render``; ``perception``: detection, homography and scene
  (``perceive_image``, ``perceive``, ``VisionCheck.check``, ``TaskSession.check``);
- ``task planning``: knowledge graph and task planner (``plan_step.observe``,
  ``TaskSession.decide``); ``strategy``: the strategy's ``plan`` without the MPC (wrapped per
  runner by the benchmark); ``MPC``: ``MPCRefiner.refine``; ``stroke planning``:
  ``plan_step.plan_stroke``;
- ``other`` (computed by the caller): the rest (bookkeeping, records, Python).

Times are CPU seconds of the episode's thread (``time.thread_time``): robust to the other
jobs on a shared machine.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from planner.loop import plan_step as one_loop
from planner.mpc import MPCRefiner
from planner.tasks import vision
from planner.tasks.session import TaskSession
from twin import arms, camera, cell, dormancy, rollout, tools, world


class SplitTimer:
    """Exclusive CPU time per part: a part's own time, minus the timed parts it calls.

    CPU time of the episode's thread (``time.thread_time``), not wall: the machine is
    shared, and wall time charges other jobs' load to whichever part happened to be running;
    not the process's either, whose spinning BLAS/OpenCV worker threads would be charged to
    whatever runs next. Physics inside ``HerdingCell._settle`` is booked as
    ``physics, settling``. The CPU time one timed call costs its caller (the clock reads)
    is measured once and booked as ``timer overhead`` (``calls * overhead_s``).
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
        """``fn`` timed as ``part``."""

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
        """``fn`` marked as settling: the physics it runs is booked as ``physics, settling``."""

        def marked(*args: Any, **kwargs: Any) -> Any:
            self._settling += 1
            try:
                return fn(*args, **kwargs)
            finally:
                self._settling -= 1

        return marked

    def split(self, total_s: float) -> dict[str, float]:
        """The parts' CPU seconds with ``timer overhead`` and ``other`` (``total_s`` minus
        every part) added."""
        out = dict(self.totals)
        out["timer overhead"] = self.calls * self.overhead_s
        out["other"] = total_s - sum(out.values())
        return out


PATCHES: list[tuple[str, Any, str]] = [
    ("physics", cell.HerdingCell, "_step_physics"),
    ("dormancy", dormancy.Dormancy, "update"),
    ("reset", cell.HerdingCell, "reset"),
    ("settle checks", world, "particle_max_speed"),
    ("state reads", world, "particle_positions"),
    ("tool motion", tools.KinematicRig, "follow"),
    ("tool motion", tools.KinematicRig, "park"),
    ("tool motion", tools.KinematicRig, "check_reachable"),
    ("tool motion", arms.ArmRig, "follow"),
    ("tool motion", arms.ArmRig, "park"),
    ("tool motion", arms.ArmRig, "check_reachable"),
    ("arm planning", arms.ArmRig, "stroke_check"),
    ("arm planning", arms.ArmRig, "transit_joints"),
    ("arm planning", arms.ArmRig, "_vertical"),
    ("arm planning", arms.ArmRig, "park_route"),
    ("arm planning", arms.ArmKinematics, "park_joints"),
    ("arm play", arms.ArmRig, "_set_q"),
    ("arm play", arms.ArmRig, "_count_touches"),
    ("arm play", arms.ArmRig, "_at_rest"),
    ("arm play", arms.ArmRig, "_resting"),
    ("arm play", arms.ArmRig, "_clears"),
    ("arm play", arms.ArmRig, "_near_particles"),
    ("clear view", arms.ArmRig, "hides_view"),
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
"""(part, class or module, attribute) of every timed function; a method is patched on the
class of the MRO that defines it (``ArmRig``'s planning methods live in the ``ArmPlanning``
mixin); an attribute nothing defines (renamed or removed) is skipped."""


def _definer(owner: Any, name: str) -> Any:
    """The class in ``owner``'s MRO (or the module ``owner``) that defines ``name``, or None."""
    for candidate in getattr(owner, "__mro__", (owner,)):
        if name in vars(candidate):
            return candidate
    return None


@contextmanager
def patched(timer: SplitTimer) -> Iterator[None]:
    """Wrap every part in ``PATCHES`` with ``timer`` (and mark ``HerdingCell._settle`` as
    settling) for the duration; the originals are put back after."""
    saved = []
    for part, cls_or_module, name in PATCHES:
        owner = _definer(cls_or_module, name)
        if owner is None:
            continue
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


def json_from_checkout(checkout: Path, code: str) -> Any:
    """Run Python ``code`` (which prints one JSON value on its last line) in another checkout
    of the project, with that checkout's ``.venv`` and ``benchmarks/`` on its path, in a
    subprocess: the value, decoded. The benchmarks' ``--against DIR`` runs."""
    python = Path(checkout) / ".venv" / "bin" / "python"
    done = subprocess.run(
        [str(python), "-c", "import sys; sys.path.insert(0, 'benchmarks'); " + code],
        cwd=checkout,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])
