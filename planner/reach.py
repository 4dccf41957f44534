"""One mounted UR3 holding the T-tool: tool-down IK in the table frame, singularity margins,
link geometry from FK, and the reach map of a layout.

A tool pose is ``(x, y, z, yaw)``: the tooltip in the table frame (metres) and the crossbar
heading (radians), the tool pointing straight down.

Singular regions of the UR3 (margins computed per joint solution ``q``):
- shoulder: the wrist centre (joint 5's origin) on joint 1's axis; margin = its distance from
  that axis minus d4 (no solution at all below zero, the "dead zone");
- elbow: the arm fully stretched or folded, ``sin q3 = 0``; margin ``|sin q3|``;
- wrist: joints 4 and 6 aligned, ``sin q5 = 0``; margin ``|sin q5|``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.cell_layout import ArmMount, CellLayout
from planner.kinematics import (
    JOINT_LIMIT_RAD,
    UR3Kinematics,
    dh,
    dh_batch,
    fk_batch,
    ik_batch,
    nearest_chain,
)

LINK_RADII_M = (0.045, 0.04, 0.032, 0.032, 0.032, 0.032)
"""Capsule radius of each link (shoulder, upper arm, forearm, wrist 1-3), from urdf/ur3."""

SHOULDER_MARGIN_M = 0.04
ELBOW_MARGIN = 0.2
WRIST_MARGIN = 0.2
"""Minimum singularity margins of an accepted joint solution (see the module docstring)."""


def tool_pose_matrix(pose: np.ndarray) -> np.ndarray:
    """``T_table_tip`` (4, 4) of a tool pose (x, y, z, yaw), tool down."""
    x, y, z, yaw = (float(v) for v in pose)
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


@dataclass(frozen=True)
class Margins:
    """Singularity margins of one joint solution (see the module docstring)."""

    shoulder_m: float
    elbow: float
    wrist: float

    def ok(self) -> bool:
        """Whether every margin clears its minimum."""
        return (
            self.shoulder_m >= SHOULDER_MARGIN_M
            and self.elbow >= ELBOW_MARGIN
            and self.wrist >= WRIST_MARGIN
        )


class ArmModel:
    """A UR3 on ``mount`` holding the tool of ``layout`` (pure numpy).

    Args:
        mount: the arm's base pose.
        layout: the cell layout (tool geometry).
        kin: the arm's kinematics (UR3 DH by default).
    """

    def __init__(self, mount: ArmMount, layout: CellLayout, kin: UR3Kinematics | None = None):
        self.mount = mount
        self.arm = mount.arm
        self.kin = kin or UR3Kinematics()
        self.T_table_base = mount.T_table_base
        self.T_base_table = mount.T_base_table
        self.T_tip_flange = layout.T_tip_flange
        self.T_flange_tip = np.linalg.inv(self.T_tip_flange)

    def flange_target(self, pose: np.ndarray) -> np.ndarray:
        """``T_base_flange`` (4, 4) that puts the tooltip at ``pose``, tool down."""
        return self.T_base_table @ tool_pose_matrix(pose) @ self.T_tip_flange

    def solutions(self, pose: np.ndarray) -> np.ndarray:
        """All joint solutions (k, 6) for ``pose``; (0, 6) when out of reach."""
        return self.kin.ik(self.flange_target(pose))

    def nearest(self, pose: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The solution nearest ``q_ref`` within the joint limits, or None."""
        q = self.kin.ik_nearest(self.flange_target(pose), q_ref)
        if q is None or np.any(np.abs(q) > JOINT_LIMIT_RAD):
            return None
        return q

    def nearest_path(self, poses: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray | None, int]:
        """:meth:`nearest` along tool poses (n, 4), each from the previous solution (the
        first from ``q0``), solved at once (``planner.kinematics.ik_batch``): joints (n, 6),
        or (None, index of the first pose without a solution within the joint limits)."""
        sols, valid = self.solutions_many(poses)
        return nearest_chain(sols, valid, q0, JOINT_LIMIT_RAD)

    def solutions_many(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every joint solution of tool poses (n, 4) at once (``planner.kinematics.ik_batch``):
        solutions (n, k, 6) and whether each is one (n, k); what :meth:`nearest_path` chains
        (the same for any start joints, so checks of one path from several may share it)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 4)
        c, s = np.cos(poses[:, 3]), np.sin(poses[:, 3])
        T = np.zeros((len(poses), 4, 4))
        T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
        T[:, 2, 2] = T[:, 3, 3] = 1.0
        T[:, :3, 3] = poses[:, :3]
        return ik_batch(self.kin, self.T_base_table @ T @ self.T_tip_flange)

    def tooltip(self, q: np.ndarray) -> np.ndarray:
        """``T_table_tip`` (4, 4) for joints q, by FK."""
        return self.T_table_base @ self.kin.fk(q) @ self.T_flange_tip

    def frames(self, q: np.ndarray) -> np.ndarray:
        """Origins (7, 3) of the DH frames 0..6 (base .. flange) in the table frame."""
        T = self.T_table_base.copy()
        pts = [T[:3, 3].copy()]
        for theta, (d, a, alpha) in zip(np.asarray(q, float), self.kin.table, strict=True):
            T = T @ dh(theta, d, a, alpha)
            pts.append(T[:3, 3].copy())
        return np.array(pts)

    def frames_many(self, q: np.ndarray) -> np.ndarray:
        """:meth:`frames` of joint solutions (k, 6) at once: origins (k, 7, 3)."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        T = np.broadcast_to(self.T_table_base, (len(q), 4, 4))
        pts = [T[:, :3, 3]]
        for j, (d, a, alpha) in enumerate(self.kin.table):
            T = T @ dh_batch(q[:, j], d, a, alpha)
            pts.append(T[:, :3, 3])
        return np.stack(pts, axis=1)

    def tooltips_z(self, q: np.ndarray) -> np.ndarray:
        """Tooltip heights (k,) above the table for joint solutions (k, 6)."""
        T = self.T_table_base @ fk_batch(self.kin, np.asarray(q, dtype=float).reshape(-1, 6))
        return (T @ self.T_flange_tip)[:, 2, 3]

    def capsules(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Link capsules for joints q: segment ends (6, 2, 3) (table frame) and radii (6,).

        The links of the simplified URDF lie along the DH segments between frame origins.
        """
        f = self.frames(q)
        return np.stack([f[:-1], f[1:]], axis=1), np.asarray(LINK_RADII_M)

    def margins(self, q: np.ndarray) -> Margins:
        """Singularity margins of the joint solution q."""
        T = self.kin.fk(q)
        p05 = T[:3, 3] - self.kin.d6 * T[:3, 2]
        return Margins(
            float(np.hypot(p05[0], p05[1]) - abs(self.kin.d4)),
            float(abs(np.sin(q[2]))),
            float(abs(np.sin(q[4]))),
        )

    def margins_many(self, q: np.ndarray) -> np.ndarray:
        """:meth:`margins` of joint solutions (n, 6) at once: (n, 3) shoulder (m), elbow,
        wrist."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        T = fk_batch(self.kin, q)
        p05 = T[:, :3, 3] - self.kin.d6 * T[:, :3, 2]
        return np.column_stack(
            [np.hypot(p05[:, 0], p05[:, 1]) - abs(self.kin.d4), np.abs(np.sin(q[:, 2])),
             np.abs(np.sin(q[:, 4]))]
        )  # fmt: skip

    def margins_ok(self, q: np.ndarray) -> np.ndarray:
        """(n,) whether each joint solution (n, 6) clears every singularity margin."""
        m = self.margins_many(q)
        return (
            (m[:, 0] >= SHOULDER_MARGIN_M) & (m[:, 1] >= ELBOW_MARGIN) & (m[:, 2] >= WRIST_MARGIN)
        )

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, 6) of the flange in the base frame (linear; angular)."""
        T = np.eye(4)
        origins, axes = [], []
        for theta, (d, a, alpha) in zip(np.asarray(q, float), self.kin.table, strict=True):
            origins.append(T[:3, 3].copy())
            axes.append(T[:3, 2].copy())
            T = T @ dh(theta, d, a, alpha)
        p = T[:3, 3]
        J = np.zeros((6, 6))
        for i, (o, z) in enumerate(zip(origins, axes, strict=True)):
            J[:3, i] = np.cross(z, p - o)
            J[3:, i] = z
        return J

    def manipulability_many(self, q: np.ndarray) -> np.ndarray:
        """:meth:`manipulability` of joint solutions (k, 6) at once: (k,)."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        k = len(q)
        T = np.broadcast_to(np.eye(4), (k, 4, 4))
        origins, axes = [], []
        for j, (d, a, alpha) in enumerate(self.kin.table):
            origins.append(T[:, :3, 3])
            axes.append(T[:, :3, 2])
            T = T @ dh_batch(q[:, j], d, a, alpha)
        p = T[:, :3, 3]
        J = np.zeros((k, 6, 6))
        for i, (o, z) in enumerate(zip(origins, axes, strict=True)):
            J[:, :3, i] = np.cross(z, p - o)
            J[:, 3:, i] = z
        return np.sqrt(np.maximum(0.0, np.linalg.det(J @ np.swapaxes(J, 1, 2))))

    def manipulability(self, q: np.ndarray) -> float:
        """Yoshikawa's measure ``sqrt(det(J J^T))`` of the flange (0 at a singularity)."""
        J = self.jacobian(q)
        return float(np.sqrt(max(0.0, np.linalg.det(J @ J.T))))


def good_solutions(model: ArmModel, pose: np.ndarray) -> np.ndarray:
    """The joint solutions (k, 6) of ``pose`` whose singularity margins all clear."""
    sols = model.solutions(pose)
    keep = [q for q in sols if model.margins(q).ok()]
    return np.array(keep).reshape(-1, 6)


def branch(q: np.ndarray) -> tuple[int, int]:
    """The IK branch of a solution: the signs of (sin q3, sin q5), elbow and wrist; a motion
    that keeps clear of the singularities stays on one branch."""
    return (int(np.sign(np.sin(q[2]))), int(np.sign(np.sin(q[4]))))


@dataclass(frozen=True)
class ReachMap:
    """Which sample poses an arm reaches tool down, and how well.

    Attributes:
        points: (n, 2) sampled tooltip positions, table frame.
        heights: the sampled tooltip heights.
        reached: (n,) every height and heading has a solution clearing the margins on
            ``branch``.
        min_shoulder_m, min_elbow, min_wrist: (n,) the margins of that branch (worst over
            heights and headings; NaN where not reached).
        branch: the branch that covers most points.
    """

    points: np.ndarray
    heights: tuple[float, ...]
    reached: np.ndarray
    min_shoulder_m: np.ndarray
    min_elbow: np.ndarray
    min_wrist: np.ndarray
    branch: tuple[int, int]


def reach_map(
    model: ArmModel,
    points: np.ndarray,
    heights: tuple[float, ...],
    yaws: tuple[float, ...] = tuple(np.linspace(-np.pi, np.pi, 8, endpoint=False)),
) -> ReachMap:
    """The reach map of ``model`` over ``points`` (n, 2) at ``heights`` and headings ``yaws``."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    per_branch: dict[tuple[int, int], np.ndarray] = {}
    n = len(pts)
    for i, (x, y) in enumerate(pts):
        for z in heights:
            for yaw in yaws:
                for q in good_solutions(model, np.array([x, y, z, yaw])):
                    b = branch(q)
                    m = model.margins(q)
                    arr = per_branch.setdefault(b, np.full((n, len(heights) * len(yaws), 3), -1.0))
                    k = heights.index(z) * len(yaws) + yaws.index(yaw)
                    arr[i, k] = np.maximum(arr[i, k], [m.shoulder_m, m.elbow, m.wrist])
    if not per_branch:
        nan = np.full(n, np.nan)
        return ReachMap(pts, heights, np.zeros(n, bool), nan, nan, nan, (0, 0))
    best = max(per_branch, key=lambda b: int(np.sum(np.all(per_branch[b][:, :, 0] >= 0, axis=1))))
    arr = per_branch[best]
    reached = np.all(arr[:, :, 0] >= 0, axis=1)
    worst = np.where(reached[:, None], arr.min(axis=1), np.nan).T
    return ReachMap(pts, heights, reached, worst[0], worst[1], worst[2], best)
