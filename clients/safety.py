"""Safety checks on everything sent to an arm, and the latched stop state.

:class:`SafetyGuard` approves TCP poses before any backend sends them: the position must lie
inside the envelope (table frame: work area and table-height band), within the arm's radial
reach, with the tool pointing down; speeds and accelerations must be within the limits.
:class:`StopLatch` holds the stopped state after a fault; only an explicit operator reset
clears it, and never while an arm still reports a protective stop or e-stop. Resuming after
a stop: ``latch.wait_cleared()`` (the operator's reset, here or in another process over the
same stop file), then the loop again in ``RobotExecutor.watching()``: the backend reconnects
the arms whose link or script was lost (``UrRtdeBackend.reconnect``, refused while tripped)
and the first step starts from a fresh observation.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clients.config import ArmConfig, CellConfig
from clients.errors import SafetyViolation, StoppedLatched
from clients.poses import invert_transform, rotvec_to_matrix, transform_points
from planner.geometry import point_segment_distance

log = logging.getLogger(__name__)

#: Standard DH lengths (metres) of the supported models, from Universal Robots' published
#: "DH parameters for calculations of kinematics and dynamics" tables (UR3 CB3 and UR3e).
UR_DH = {
    "UR3": {
        "d1": 0.1519,
        "a2": -0.24365,
        "a3": -0.21325,
        "d4": 0.11235,
        "d5": 0.08535,
        "d6": 0.0819,
    },
    "UR3e": {
        "d1": 0.15185,
        "a2": -0.24355,
        "a3": -0.2132,
        "d4": 0.13105,
        "d5": 0.08535,
        "d6": 0.0921,
    },
}

#: Sampling step along a path, and height margin above the wall tops, of the wall check.
WALL_STEP_M = 0.005
WALL_MARGIN_M = 0.005


class SafetyGuard:
    """Approves motions against the config's envelope and limits.

    Args:
        config: the validated cell config.
    """

    def __init__(self, config: CellConfig) -> None:
        self._cfg = config
        self._T_table_base = {
            name: invert_transform(arm.T_base_table) for name, arm in config.arms.items()
        }
        tcp = np.asarray(config.tool.tcp, dtype=float)
        T_flange_tcp = np.eye(4)
        T_flange_tcp[:3, :3], T_flange_tcp[:3, 3] = rotvec_to_matrix(tcp[3:]), tcp[:3]
        self._T_tcp_flange = invert_transform(T_flange_tcp)

    def check_speed(self, speed_mps: float, accel_mps2: float) -> None:
        """Raise SafetyViolation unless 0 < speed <= max and 0 < accel <= max."""
        s = self._cfg.safety
        if not (np.isfinite(speed_mps) and 0 < speed_mps <= s.max_speed_mps):
            raise SafetyViolation(
                f"speed {speed_mps} m/s outside (0, {s.max_speed_mps}] (safety.max_speed_mps)"
            )
        if not (np.isfinite(accel_mps2) and 0 < accel_mps2 <= s.max_accel_mps2):
            raise SafetyViolation(
                f"acceleration {accel_mps2} m/s^2 outside (0, {s.max_accel_mps2}]"
                " (safety.max_accel_mps2)"
            )

    def check_poses(self, arm: str, poses_base: np.ndarray) -> None:
        """Raise SafetyViolation unless every pose (n, 6) in ``arm``'s base frame is allowed.

        Checks: finite; position within the envelope (table frame) and the arm's reach
        annulus (horizontal distance from the base axis); tool z axis within
        ``envelope.max_tilt_rad`` of straight down; the crossbar, swept from pose to pose,
        clear of the gate walls while below their tops; and (``safety.ik_check``) a joint
        solution of the arm's model exists for the flange pose behind the TCP.
        """
        if arm not in self._cfg.arms:
            raise SafetyViolation(f"unknown arm {arm!r}; configured: {sorted(self._cfg.arms)}")
        p = np.asarray(poses_base, dtype=float)
        if p.ndim != 2 or p.shape[1] != 6 or p.shape[0] == 0:
            raise SafetyViolation(f"poses must have shape (n, 6) with n >= 1, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise SafetyViolation("poses hold NaN or inf")
        env = self._cfg.envelope
        arm_cfg: ArmConfig = self._cfg.arms[arm]
        T_tb = self._T_table_base[arm]
        xyz = transform_points(T_tb, p[:, :3])
        for i, (x, y, z) in enumerate(xyz):
            for axis, v, (lo, hi) in (("x", x, env.x), ("y", y, env.y), ("z", z, env.z)):
                if not lo <= v <= hi:
                    raise SafetyViolation(
                        f"{arm} pose {i}: table {axis} = {v:.4f} m outside envelope [{lo}, {hi}]"
                    )
        radial = np.hypot(p[:, 0], p[:, 1])
        bad = np.flatnonzero((radial < arm_cfg.reach_min_m) | (radial > arm_cfg.reach_max_m))
        if bad.size:
            i = int(bad[0])
            raise SafetyViolation(
                f"{arm} pose {i}: {radial[i]:.3f} m from the base axis, outside reach "
                f"[{arm_cfg.reach_min_m}, {arm_cfg.reach_max_m}]"
            )
        down = np.array([0.0, 0.0, -1.0])
        for i in range(p.shape[0]):
            z_axis = T_tb[:3, :3] @ rotvec_to_matrix(p[i, 3:])[:, 2]
            tilt = float(np.arccos(np.clip(z_axis @ down, -1.0, 1.0)))
            if tilt > env.max_tilt_rad:
                raise SafetyViolation(
                    f"{arm} pose {i}: tool tilted {tilt:.3f} rad from straight down "
                    f"(max {env.max_tilt_rad})"
                )
        self._check_walls(arm, xyz, p[:, 3:], T_tb)
        if self._cfg.safety.ik_check:
            self._check_ik(arm, p)

    def _check_ik(self, arm: str, poses: np.ndarray) -> None:
        """Every TCP pose has a joint solution (the flange pose through ``tool.tcp``)."""
        from planner.kinematics import UR3Kinematics  # numpy only; no pybullet

        model = self._cfg.arms[arm].model
        kin = UR3Kinematics(**UR_DH[model])
        for i, pose in enumerate(poses):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = rotvec_to_matrix(pose[3:]), pose[:3]
            if kin.ik(T @ self._T_tcp_flange).shape[0] == 0:
                raise SafetyViolation(
                    f"{arm} pose {i}: {np.round(pose[:3], 4).tolist()} has no {model} joint "
                    "solution (out of reach for this TCP)"
                )

    def _check_walls(
        self, arm: str, xyz: np.ndarray, rotvecs: np.ndarray, T_tb: np.ndarray
    ) -> None:
        """The crossbar, swept along the path below the wall tops, never touches a wall.

        Samples every ``WALL_STEP_M`` along each segment between consecutive poses and nine
        points along the crossbar (``tool.crossbar_length_m``, centred on the TCP,
        perpendicular to the heading); a wall is a segment of thickness
        ``workspace.wall_thickness_m`` (table frame).
        """
        ws, tool = self._cfg.workspace, self._cfg.tool
        walls = ws.walls
        if walls.shape[0] == 0:
            return
        half = tool.crossbar_length_m / 2
        touch = ws.wall_thickness_m / 2
        top = ws.wall_height_m + WALL_MARGIN_M
        bar = np.linspace(-half, half, 9)
        headings = np.empty(xyz.shape[0])
        for i in range(xyz.shape[0]):
            x_axis = T_tb[:3, :3] @ rotvec_to_matrix(rotvecs[i])[:, 0]
            headings[i] = np.arctan2(x_axis[1], x_axis[0]) - tool.yaw_offset_rad
        for i in range(xyz.shape[0]):
            j = min(i + 1, xyz.shape[0] - 1)
            n = max(1, int(np.ceil(np.linalg.norm(xyz[j] - xyz[i]) / WALL_STEP_M)))
            for t in np.linspace(0.0, 1.0, n + 1):
                p = xyz[i] + t * (xyz[j] - xyz[i])
                if p[2] > top:
                    continue
                h = headings[i] if t < 0.5 else headings[j]
                axis = np.array([-np.sin(h), np.cos(h)])
                pts = p[:2] + bar[:, None] * axis
                for w in walls:
                    d = float(np.min(point_segment_distance(pts, w[0], w[1])))
                    if d < touch:
                        raise SafetyViolation(
                            f"{arm} pose {i}: the crossbar at table ({p[0]:.3f}, {p[1]:.3f}) "
                            f"touches the wall {w.tolist()} (gap {d - touch:.4f} m)"
                        )

    def rack_poses(self, arm: str) -> np.ndarray:
        """The two taught rack poses (2, 6) of ``arm``: approach (``rack_approach_m`` above,
        along the table's up axis: the base's z only for an upright base), then the rack."""
        a = self._cfg.arms[arm]
        rack = np.array(a.rack_pose)
        above = rack.copy()
        above[:3] += a.rack_approach_m * np.asarray(a.T_base_table)[:3, 2]
        return np.stack([above, rack])

    def check_rack(self, arm: str, poses_base: np.ndarray) -> None:
        """Raise SafetyViolation unless every pose is one of ``arm``'s taught rack poses."""
        allowed = self.rack_poses(arm)
        for i, pose in enumerate(np.asarray(poses_base, dtype=float)):
            if not np.any(np.all(np.abs(allowed - pose) < 1e-9, axis=1)):
                raise SafetyViolation(f"{arm} rack move {i}: {pose.tolist()} is not a taught pose")


@dataclass(frozen=True)
class StopRecord:
    """Why and when the cell stopped (``time.time()`` seconds)."""

    reason: str
    at_s: float


class StopLatch:
    """The latched stop state. Thread-safe; once tripped it stays tripped until reset.

    Args:
        on_trip: callbacks run (once per trip) when the latch trips, e.g. to stop the arms.
        path: optional file that keeps the stop across processes: a new latch over an
            existing file starts tripped, so restarting the executor does not clear a stop.
    """

    def __init__(
        self, on_trip: Iterable[Callable[[str], None]] = (), path: str | Path | None = None
    ) -> None:
        self._lock = threading.Lock()
        self._record: StopRecord | None = None
        self._on_trip = list(on_trip)
        self._path = Path(path) if path else None
        self._persisted = False  # the stop file holds the current stop
        self._cleared = threading.Event()
        self._cleared.set()
        if self._path is not None and self._path.exists():
            self._persisted = True
            self._cleared.clear()
            try:
                doc = json.loads(self._path.read_text())
                self._record = StopRecord(str(doc["reason"]), float(doc["at_s"]))
            except (OSError, ValueError, KeyError, TypeError):
                self._record = StopRecord(f"unreadable stop file {self._path}", time.time())

    def add_callback(self, fn: Callable[[str], None]) -> None:
        """Run ``fn(reason)`` whenever the latch trips."""
        self._on_trip.append(fn)

    @property
    def tripped(self) -> bool:
        return self._record is not None

    @property
    def record(self) -> StopRecord | None:
        return self._record

    def trip(self, reason: str) -> None:
        """Enter the stopped state (the first reason is kept) and run the callbacks."""
        with self._lock:
            first = self._record is None
            if first:
                self._record = StopRecord(reason, time.time())
                self._cleared.clear()
                self._persist()
        if first:
            log.error("STOP latched: %s", reason)
            for fn in self._on_trip:
                try:
                    fn(reason)
                except Exception:  # a stop callback must never hide the stop itself
                    log.exception("stop callback failed")

    def check(self) -> None:
        """Raise StoppedLatched when tripped."""
        rec = self._record
        if rec is not None:
            raise StoppedLatched(f"cell is stopped ({rec.reason}); an operator must reset it")

    def reset(self, operator: str, acknowledge: bool, arms_clear: bool) -> None:
        """Clear the stop. Needs a named operator, an explicit acknowledgement, and arms that
        no longer report a protective stop or e-stop (cleared on the pendant, never by us).

        Raises:
            StoppedLatched: any of the three conditions is not met.
        """
        if not operator.strip():
            raise StoppedLatched("reset needs the operator's name")
        if acknowledge is not True:
            raise StoppedLatched("reset needs an explicit acknowledgement that the cell is clear")
        if not arms_clear:
            raise StoppedLatched(
                "an arm still reports a protective stop or e-stop: clear it on the pendant first"
            )
        with self._lock:
            log.warning("stop reset by operator %r (was: %s)", operator, self._record)
            self._record = None
            if self._path is not None:
                self._path.unlink(missing_ok=True)
            self._persisted = False
            self._cleared.set()

    def wait_cleared(self, timeout_s: float | None = None, poll_s: float = 0.5) -> bool:
        """Block until the stop is cleared by an operator's :meth:`reset`; True when clear.

        A reset in another process over the same stop file (``sheepdog robot --reset-stop``)
        counts: the file it removes was written for this stop, so its absence is that
        reset. Nothing else clears the latch; a stop whose file could not be written waits
        for a reset in this process.

        Args:
            timeout_s: longest wait, seconds (None: no limit).
            poll_s: how often the stop file is looked at, seconds.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            with self._lock:
                if self._record is None:
                    return True
                if self._persisted and self._path is not None and not self._path.exists():
                    log.warning("stop cleared by a reset elsewhere (was: %s)", self._record)
                    self._record, self._persisted = None, False
                    self._cleared.set()
                    return True
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return False
            self._cleared.wait(poll_s if left is None else min(poll_s, left))

    def _persist(self) -> None:
        if self._path is None or self._record is None:
            return
        try:
            self._path.parent.mkdir(parents=True, exist_ok=True)
            doc = {"reason": self._record.reason, "at_s": self._record.at_s}
            self._path.write_text(json.dumps(doc))
            self._persisted = True
        except OSError:
            log.exception("could not write the stop file %s (the stop holds in memory)", self._path)
