"""The dry-run backend: the PyBullet twin (``twin.cell.HerdingCell``) stands in for the arms.

It receives exactly what the real arms would (base-frame TCP poses with times, approved by
the same safety guard), maps them back to tooltip poses in the table frame with the same
transforms and has the twin's tool (kinematic) or UR3 (arms) follow them at those times, so a
dry run exercises the whole conversion chain. ``twin`` (and pybullet) is imported only when
the backend connects.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from clients.backend import ArmStatus
from clients.config import CellConfig
from clients.errors import RobotFault
from clients.poses import tcp_poses_to_stroke
from clients.safety import SafetyGuard, StopLatch
from clients.ur_motion import max_speed_mps

log = logging.getLogger(__name__)


class TwinBackend:
    """Both arms simulated by one twin cell. Context manager; exit closes the twin.

    Args:
        config: the validated cell config (its ``[twin]`` table picks mode, particles, seed).
        guard: approves every pose, as for the real arms.
        latch: tripped on any fault.
    """

    live = False
    heartbeat = None

    def __init__(self, config: CellConfig, guard: SafetyGuard, latch: StopLatch) -> None:
        self._cfg = config
        self._guard = guard
        self._latch = latch
        self.cell: Any = None
        self.last_observation: Any = None
        self.last_info: dict[str, Any] = {}
        self.stops: list[str] = []
        self._faults: dict[str, ArmStatus] = {}
        latch.add_callback(self.stop_all)

    def connect(self) -> None:
        """Build and reset the twin (kinematic or arms mode, from ``[twin]``)."""
        from twin.cell import CellConfig as TwinCellConfig
        from twin.cell import HerdingCell

        t = self._cfg.twin
        self.cell = HerdingCell(
            TwinCellConfig(
                workspace=self._cfg.workspace, mode=t.mode, particles=t.particles, layout=t.layout
            )
        )
        self.last_observation, _ = self.cell.reset(
            seed=t.seed, options={"particles": t.particles, "layout": t.layout}
        )
        log.info("twin ready: %s mode, %d particles, seed %d", t.mode, t.particles, t.seed)

    def __enter__(self) -> TwinBackend:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.stop_all("backend closing")
        if self.cell is not None:
            self.cell.close()
            self.cell = None

    def inject_fault(self, arm: str, status: ArmStatus) -> None:
        """Make ``status(arm)`` report ``status`` (tests and rehearsals)."""
        self._faults[arm] = status

    def status(self, arm: str) -> ArmStatus:
        if arm in self._faults:
            return self._faults[arm]
        return ArmStatus(arm, self.cell is not None, 1, False, False)

    def _require_ok(self) -> None:
        for arm in self._cfg.arms:
            st = self.status(arm)
            if not st.ok:
                raise RobotFault(st.describe())

    def _step(self, action: object, what: str) -> None:
        from twin.errors import TwinError

        try:
            self._require_ok()
            obs, _, _, _, info = self.cell.step(action)
        except TwinError as exc:
            self._latch.trip(f"twin refused {what}: {exc}")
            raise RobotFault(f"twin refused {what}: {exc}") from exc
        except RobotFault as exc:
            self._latch.trip(f"{what}: {exc}")
            raise
        self.last_observation, self.last_info = obs, info

    def execute_stroke(self, arm: str, poses_base: np.ndarray, times_s: np.ndarray) -> None:
        """Approve a timed stroke (k, 6) base-frame TCP poses with times (k,) s, map it to
        table-frame tooltip poses and have the twin follow them at those times."""
        from planner.stroke.value import Stroke

        self._latch.check()
        poses_base = np.asarray(poses_base, dtype=float)
        times = np.asarray(times_s, dtype=float)
        self._guard.check_speed(max_speed_mps(poses_base, times), self._cfg.motion.accel_mps2)
        self._guard.check_poses(arm, poses_base)
        work_z = self.cell.config.motion.work_z_m
        # a stroke's first heading lies in (-pi, pi] (a direction of travel, or the tool's
        # measured yaw when it runs on), so the round trip lands on the planner's branch
        poses = tcp_poses_to_stroke(
            poses_base,
            self._cfg.arms[arm].T_base_table,
            self._cfg.tool.height_m,
            work_z,
            self._cfg.tool.yaw_offset_rad,
            yaw_ref=0.0,
        )
        stroke = Stroke(
            arm=arm,
            kind="herd",
            poses=poses,
            times=times,
            parts=("stroke",) * poses.shape[0],
            path=poses[:, :2],
            headings=poses[:, 3],
            lifted=bool(poses[0, 2] > work_z + 0.005),
            ends_down=bool(poses[-1, 2] < work_z + 0.005),
        )
        self._step(stroke, f"{arm} stroke")

    def stroke_refusal(self, arm: str, poses_base: np.ndarray, times_s: np.ndarray) -> str | None:
        """Why the twin would refuse this timed stroke (its UR3's reach and joint limits in
        arms mode), or None; moves nothing."""
        from planner.stroke.value import Stroke

        work_z = self.cell.config.motion.work_z_m
        poses = tcp_poses_to_stroke(
            np.asarray(poses_base, dtype=float),
            self._cfg.arms[arm].T_base_table,
            self._cfg.tool.height_m,
            work_z,
            self._cfg.tool.yaw_offset_rad,
        )
        n = poses.shape[0]
        stroke = Stroke(arm, "herd", poses, times_s, ("stroke",) * n, poses[:, :2], poses[:, 3])
        return self.cell.stroke_refusal(stroke)

    def tool_poses(self) -> dict[str, np.ndarray]:
        """{arm: (4,) tooltip ``(x, y, z, yaw)``, table frame} of the twin's tools now."""
        obs = self.last_observation
        return {} if obs is None else {a: np.asarray(p) for a, p in obs.tool_poses.items()}

    def truth(self) -> dict[str, Any]:
        """The twin's true state for the loop's records: counts, centres and time."""
        obs = self.last_observation
        return {
            "on_table": int(np.sum(obs.on_table)),
            "in_box": int(np.sum(obs.in_box)),
            "true_centres": np.asarray(obs.particles[obs.on_table, :2]),
            "particles_total": int(obs.particles.shape[0]),
            "time_s": float(self.cell.sim_time_s),
        }

    def park(self, arm: str, pose_base: np.ndarray) -> None:
        """Lift and park ``arm``'s tool when the twin has it down on the table (its own park,
        as ``HerdingCell`` parks an arm that hides the table before an image: the twin's
        step of a ``Check``, which parks every tool left down); nothing when the twin
        already parked it (a stroke that ends lifted parks its arm)."""
        from planner.tasks.actions import Check

        self._latch.check()
        self._guard.check_poses(arm, np.asarray(pose_base, dtype=float)[None])
        obs = self.last_observation
        hover_z = self.cell.config.motion.hover_z_m
        if obs is not None and float(obs.tool_poses[arm][2]) >= hover_z - 0.01:
            return
        self._step(Check(), f"{arm} park")

    def move_rack(self, arm: str, grasp: bool) -> None:
        """Grasp or release the arm's tool in the twin."""
        from planner.tasks.actions import Grasp, Release

        self._latch.check()
        self._step(
            Grasp(arm) if grasp else Release(arm), f"{arm} {'grasp' if grasp else 'release'}"
        )

    def stop_all(self, reason: str = "") -> None:
        self.stops.append(reason)

    def keepalive(self) -> None:
        pass
