"""TCP poses: table-frame tool paths to UR pose vectors in an arm's base frame.

A UR pose is ``[x, y, z, rx, ry, rz]``: position in metres and a rotation vector (axis times
angle, radians) in the arm's base frame. The tool points down (its z axis along the table's
-z) and its x axis points along the direction of travel, so the T-tool's crossbar, along the
tool's y axis, is perpendicular to the motion (the planner's heading convention).
"""

from __future__ import annotations

import numpy as np

from clients.errors import SafetyViolation


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation matrix (3, 3) about z by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) of fixed-axis roll-pitch-yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rot_z(yaw) @ ry @ rx


def tool_down_matrix(heading_rad: float) -> np.ndarray:
    """Orientation (3, 3) of a downward tool whose x axis points along ``heading_rad``.

    ``Rz(heading) Rx(pi)``: columns are the tool's x (travel), y (crossbar) and z (down) axes
    in the table frame.
    """
    flip = np.diag([1.0, -1.0, -1.0])
    return rot_z(heading_rad) @ flip


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix, robust at angles near pi.

    Goes through the unit quaternion (largest-component extraction, Shepperd's method), so
    the tool-down orientations, which are all half-turns, convert without loss.
    """
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    cands = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * np.sqrt(1.0 + tr)
        x, y, z = (
            (m[2, 1] - m[1, 2]) / (4 * w),
            (m[0, 2] - m[2, 0]) / (4 * w),
            (m[1, 0] - m[0, 1]) / (4 * w),
        )
    elif i == 1:
        x = 0.5 * np.sqrt(1.0 + 2 * m[0, 0] - tr)
        w, y, z = (
            (m[2, 1] - m[1, 2]) / (4 * x),
            (m[0, 1] + m[1, 0]) / (4 * x),
            (m[0, 2] + m[2, 0]) / (4 * x),
        )
    elif i == 2:
        y = 0.5 * np.sqrt(1.0 + 2 * m[1, 1] - tr)
        w, x, z = (
            (m[0, 2] - m[2, 0]) / (4 * y),
            (m[0, 1] + m[1, 0]) / (4 * y),
            (m[1, 2] + m[2, 1]) / (4 * y),
        )
    else:
        z = 0.5 * np.sqrt(1.0 + 2 * m[2, 2] - tr)
        w, x, y = (
            (m[1, 0] - m[0, 1]) / (4 * z),
            (m[0, 2] + m[2, 0]) / (4 * z),
            (m[1, 2] + m[2, 1]) / (4 * z),
        )
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    v = np.array([x, y, z])
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(s, w)
    return v / s * angle


def rotvec_to_matrix(rv: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector (Rodrigues' formula)."""
    rv = np.asarray(rv, dtype=float)
    angle = float(np.linalg.norm(rv))
    if angle < 1e-12:
        return np.eye(3)
    k = rv / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points (n, 3); returns a new (n, 3) array."""
    p = np.asarray(points, dtype=float)
    return p @ T[:3, :3].T + T[:3, 3]


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse (4, 4) of a rigid transform."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def raised_to(pose_base: np.ndarray, T_base_table: np.ndarray, z_table_m: float) -> np.ndarray:
    """A TCP pose (6,) (base frame, UR pose vector) moved along the table's up axis until its
    table-frame height is ``z_table_m`` (metres); one already higher is returned as it is.
    The orientation is kept."""
    p = np.array(pose_base, dtype=float)
    T = np.asarray(T_base_table, dtype=float)
    z = float(transform_points(invert_transform(T), p[None, :3])[0, 2])
    p[:3] += T[:3, 2] * max(0.0, z_table_m - z)
    return p


def unwrap_headings(headings: np.ndarray) -> np.ndarray:
    """Headings (n,) shifted by multiples of pi to turn the wrist as little as possible.

    The crossbar is symmetric, so a heading and the heading plus pi push the same way; this
    keeps consecutive tool yaws within pi/2 of each other.
    """
    h = np.asarray(headings, dtype=float).copy()
    for i in range(1, h.shape[0]):
        h[i] -= np.pi * np.round((h[i] - h[i - 1]) / np.pi)
    return h


def tool_path_to_tcp_poses(
    states: np.ndarray,
    T_base_table: np.ndarray,
    height_m: float,
    yaw_offset_rad: float = 0.0,
) -> np.ndarray:
    """Convert a table-frame tool path to UR TCP poses in one arm's base frame.

    Args:
        states: (n, 3) tooltip states ``[x, y, theta]``, metres / radians, table frame;
            theta is the direction of travel.
        T_base_table: (4, 4) rigid transform taking table-frame points into the base frame.
        height_m: TCP height above the table top, metres.
        yaw_offset_rad: tool yaw relative to the heading as mounted on the flange.

    Returns:
        (n, 6) poses ``[x, y, z, rx, ry, rz]`` in the base frame.

    Raises:
        SafetyViolation: non-finite states.
    """
    s = np.asarray(states, dtype=float)
    if s.ndim != 2 or s.shape[1] != 3 or not np.all(np.isfinite(s)):
        raise SafetyViolation(f"tool path must be finite (n, 3) [x, y, theta], got {s.shape}")
    headings = unwrap_headings(s[:, 2]) + yaw_offset_rad
    pts = np.column_stack([s[:, :2], np.full(s.shape[0], height_m)])
    pos = transform_points(T_base_table, pts)
    R_bt = T_base_table[:3, :3]
    out = np.empty((s.shape[0], 6))
    out[:, :3] = pos
    for i, h in enumerate(headings):
        out[i, 3:] = matrix_to_rotvec(R_bt @ tool_down_matrix(float(h)))
    return out


def tcp_poses_to_tool_path(
    poses: np.ndarray, T_base_table: np.ndarray, yaw_offset_rad: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`tool_path_to_tcp_poses`: base-frame poses to table-frame (xyz, heading).

    Returns:
        ((n, 3) positions in the table frame, (n,) headings in radians).
    """
    p = np.asarray(poses, dtype=float)
    T_tb = invert_transform(T_base_table)
    xyz = transform_points(T_tb, p[:, :3])
    headings = np.empty(p.shape[0])
    for i in range(p.shape[0]):
        R_table_tool = T_tb[:3, :3] @ rotvec_to_matrix(p[i, 3:])
        x_axis = R_table_tool[:, 0]
        headings[i] = np.arctan2(x_axis[1], x_axis[0]) - yaw_offset_rad
    return xyz, headings


def stroke_to_tcp_poses(
    poses: np.ndarray,
    T_base_table: np.ndarray,
    height_m: float,
    work_z_m: float,
    yaw_offset_rad: float = 0.0,
) -> np.ndarray:
    """A planned stroke's tool poses as UR TCP poses in one arm's base frame.

    Args:
        poses: (k, 4) tooltip poses ``(x, y, z, yaw)``, table frame (``planner.stroke``);
            yaw continuous along the stroke.
        T_base_table: (4, 4) rigid transform taking table-frame points into the base frame.
        height_m: TCP height above the table top with the tooltip at ``work_z_m``.
        work_z_m: the stroke's working tooltip height; the TCP rises with the tooltip.
        yaw_offset_rad: tool yaw relative to the heading as mounted on the flange.

    Returns:
        (k, 6) poses ``[x, y, z, rx, ry, rz]`` in the base frame.

    Raises:
        SafetyViolation: non-finite or ill-shaped poses.
    """
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 4 or not np.all(np.isfinite(p)):
        raise SafetyViolation(f"stroke poses must be finite (k, 4) [x, y, z, yaw], got {p.shape}")
    pts = np.column_stack([p[:, :2], height_m + p[:, 2] - work_z_m])
    out = np.empty((p.shape[0], 6))
    out[:, :3] = transform_points(T_base_table, pts)
    R_bt = T_base_table[:3, :3]
    for i, h in enumerate(p[:, 3] + yaw_offset_rad):
        out[i, 3:] = matrix_to_rotvec(R_bt @ tool_down_matrix(float(h)))
    return out


def tcp_poses_to_stroke(
    poses_base: np.ndarray,
    T_base_table: np.ndarray,
    height_m: float,
    work_z_m: float,
    yaw_offset_rad: float = 0.0,
    yaw_ref: float = 0.0,
) -> np.ndarray:
    """Inverse of :func:`stroke_to_tcp_poses`: (k, 4) table-frame tooltip poses, the yaw made
    continuous and its first value within pi of ``yaw_ref``."""
    xyz, headings = tcp_poses_to_tool_path(poses_base, T_base_table, yaw_offset_rad)
    yaw = np.asarray(headings, dtype=float).copy()
    yaw[0] = yaw_ref + (yaw[0] - yaw_ref + np.pi) % (2 * np.pi) - np.pi
    for i in range(1, yaw.shape[0]):
        yaw[i] = yaw[i - 1] + (yaw[i] - yaw[i - 1] + np.pi) % (2 * np.pi) - np.pi
    return np.column_stack([xyz[:, :2], xyz[:, 2] - height_m + work_z_m, yaw])
