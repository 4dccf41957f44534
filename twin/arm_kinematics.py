"""Tool-down inverse kinematics of one UR3 in the table frame, and joint-space moves.

``ArmKinematics`` (IK, park joints, Cartesian paths), ``arms_reaching``, ``joint_move`` and
``check_speed``: the arm geometry the ``arms`` mode (``twin.arms``) plans with (moved from
``twin.arms``, which re-exports them).
"""

from __future__ import annotations

import numpy as np

from planner.cell_layout import CellLayout, default_layout
from planner.kinematics import VELOCITY_LIMIT_RADPS
from planner.reach import ArmModel, good_solutions
from twin.errors import UnreachablePose

FLANGE_LINK = 6
JOINTS = [0, 1, 2, 3, 4, 5]
"""The UR3's revolute joints in ur3.urdf."""
"""Link index of ``tool0`` in ur3.urdf."""
TRANSIT_Z_M = default_layout().transit_z_m
"""Tooltip height for moves through the air (above walls and particles)."""
HOME_POSE = np.array([-0.08, 0.0, 0.10, 0.0])
"""The tool pose whose best-margin joint solution picks each arm's working IK branch."""


class ArmKinematics:
    """Tool-down IK for one arm in the table frame."""

    def __init__(self, arm: str, layout: CellLayout | None = None):
        self.layout = layout or default_layout()
        self.arm = arm
        self.model = ArmModel(self.layout.mount(arm), self.layout)
        self.kin = self.model.kin
        self.T_base_table = self.model.T_base_table

    def flange_target(self, pose: np.ndarray) -> np.ndarray:
        """``T_base_flange`` that puts the tooltip at ``pose`` (x, y, z, yaw), tool down."""
        return self.model.flange_target(pose)

    def tooltip(self, q: np.ndarray) -> np.ndarray:
        """Tooltip position (3,) in the table frame for joints q."""
        return self.model.tooltip(q)[:3, 3]

    def home(self) -> np.ndarray:
        """The working branch's joints at ``HOME_POSE`` (best singularity margins)."""
        sols = good_solutions(self.model, HOME_POSE)
        scores = [min(m.shoulder_m / 0.1, m.elbow, m.wrist) for m in map(self.model.margins, sols)]
        return sols[int(np.argmax(scores))]

    def park_joints(self, pose: np.ndarray, rack: np.ndarray) -> np.ndarray:
        """The joints holding the tool at the park ``pose`` from which the vertical descent
        to ``rack`` (a tool pose below it) stays clear of the singularities, keeping the
        links farthest from the table's centre line (y = 0), where the other arm works.

        Raises:
            UnreachablePose: no such joint solution.
        """
        best, best_y = None, -1.0
        for q0 in self.model.solutions(pose):
            q, ok = q0, self.model.margins(q0).ok()
            for z in np.linspace(pose[2], rack[2], 11)[1:]:
                q_next = self.model.nearest(np.array([rack[0], rack[1], z, rack[3]]), q)
                ok = ok and q_next is not None and self.model.margins(q_next).ok()
                ok = ok and float(np.max(np.abs(q_next - q))) < 0.3  # type: ignore[operator]
                if not ok:
                    break
                q = q_next  # type: ignore[assignment]
            y = float(np.min(np.abs(self.model.frames(q0)[2:6, 1])))
            if ok and y > best_y:
                best, best_y = q0, y
        if best is None:
            raise UnreachablePose(
                f"the {self.arm} arm cannot park at {pose.tolist()} over its rack"
            )
        return best

    def solve(self, pose: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """Joints nearest ``q_ref`` reaching ``pose``; raises ``UnreachablePose``."""
        q = self.model.nearest(pose, q_ref)
        if q is None:
            others = [
                a
                for a in self.layout.arms
                if a != self.arm and ArmKinematics(a, self.layout).reachable(pose)
            ]
            hint = f"; the {others[0]} arm can" if others else ""
            raise UnreachablePose(
                f"the {self.arm} arm cannot reach tool pose x={pose[0]:.3f}, y={pose[1]:.3f}, "
                f"z={pose[2]:.3f} m (base at {self.model.mount.base_xyz}, tool down){hint}"
            )
        return q

    def reachable(self, pose: np.ndarray) -> bool:
        """Whether a joint solution clearing the singularity margins reaches ``pose``."""
        return len(good_solutions(self.model, pose)) > 0

    def cartesian(self, poses: np.ndarray, q0: np.ndarray, stride: int = 4) -> np.ndarray:
        """Joint trajectory (k, 6) through tool poses (k, 4): IK every ``stride`` poses
        (continuing from the previous solution), joints interpolated in between."""
        idx = np.unique(np.r_[np.arange(0, len(poses), stride), len(poses) - 1])
        qs_arr, bad = self.model.nearest_path(poses[idx], q0)
        if qs_arr is None:  # say why, pose by pose (``solve`` raises with the reason)
            q = q0
            for i in idx[: bad + 1]:
                q = self.solve(poses[i], q)
            raise UnreachablePose(f"the {self.arm} arm cannot reach tool pose {poses[idx[bad]]}")
        out = np.empty((len(poses), 6))
        for j in range(6):
            out[:, j] = np.interp(np.arange(len(poses)), idx, qs_arr[:, j])
        return out


def arms_reaching(
    points: np.ndarray, heights: tuple[float, ...], layout: CellLayout | None = None
) -> tuple[str, ...]:
    """The arms that reach every tooltip position (n, 2) at every height, tool down."""
    layout = layout or default_layout()
    out = []
    for arm in layout.arms:
        kin = ArmKinematics(arm, layout)
        if all(kin.reachable(np.array([x, y, z, 0.0])) for x, y in points for z in heights):
            out.append(arm)
    return tuple(out)


def joint_move(q0: np.ndarray, q1: np.ndarray, dt_s: float, speed_frac: float = 0.5):
    """Joint trajectory (k, 6) from q0 to q1 at ``speed_frac`` of the UR3 speed limits
    (smooth cosine time law)."""
    dur = float(np.max(np.abs(q1 - q0) / (speed_frac * VELOCITY_LIMIT_RADPS))) * np.pi / 2
    k = max(1, int(np.ceil(dur / dt_s)))
    s = (1 - np.cos(np.pi * np.arange(1, k + 1) / k)) / 2
    return q0 + s[:, None] * (q1 - q0)


def check_speed(traj: np.ndarray, dt_s: float, arm: str) -> None:
    """Raise ``UnreachablePose`` if a joint trajectory exceeds the UR3 speed limits."""
    if len(traj) < 2:
        return
    v = np.max(np.abs(np.diff(traj, axis=0)), axis=0) / dt_s
    if np.any(v > VELOCITY_LIMIT_RADPS * 1.0001):
        j = int(np.argmax(v / VELOCITY_LIMIT_RADPS))
        raise UnreachablePose(
            f"the {arm} arm would need joint {j + 1} at {v[j]:.2f} rad/s (limit "
            f"{VELOCITY_LIMIT_RADPS[j]:.2f}); the path turns too sharply near a singularity"
        )
