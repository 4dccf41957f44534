"""UR3 / UR3e arms over RTDE with ``ur_rtde`` (imported lazily, only when connecting).

Every call to an arm runs on that arm's :class:`~clients.deadline.CallWorker` with our own
deadline. A planned stroke is streamed with ``servoL`` at the controller rate and at the
stroke's own times (``initPeriod``/``waitPeriod``, then ``servoStop``); rack and park moves
are an asynchronous blended ``moveL`` path list. Every motion is supervised: while an arm
moves, the caller polls every arm's safety state (and checks them all once more after it) and
stops both arms on a protective stop, e-stop, disconnect, refused command or overrun.
A fault trips the stop latch; we never unlock a protective stop ourselves.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np

from clients.backend import ArmStatus
from clients.config import CellConfig
from clients.deadline import CallWorker
from clients.errors import ClientError, DeadlineExceeded, RobotFault
from clients.poses import raised_to, rotvec_to_matrix
from clients.safety import SafetyGuard, StopLatch
from clients.ur_jobs import ArmLink, make_kicker, movel_job, servo_job
from clients.ur_motion import (
    expected_duration_s,
    max_speed_mps,
    movel_path_list,
    timed_samples,
)

log = logging.getLogger(__name__)

AT_POSE_M = 0.005
"""A TCP within this distance (m) of a pose and ``AT_POSE_RAD`` of its orientation is at it."""
AT_POSE_RAD = 0.05


def at_pose(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether UR pose vectors ``a`` and ``b`` (6,) (base frame) are the same pose within
    ``AT_POSE_M`` and ``AT_POSE_RAD`` (the angle of the rotation between them)."""
    R = rotvec_to_matrix(a[3:]).T @ rotvec_to_matrix(b[3:])
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return bool(np.linalg.norm(a[:3] - b[:3]) <= AT_POSE_M and angle <= AT_POSE_RAD)


Factory = Callable[[str, float], Any]


def _default_factories() -> tuple[Factory, Factory]:
    try:
        import rtde_control
        import rtde_receive
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RobotFault("ur_rtde is not installed: pip install 'sheepdog[robot]'") from exc
    return rtde_control.RTDEControlInterface, rtde_receive.RTDEReceiveInterface


def _stop_state(arm: str, r: Any) -> ArmStatus:
    """An arm's stop state read from its receive interface alone."""
    return ArmStatus(
        arm,
        bool(r.isConnected()),
        int(r.getSafetyMode()),
        bool(r.isProtectiveStopped()),
        bool(r.isEmergencyStopped()),
    )


class UrRtdeBackend:
    """The real arms. Use as a context manager: exit stops both arms and disconnects.

    Args:
        config: the validated cell config.
        guard: approves every pose before it is sent.
        latch: tripped on any fault; while tripped nothing but stops is sent.
        control_factory, receive_factory: ``(host, frequency_hz) -> interface``; default the
            ``rtde_control``/``rtde_receive`` classes (tests pass fakes).
    """

    live = True
    heartbeat: Callable[[], None] | None = None  # set by the executor: kicks its watchdog

    def __init__(
        self,
        config: CellConfig,
        guard: SafetyGuard,
        latch: StopLatch,
        control_factory: Factory | None = None,
        receive_factory: Factory | None = None,
    ) -> None:
        self._cfg = config
        self._guard = guard
        self._latch = latch
        self._factories = (control_factory, receive_factory)
        self._arms = {name: ArmLink(name) for name in config.arms}
        latch.add_callback(self.stop_all)

    # -- connection ---------------------------------------------------------------------
    def connect(self) -> None:
        """Connect every arm, set the TCP and the controller watchdog, check safety.

        An arm already connected and ok is kept. One whose link was lost or whose control
        script ended (a protective stop or e-stop ends it; a connection loss leaves the old
        interfaces dead) gets a fresh worker and fresh interfaces: that is the reconnect.
        Refused while the latch is tripped, so after a stop only the operator's reset lets
        the arms be connected again.

        Raises:
            StoppedLatched: the latch is tripped.
            RobotFault, DeadlineExceeded: an arm cannot be connected or is not ok (the latch
                trips).
        """
        self._latch.check()
        control_f, receive_f = self._factories
        if control_f is None or receive_f is None:
            control_f, receive_f = _default_factories()
        try:
            for name in list(self._arms):
                if self._link_ok(name):
                    continue
                old = self._arms[name]
                stale = old.control is not None or old.receive is not None or old.worker.wedged
                arm = self._fresh_link(name) if stale else old
                a_cfg = self._cfg.arms[name]
                host, rate = a_cfg.host, a_cfg.rate_hz
                arm.receive = self._open(
                    arm, functools.partial(receive_f, host, rate), "connect receive"
                )
                arm.control = self._open(
                    arm, functools.partial(control_f, host, rate), "connect control"
                )
                st = self.status(name)
                if not st.ok:
                    raise RobotFault(f"on connect: {st.describe()}")
                self._cmd(arm, lambda c: c.setTcp(list(self._cfg.tool.tcp)), "setTcp")
                arm.ready = True  # the RTDE watchdog is armed by the first keepalive
                log.info("connected %s arm at %s (%s, %g Hz)", name, host, a_cfg.model, rate)
        except ClientError as exc:
            self._latch.trip(f"connect failed: {exc}")
            raise

    def reconnect(self) -> None:
        """After the operator's reset: reconnect the arms whose link or script was lost
        (:meth:`connect`; a no-op when every arm is connected and ok)."""
        self.connect()

    def arms_clear(self) -> bool:
        """Whether every arm reports no protective stop or e-stop and a normal or reduced
        safety mode: the arm-side condition of :meth:`StopLatch.reset`.

        Reads each arm's receive interface, or, when that link is lost, a fresh read-only
        receive interface opened for the reading and closed after it (RTDE receive starts no
        script and sends no command). An arm that cannot be read is not clear.
        """
        receive_f = self._factories[1] or _default_factories()[1]
        for name, a in self._arms.items():
            a_cfg, t = self._cfg.arms[name], self._cfg.safety.call_timeout_s
            worker = a.worker if not a.worker.wedged else CallWorker(f"{name}-probe")
            r, probe = a.receive, None
            try:
                if r is None or not worker.call(r.isConnected, t, "connected?"):
                    probe = self._open_on(
                        worker, functools.partial(receive_f, a_cfg.host, a_cfg.rate_hz), "probe"
                    )
                    r = probe
                st = worker.call(functools.partial(_stop_state, name, r), t, "stop state")
            except ClientError as exc:
                log.warning("%s arm: cannot read its stop state: %s", name, exc)
                return False
            finally:
                if probe is not None:
                    with contextlib.suppress(Exception):
                        worker.call(probe.disconnect, t, "probe disconnect")
                if worker is not a.worker:
                    worker.close()
            if not st.stops_clear:
                log.info("%s arm is not clear: %s", name, st.describe())
                return False
        return True

    def _link_ok(self, name: str) -> bool:
        a = self._arms[name]
        if not a.ready or a.worker.wedged:
            return False
        try:
            return self.status(name).ok
        except ClientError:
            return False

    def _fresh_link(self, name: str) -> ArmLink:
        """Replace ``name``'s link by a new one (old interfaces closed, best effort)."""
        old = self._arms[name]
        t = self._cfg.safety.call_timeout_s
        for iface in (old.control, old.receive):
            if iface is not None and not old.worker.wedged:
                try:
                    old.worker.call(iface.disconnect, t, "disconnect stale link")
                except Exception as exc:
                    log.info("%s arm: closing the stale link: %s", name, exc)
        old.worker.close()
        self._arms[name] = new = ArmLink(name)
        return new

    def _open(self, arm: ArmLink, factory: Callable[[], Any], what: str) -> Any:
        return self._open_on(arm.worker, factory, what)

    def _open_on(self, worker: CallWorker, factory: Callable[[], Any], what: str) -> Any:
        """Construct an interface on ``worker``; a constructor error is a RobotFault."""
        try:
            return worker.call(factory, self._cfg.safety.connect_timeout_s, what)
        except ClientError:
            raise
        except Exception as exc:  # ur_rtde raises RuntimeError when it cannot connect
            raise RobotFault(f"{worker.name} arm: {what} failed: {exc}") from exc

    def __enter__(self) -> UrRtdeBackend:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop both arms, then disconnect (never raises)."""
        self.stop_all("backend closing")
        for arm in self._arms.values():
            for iface, what in ((arm.control, "stopScript"), (arm.receive, None)):
                if iface is None or arm.worker.wedged:
                    continue
                try:
                    if what:
                        arm.worker.call(iface.stopScript, self._cfg.safety.call_timeout_s, what)
                    arm.worker.call(iface.disconnect, self._cfg.safety.call_timeout_s, "disconnect")
                except Exception as exc:
                    log.warning("%s arm: disconnect failed: %s", arm.name, exc)
            arm.worker.close()

    # -- primitive calls ----------------------------------------------------------------
    def _cmd(self, arm: ArmLink, fn: Callable[[Any], Any], what: str) -> Any:
        """Run a control command; False (refused: stopped or not running) is a fault."""
        if arm.control is None:
            raise RobotFault(f"{arm.name} arm is not connected")
        out = arm.worker.call(lambda: fn(arm.control), self._cfg.safety.call_timeout_s, what)
        if out is False:
            raise RobotFault(f"{arm.name} arm refused {what} (returned False)")
        return out

    def status(self, arm: str) -> ArmStatus:
        """Poll one arm's safety state through its worker (our deadline applies)."""
        a = self._arms[arm]
        if a.receive is None or a.control is None:
            return ArmStatus(arm, False, 0, False, False)
        r, c = a.receive, a.control

        def poll() -> ArmStatus:
            connected = bool(r.isConnected()) and bool(c.isConnected())
            return ArmStatus(
                arm,
                connected,
                int(r.getSafetyMode()),
                bool(r.isProtectiveStopped()),
                bool(r.isEmergencyStopped()),
                bool(c.isProgramRunning()) if connected else False,
            )

        return a.worker.call(poll, self._cfg.safety.call_timeout_s, "safety poll")

    def _require_ok(self) -> None:
        for name in self._arms:
            st = self.status(name)
            if not st.ok:
                raise RobotFault(st.describe())

    # -- motion -------------------------------------------------------------------------
    def execute_stroke(self, arm: str, poses_base: np.ndarray, times_s: np.ndarray) -> None:
        """Approve, stream (servoL at the controller rate, at the stroke's own times) and
        supervise one planned stroke: (k, 6) base-frame TCP poses with times (k,) seconds,
        its approach, lower and lift included (``planner.stroke``). When the arm's TCP is
        not at the stroke's first pose it goes there first (``_transit``), so servoL never
        starts away from the arm."""
        self._latch.check()
        poses = np.asarray(poses_base, dtype=float)
        times = np.asarray(times_s, dtype=float)
        self._guard.check_speed(max_speed_mps(poses, times), self._cfg.motion.accel_mps2)
        self._guard.check_poses(arm, poses)
        transit = self._transit(arm, poses[0])
        dt = 1.0 / self._cfg.arms[arm].rate_hz
        samples = timed_samples(poses, times, dt)
        if transit is not None:
            m = self._cfg.motion
            self._run_motion(arm, transit, m.speed_mps, m.accel_mps2, "transit")
        self._run_motion(arm, samples, 0.0, 0.0, "stroke", servo_dt_s=dt)

    def _transit(self, arm: str, first: np.ndarray) -> np.ndarray | None:
        """The approved moveL path (n, 6) that brings ``arm``'s TCP from where it is to the
        stroke's first pose ``first`` (6,), base frame, or None when it is there already
        (within ``AT_POSE_M`` / ``AT_POSE_RAD``). The twin's transit: up to the transit
        height (``tool.height_m + tool.lift_m`` above the table), in a straight line at
        that height to above ``first``, and down onto it; from the park pose above the rack
        (where grasps and parks leave the tool) the line starts there.

        Raises:
            SafetyViolation: a pose of the path is outside the envelope or reach (nothing
                moved).
            RobotFault: the arm's TCP cannot be read.
        """
        a = self._arms[arm]
        if a.receive is None:
            raise RobotFault(f"{arm} arm is not connected")
        now = np.asarray(
            a.worker.call(
                lambda: list(a.receive.getActualTCPPose()),
                self._cfg.safety.call_timeout_s,
                "read TCP pose",
            ),
            dtype=float,
        )
        if now.shape != (6,) or not np.all(np.isfinite(now)):
            raise RobotFault(f"{arm} arm reported TCP pose {now.tolist()}")
        if at_pose(now, first):
            return None
        T = self._cfg.arms[arm].T_base_table
        z = self._cfg.tool.height_m + self._cfg.tool.lift_m
        above = raised_to(first, T, z)
        path = np.stack([above, first])
        self._guard.check_poses(arm, path)
        if not at_pose(now, self._guard.rack_poses(arm)[0]):
            up = raised_to(now, T, z)
            self._guard.check_poses(arm, np.vstack([up[None], path]))
            path = np.vstack([up[None], path])
        return path

    def move_rack(self, arm: str, grasp: bool) -> None:
        """Go above the rack, down onto it, and back up (taught base-frame poses only)."""
        self._latch.check()
        rack = self._guard.rack_poses(arm)
        poses = np.concatenate([rack, rack[:1]])
        self._guard.check_rack(arm, poses)
        m = self._cfg.motion
        self._run_motion(arm, poses, m.speed_mps, m.accel_mps2, "grasp" if grasp else "release")

    def park(self, arm: str, pose_base: np.ndarray) -> None:
        """Lift the held tool from ``pose_base`` (6,) (where a stroke left it: on the table, or
        lifted at its end) along the table's normal to the transit height
        (``tool.height_m + tool.lift_m``), then go to the taught approach pose above the
        rack, out of the camera's view (one blended ``moveL`` path)."""
        self._latch.check()
        tool = self._cfg.tool
        up = raised_to(pose_base, self._cfg.arms[arm].T_base_table, tool.height_m + tool.lift_m)
        self._guard.check_poses(arm, up[None])
        above = self._guard.rack_poses(arm)[:1]
        self._guard.check_rack(arm, above)
        m = self._cfg.motion
        self._run_motion(arm, np.vstack([up, above]), m.speed_mps, m.accel_mps2, "park")

    def _run_motion(
        self,
        arm: str,
        poses: np.ndarray,
        speed: float,
        accel: float,
        what: str,
        servo_dt_s: float | None = None,
    ) -> None:
        a = self._arms[arm]
        s = self._cfg.safety
        if servo_dt_s is not None:  # pre-timed samples, one per controller period
            duration = servo_dt_s * poses.shape[0]
        else:
            duration = expected_duration_s(poses, speed, accel)
        deadline_s = max(s.motion_timeout_min_s, s.motion_timeout_factor * duration)
        try:
            self._require_ok()
            a.abort.clear()
            if servo_dt_s is not None:
                job = self._timed_servo_job(a, poses, servo_dt_s, deadline_s)
            else:
                job = self._movel_job(a, poses, speed, accel, deadline_s)
            a.busy = True  # before queueing: keepalive must not queue kicks behind the job
            try:
                fut = a.worker.submit(job)
            except ClientError:
                a.busy = False
                raise
            self._supervise(a, fut, deadline_s, what)
            self._require_ok()  # a fault of any arm during a motion too short for the poll
        except ClientError as exc:
            self._latch.trip(f"{arm} {what}: {exc}")
            raise
        except BaseException as exc:
            self._latch.trip(f"{arm} {what}: unexpected {type(exc).__name__}: {exc}")
            raise

    def _supervise(self, a: ArmLink, fut: Future[None], deadline_s: float, what: str) -> None:
        """Poll every arm's safety state until the motion job ends, within the deadline."""
        end = time.monotonic() + deadline_s + self._cfg.safety.call_timeout_s
        while not fut.done():
            if time.monotonic() > end:
                raise DeadlineExceeded(f"{a.name} arm: {what} overran {deadline_s:.2f} s")
            for name, other in self._arms.items():
                if other is a:
                    continue  # the moving arm's job polls its own state
                st = self.status(name)
                if not st.ok:
                    raise RobotFault(st.describe())
            if self.heartbeat is not None:
                self.heartbeat()
            time.sleep(self._cfg.safety.poll_period_s)
        fut.result()

    def _movel_job(
        self, a: ArmLink, poses: np.ndarray, speed: float, accel: float, deadline_s: float
    ) -> Callable[[], None]:
        path = movel_path_list(poses, speed, accel, self._cfg.motion.blend_m)
        s = self._cfg.safety
        kick = make_kicker(s.rtde_watchdog_hz)
        return functools.partial(
            movel_job, a, path, deadline_s, s.poll_period_s, s.max_accel_mps2, kick
        )

    def _timed_servo_job(
        self, a: ArmLink, samples: np.ndarray, dt: float, deadline_s: float
    ) -> Callable[[], None]:
        m, s = self._cfg.motion, self._cfg.safety
        return functools.partial(
            servo_job,
            a,
            samples,
            dt,
            (m.servo_lookahead_s, m.servo_gain),
            deadline_s,
            s.max_accel_mps2,
            make_kicker(s.rtde_watchdog_hz),
        )

    # -- stopping -----------------------------------------------------------------------
    def stop_all(self, reason: str = "") -> None:
        """Abort every job and decelerate every arm (best effort, never raises)."""
        if reason:
            log.warning("stopping all arms: %s", reason)
        for a in self._arms.values():
            a.abort.set()
        for a in self._arms.values():
            if a.control is None or a.worker.wedged:
                continue
            c = a.control
            decel = self._cfg.safety.max_accel_mps2
            try:
                stop = (
                    functools.partial(c.servoStop, decel)
                    if a.servoing
                    else functools.partial(c.stopL, decel, False)
                )
                fut = a.worker.submit(stop)
                a.worker.wait(fut, self._cfg.safety.call_timeout_s + 1.0, "stop")
            except Exception as exc:
                log.error("%s arm: stop failed: %s", a.name, exc)

    def keepalive(self) -> None:
        """Arm (first call) and kick each idle arm's controller-side RTDE watchdog.

        Called from the executor's watchdog thread while the loop is alive; never blocks: a
        kick is queued only on an idle worker (a moving arm's job kicks it itself). Arming it
        here rather than on connect means the controller stops the script as soon as the
        loop stops calling this, and not before the loop has started.
        """
        hz = self._cfg.safety.rtde_watchdog_hz
        if hz <= 0 or self._latch.tripped:
            return
        for a in self._arms.values():
            if a.watchdog_error:
                self._latch.trip(a.watchdog_error)
                return
            if a.control is None or not a.ready or a.worker.wedged or a.busy or not a.worker.idle:
                continue
            c, arm = a.control, a

            def kick(c: Any = c, arm: ArmLink = arm) -> None:
                if self._latch.tripped:
                    return  # stopped: let the controller's watchdog end the script
                if not arm.watchdog_armed:
                    if not c.setWatchdog(hz):
                        arm.watchdog_error = f"{arm.name} arm refused setWatchdog (returned False)"
                        return
                    arm.watchdog_armed = True
                c.kickWatchdog()

            a.worker.submit(kick)
