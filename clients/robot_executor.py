"""The UR3 cell as the one loop's executor (``planner.loop``): over RTDE, or its dry run.

``RobotExecutor`` turns each planned stroke (table-frame tool poses with times) into TCP
poses in the executing arm's base frame with the same times, approved by the safety guard,
and hands them to the backend: ``UrRtdeBackend`` streams them to the arm, ``TwinBackend`` (the
dry run) has the twin's tool or UR3 follow exactly those commands. Grasp and release are the
taught rack moves; before a check (and a rack move) a tool a herding stroke left down on the
table is parked, out of the camera's view. Any fault (camera lost, arm fault, overrun, a
refused command) trips the stop latch with its type and message, which stops both arms, and
is raised to the loop as ``ExecutorStopped``: the loop ends keeping its records. A watchdog
trips the latch if the loop itself stalls. A ``planner.fence.FencedStroke`` is the fence arm's
lowering, the herding stroke, then ``backend.park`` of the fence arm, each approved first.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from clients.backend import RobotBackend
from clients.camera import Camera
from clients.config import CellConfig
from clients.errors import ClientError, RobotFault, SafetyViolation
from clients.poses import stroke_to_tcp_poses
from clients.safety import SafetyGuard, StopLatch
from clients.watchdog import Watchdog
from planner.fence import FencedStroke
from planner.loop.protocol import ExecutionRefused, ExecutorStopped, LoopAction, LoopObservation
from planner.stroke.value import Stroke, StrokeSettings
from planner.tasks.actions import Check, Grasp, Release

log = logging.getLogger(__name__)


class RobotExecutor:
    """Executes the loop's actions on the arms behind ``backend``.

    Args:
        config: the validated cell config.
        backend: a connected RobotBackend (the UR3s, or the twin for a dry run).
        camera: the frame source.
        guard: the safety guard (the backend holds the same one).
        latch: the stop latch (the backend is subscribed to it).
        settings: the stroke settings the loop plans with.
    """

    def __init__(
        self,
        config: CellConfig,
        backend: RobotBackend,
        camera: Camera,
        guard: SafetyGuard,
        latch: StopLatch,
        settings: StrokeSettings | None = None,
    ) -> None:
        self._cfg = config
        self._backend = backend
        self._camera = camera
        self._guard = guard
        self._latch = latch
        self.settings = settings or StrokeSettings()
        self.holding = {arm: False for arm in config.arms}
        self.down: dict[str, np.ndarray] = {}  # arm -> TCP pose where a stroke left it down
        self._t0 = time.monotonic()
        self._wd: Watchdog | None = None

    # -- resuming after a stop (hook; the reconnect itself is the backend's) -------------
    def resume(self) -> None:
        """Reconnect the arms whose link or control script was lost (``backend.reconnect()``,
        refused with StoppedLatched while the latch is tripped, so only an operator's reset
        leads here). Called on entering :meth:`watching`; the loop then starts with
        :meth:`observe`, a fresh observation."""
        reconnect = getattr(self._backend, "reconnect", None)
        if reconnect is not None:
            self._latch.check()
            reconnect()

    # -- watchdog ------------------------------------------------------------------------
    @contextlib.contextmanager
    def watching(self) -> Iterator[RobotExecutor]:
        """Run the loop inside this: the watchdog trips the latch if it stalls."""
        self.resume()
        wd = Watchdog(
            self._cfg.safety.watchdog_timeout_s,
            on_expire=self._latch.trip,
            on_alive=self._backend.keepalive,
        )
        self._wd = wd
        self._backend.heartbeat = wd.kick
        try:
            with wd:
                yield self
        except BaseException as exc:
            self._latch.trip(f"executor interrupted: {type(exc).__name__}")
            raise
        finally:
            self._backend.heartbeat = None
            self._wd = None

    def _allow(self, seconds: float) -> Any:
        return contextlib.nullcontext() if self._wd is None else self._wd.allow(seconds)

    def _budget_s(self, duration_s: float) -> float:
        s = self._cfg.safety
        t = max(s.motion_timeout_min_s, s.motion_timeout_factor * duration_s)
        return t if self._backend.live else max(t, 120.0)  # the twin steps physics on this CPU

    # -- conversion ----------------------------------------------------------------------
    def tcp_poses(self, stroke: Stroke) -> np.ndarray:
        """The stroke's poses (k, 6) in its arm's base frame (TCP, UR pose vectors)."""
        a, tool = self._cfg.arms[stroke.arm], self._cfg.tool
        return stroke_to_tcp_poses(
            stroke.poses, a.T_base_table, tool.height_m, self.settings.work_z_m,
            tool.yaw_offset_rad,
        )  # fmt: skip

    # -- the executor protocol -------------------------------------------------------------
    @contextlib.contextmanager
    def _stopping(self) -> Iterator[None]:
        """A client fault inside trips the latch (stopping both arms) and ends the loop."""
        try:
            yield
        except ClientError as exc:
            reason = f"{type(exc).__name__}: {exc}"
            self._latch.trip(reason)  # a no-op when already tripped (the first reason stays)
            rec = self._latch.record
            raise ExecutorStopped(rec.reason if rec else reason) from exc

    def observe(self) -> LoopObservation:
        with self._stopping():
            return self._observe()

    def _observe(self) -> LoopObservation:
        self._latch.check()
        self._park_down_tools()  # as the twin: no image with an arm over the table (issue 16)
        with self._allow(self._cfg.camera.timeout_s + 1.0):
            frame = self._camera.read()
        if self._wd is not None:  # the loop plans in-process until its next call, its model
            # calls within the task planner's step deadline
            self._wd.extend(self._cfg.planning.timeout_s + self._cfg.task_planner.step_deadline_s)
        truth = getattr(self._backend, "truth", None)
        known: dict[str, Any] = truth() if callable(truth) else {}
        poses = getattr(self._backend, "tool_poses", None)
        return LoopObservation(
            time_s=float(known.pop("time_s", time.monotonic() - self._t0)),
            image=frame.image,
            H_table_pixel=np.asarray(frame.H_table_pixel),
            tool_poses=poses() if callable(poses) else {},
            holding=dict(self.holding),
            **known,
        )

    def _refused(self, why: str) -> ExecutionRefused:
        """The refusal to raise; the loop plans again from the same observation next."""
        if self._wd is not None:
            self._wd.extend(self._cfg.planning.timeout_s)
        return ExecutionRefused(why)

    def _planned(self) -> None:
        if self._wd is not None:
            self._wd.restore()

    def refusal(self, stroke: Stroke) -> str | None:
        self._planned()
        fence = stroke.fence if isinstance(stroke, FencedStroke) else None
        for part in (stroke,) if fence is None else (stroke, fence.stroke):
            try:
                poses = self.tcp_poses(part)
                self._guard.check_poses(part.arm, poses)
            except SafetyViolation as exc:
                return str(exc)
            twin = getattr(self._backend, "stroke_refusal", None)
            why = twin(part.arm, poses, part.times) if callable(twin) else None
            if why is not None:
                return why
        return None

    def execute(self, action: LoopAction) -> None:
        with self._stopping():
            self._execute(action)

    def _execute(self, action: LoopAction) -> None:
        self._planned()
        self._latch.check()
        for name in self._cfg.arms:
            st = self._backend.status(name)
            if not st.ok:
                raise RobotFault(st.describe())
        if isinstance(action, Check | Grasp | Release):
            self._park_down_tools()  # the camera sees the table; no tool is left on it
        if isinstance(action, Check):
            return
        if isinstance(action, Grasp | Release):
            grasp = isinstance(action, Grasp)
            with self._allow(self._budget_s(self._cfg.safety.motion_timeout_min_s * 2)):
                self._backend.move_rack(action.arm, grasp=grasp)
            self.holding[action.arm] = grasp
            return
        if not isinstance(action, Stroke):
            raise self._refused(f"not an executable action: {type(action).__name__}")
        fence = action.fence if isinstance(action, FencedStroke) else None
        if fence is None:
            self._stroke(action, self._approved(action))
            return
        # a fence (planner.fence): both arms' commands approved before anything moves; the
        # fence arm lowers its tool and stands still while the other strokes, then parks
        herd, down = self._approved(action), self._approved(fence.stroke)
        self._stroke(fence.stroke, down)
        self._stroke(action, herd)
        with self._allow(self._budget_s(self._cfg.safety.motion_timeout_min_s * 2)):
            self._backend.park(fence.arm, down[-1])
        self.down.pop(fence.arm, None)

    def _approved(self, stroke: Stroke) -> np.ndarray:
        """The stroke's TCP poses, approved by the safety guard (refused before anything
        moves otherwise)."""
        if not self.holding.get(stroke.arm, False):
            raise self._refused(f"the {stroke.arm} arm holds no tool")
        try:
            poses = self.tcp_poses(stroke)
            self._guard.check_poses(stroke.arm, poses)
        except SafetyViolation as exc:
            raise self._refused(str(exc)) from exc
        return poses

    def _stroke(self, action: Stroke, poses: np.ndarray) -> None:
        """Stream one approved stroke to its arm."""
        with self._allow(self._budget_s(action.duration_s)):
            self._backend.execute_stroke(action.arm, poses, np.asarray(action.times))
        self.down.pop(action.arm, None)
        if action.ends_down:
            self.down[action.arm] = poses[-1]
        else:  # lifted at its end: out of the camera's view at once, as the twin does
            with self._allow(self._budget_s(self._cfg.safety.motion_timeout_min_s * 2)):
                self._backend.park(action.arm, poses[-1])
        log.info("%s by the %s arm: %.2f s", action.kind, action.arm, action.duration_s)

    def _park_down_tools(self) -> None:
        """Park every held tool a herding stroke left down on the table (a check must see the
        whole table, and a rack move must not leave the other tool where it stopped)."""
        for arm, pose in list(self.down.items()):
            with self._allow(self._budget_s(self._cfg.safety.motion_timeout_min_s * 2)):
                self._backend.park(arm, pose)
            del self.down[arm]


__all__ = ["RobotExecutor"]
