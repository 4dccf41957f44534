"""The observe -> plan -> convert -> execute loop that drives the cell.

One cycle: read a camera frame; ask the planning service for a plan; convert the refined
tool path (table frame) into TCP poses for the arm that reaches all of it (the arm holding
the tool first); take the tool from the rack if that arm does not hold it (returning the other
arm's tool first); execute the stroke; observe again. Any fault (camera lost, service
unreachable or erring, a plan that fails validation, an arm fault or overrun) trips the stop
latch, which stops both arms; the loop then ends and nothing further is sent until an operator
resets the latch. A watchdog thread trips the latch if the loop itself stalls.

The executor starts with both tools on their racks (the twin resets that way; on the real
cell the operator makes sure of it) and returns the tool at the end of a normal run.
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from clients.backend import RobotBackend
from clients.camera import Camera, Frame
from clients.config import CellConfig
from clients.errors import ClientError, NothingToPlan, RobotFault, SafetyViolation, ServiceFault
from clients.planning import PlanResult
from clients.poses import tool_path_to_tcp_poses
from clients.safety import SafetyGuard, StopLatch
from clients.ur_motion import drop_short_steps, expected_duration_s
from clients.watchdog import Watchdog

log = logging.getLogger(__name__)


class Planner(Protocol):
    """What the executor needs from the planning client (see ``clients.planning``)."""

    def plan_image(
        self, image_rgb: np.ndarray, H_table_pixel: np.ndarray, start: np.ndarray | None = None
    ) -> PlanResult: ...

    def plan_particles(
        self, centres: np.ndarray, radius_m: float, start: np.ndarray | None = None
    ) -> PlanResult: ...


@dataclass(frozen=True)
class CycleRecord:
    """What one cycle did."""

    cycle: int
    action: str
    arm: str
    waypoints: int
    status: str
    cohesiveness: float
    wall_time_s: float
    in_box: int | None = None


@dataclass(frozen=True)
class RunReport:
    """The outcome of :meth:`Executor.run`.

    Attributes:
        cycles: one record per executed cycle.
        stopped: the latch reason when a fault stopped the run, else None.
        finished: the reason a normal run ended ("cycles", "nothing to plan").
        live: whether real arms were driven.
    """

    cycles: tuple[CycleRecord, ...]
    stopped: str | None
    finished: str | None
    live: bool
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "live": self.live,
            "stopped": self.stopped,
            "finished": self.finished,
            "cycles": [c.__dict__ for c in self.cycles],
            **self.extra,
        }


class Executor:
    """Runs cycles against one backend.

    Args:
        config: the validated cell config.
        backend: a connected RobotBackend (twin or real arms).
        camera: the frame source.
        planner: the planning client.
        guard: the safety guard (the backend holds the same one).
        latch: the stop latch (the backend is subscribed to it).
    """

    def __init__(
        self,
        config: CellConfig,
        backend: RobotBackend,
        camera: Camera,
        planner: Planner,
        guard: SafetyGuard,
        latch: StopLatch,
    ) -> None:
        self._cfg = config
        self._backend = backend
        self._camera = camera
        self._planner = planner
        self._guard = guard
        self._latch = latch
        self.holding: str | None = None
        self._wd: Watchdog | None = None

    # -- conversion -----------------------------------------------------------------------
    def stroke_for(self, arm: str, states: np.ndarray) -> np.ndarray:
        """TCP poses (n, 6) in ``arm``'s base frame for a refined path, checked by the guard
        together with the lifted approach and retreat poses the backend adds.

        Raises:
            SafetyViolation: a pose (or its lifted twin) is outside the envelope or reach.
        """
        a, tool = self._cfg.arms[arm], self._cfg.tool
        poses = tool_path_to_tcp_poses(states, a.T_base_table, tool.height_m, tool.yaw_offset_rad)
        poses = drop_short_steps(poses, self._cfg.motion.min_step_m)
        if poses.shape[0] < 2:
            raise SafetyViolation("refined path is shorter than motion.min_step_m")
        lifted = poses[[0, -1]].copy()
        lifted[:, :3] += a.T_base_table[:3, 2] * tool.lift_m
        self._guard.check_poses(arm, np.concatenate([poses, lifted]))
        return poses

    def choose_arm(self, states: np.ndarray) -> tuple[str, np.ndarray]:
        """The arm that reaches the whole path: the one holding the tool if it can, else the
        one whose base is nearest the path. Raises SafetyViolation if none reaches it."""

        def distance(arm: str) -> float:
            T = self._cfg.arms[arm].T_base_table
            pts = np.column_stack([states[:, :2], np.zeros(states.shape[0])])
            return float(np.mean(np.linalg.norm((pts @ T[:3, :3].T + T[:3, 3])[:, :2], axis=1)))

        order = sorted(self._cfg.arms, key=lambda a: (a != self.holding, distance(a)))
        reasons = []
        for arm in order:
            try:
                return arm, self.stroke_for(arm, states)
            except SafetyViolation as exc:
                reasons.append(str(exc))
        raise SafetyViolation("no arm can execute the planned path: " + "; ".join(reasons))

    # -- the loop -------------------------------------------------------------------------
    def _allow(self, seconds: float) -> Any:
        if self._wd is None:
            return contextlib.nullcontext()
        return self._wd.allow(seconds)

    def _observe(self) -> Frame:
        with self._allow(self._cfg.camera.timeout_s + 1.0):
            return self._camera.read()

    def _plan(self, frame: Frame) -> PlanResult:
        """Ask for a plan; a failed or rejected one is retried ``service.retries`` times (the
        arms are idle and lifted meanwhile), then the fault stands."""
        svc = self._cfg.service
        attempt = 0
        while True:
            try:
                with self._allow(svc.timeout_s + 1.0):
                    return self._plan_once(frame)
            except ServiceFault as exc:
                attempt += 1
                if attempt > svc.retries:
                    raise
                log.warning("plan attempt %d failed (%s); retrying", attempt, exc)
                self._latch.check()

    def _plan_once(self, frame: Frame) -> PlanResult:
        if self._cfg.service.scene == "image":
            return self._planner.plan_image(frame.image, frame.H_table_pixel)
        from planner.calibration import pixels_to_table
        from planner.errors import NoParticlesFound
        from planner.perception import detect_particles

        try:
            det = detect_particles(frame.image)
        except NoParticlesFound as exc:
            raise NothingToPlan(str(exc)) from None
        centres = pixels_to_table(frame.H_table_pixel, det.centres_px)
        return self._planner.plan_particles(centres, self._cfg.workspace.particle_radius_m)

    def _motion_budget_s(self, poses: np.ndarray) -> float:
        s, m = self._cfg.safety, self._cfg.motion
        t = max(
            s.motion_timeout_min_s,
            s.motion_timeout_factor * expected_duration_s(poses, m.speed_mps, m.accel_mps2),
        )
        return t if self._backend.live else max(t, 120.0)  # the twin steps physics on this CPU

    def _rack_budget_s(self) -> float:
        budget = self._cfg.safety.motion_timeout_min_s * 2
        return budget if self._backend.live else max(budget, 120.0)

    def _ensure_tool(self, arm: str) -> None:
        if self.holding == arm:
            return
        if self.holding is not None:
            with self._allow(self._rack_budget_s()):
                self._backend.move_rack(self.holding, grasp=False)
            self.holding = None
        self._latch.check()
        with self._allow(self._rack_budget_s()):
            self._backend.move_rack(arm, grasp=True)
        self.holding = arm

    def cycle(self, index: int) -> CycleRecord:
        """One observe -> plan -> convert -> execute cycle. Raises ClientError on a fault."""
        t0 = time.monotonic()
        self._latch.check()
        frame = self._observe()
        self._latch.check()
        plan = self._plan(frame)
        if self._wd is not None:
            self._wd.kick()
        arm, poses = self.choose_arm(plan.states)
        for name in self._cfg.arms:
            st = self._backend.status(name)
            if not st.ok:
                raise RobotFault(st.describe())
        self._latch.check()  # e.g. the watchdog fired while we waited for the plan
        self._ensure_tool(arm)
        self._latch.check()
        m = self._cfg.motion
        with self._allow(self._motion_budget_s(poses)):
            self._backend.execute_path(arm, poses, m.speed_mps, m.accel_mps2)
        obs = getattr(self._backend, "last_observation", None)
        in_box = int(obs.in_box.sum()) if obs is not None else None
        rec = CycleRecord(
            index,
            plan.action,
            arm,
            int(poses.shape[0]),
            plan.status,
            plan.cohesiveness,
            time.monotonic() - t0,
            in_box,
        )
        log.info(
            "cycle %d: %s with the %s arm, %d waypoints", index, plan.action, arm, rec.waypoints
        )
        return rec

    # -- resuming after a stop (hook; the reconnect itself is the backend's) -------------
    def _resume(self) -> None:
        """Before a run's first cycle: reconnect the arms whose link or control script was
        lost (``backend.reconnect()``, which refuses while the latch is tripped, so only an
        operator's reset leads here). The cycle then starts from a fresh observation."""
        reconnect = getattr(self._backend, "reconnect", None)
        if reconnect is not None:
            self._latch.check()
            reconnect()

    def run(self, cycles: int | None = None) -> RunReport:
        """Run ``cycles`` cycles (None: until nothing is left to plan or a fault stops it)."""
        records: list[CycleRecord] = []
        finished: str | None = None
        wd = Watchdog(
            self._cfg.safety.watchdog_timeout_s,
            on_expire=self._latch.trip,
            on_alive=self._backend.keepalive,
        )
        self._wd = wd
        self._backend.heartbeat = wd.kick
        try:
            with wd:
                i = 0
                while cycles is None or i < cycles:
                    try:
                        if i == 0:
                            self._resume()
                        records.append(self.cycle(i))
                    except NothingToPlan as exc:
                        finished = f"nothing to plan: {exc}"
                        break
                    except ClientError as exc:
                        self._latch.trip(f"cycle {i}: {type(exc).__name__}: {exc}")
                        break
                    wd.kick()
                    i += 1
                else:
                    finished = "cycles"
                if finished is not None and self.holding is not None and not self._latch.tripped:
                    try:
                        with self._allow(self._rack_budget_s()):
                            self._backend.move_rack(self.holding, grasp=False)
                        self.holding = None
                    except ClientError as exc:
                        self._latch.trip(f"returning the tool: {exc}")
        except BaseException as exc:
            self._latch.trip(f"executor interrupted: {type(exc).__name__}")
            raise
        finally:
            self._backend.heartbeat = None
            self._wd = None
        rec = self._latch.record
        return RunReport(
            tuple(records),
            rec.reason if rec else None,
            None if rec else finished,
            self._backend.live,
        )


__all__ = ["CycleRecord", "Executor", "Planner", "RunReport"]
