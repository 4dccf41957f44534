"""The ``[arms.<name>]`` tables: each arm's base transform and rack pose from the one cell
layout (``planner.cell_layout``), or checked against it, and its reach annulus."""

from __future__ import annotations

import math

import numpy as np

from clients.config_reader import Reader, rigid_matrix
from clients.config_values import MODEL_RATE_HZ, ArmConfig, ToolConfig
from clients.errors import ConfigError
from clients.poses import tool_path_to_tcp_poses
from planner.cell_layout import ArmMount, CellLayout

MOUNT_TOLERANCE_M = 0.05
MOUNT_TOLERANCE_RAD = 0.10
"""How far a calibrated ``T_base_table`` may lie from the layout's mount (calibration corrects
millimetres and a few degrees, not a different cell)."""


def mount_deviation(T_base_table: np.ndarray, mount: ArmMount) -> tuple[float, float]:
    """(base position offset in metres, rotation angle in radians) between a
    ``T_base_table`` and the layout's ``mount``."""
    D = np.asarray(T_base_table, dtype=float) @ mount.T_table_base  # identity when equal
    angle = math.acos(max(-1.0, min(1.0, (float(np.trace(D[:3, :3])) - 1) / 2)))
    return float(np.linalg.norm(D[:3, 3])), angle


def _base_transform(r: Reader, name: str, layout: CellLayout) -> np.ndarray:
    """``T_base_table``: derived from ``layout``'s mount when absent; when given, checked
    against it unless ``custom_mount = true`` (a cell built differently)."""
    mount = layout.mount(name)
    raw = r.raw("T_base_table", default=None)
    custom = r.boolean("custom_mount", default=False)
    if raw is None:
        if custom:
            raise ConfigError(r.key("T_base_table"), "is required with custom_mount = true")
        return mount.T_base_table
    T = rigid_matrix(raw, r.key("T_base_table"))
    if not custom:
        dist, angle = mount_deviation(T, mount)
        if dist > MOUNT_TOLERANCE_M or angle > MOUNT_TOLERANCE_RAD:
            raise ConfigError(
                r.key("T_base_table"),
                f"lies {dist:.3f} m / {angle:.3f} rad from planner.cell_layout's {name} mount "
                f"(base at {mount.base_xyz}); omit it to use the layout, fix the calibration, "
                "or set custom_mount = true for a cell built differently",
            )
    return T


REACH_MAX_M = 0.70
"""Default outer radius of an arm's reach annulus: the TCP's distance from joint 1's axis
(a UR3's 0.50 m flange reach plus the 0.15 m tool, rounded up). With the layout's bases turned
sideways 0.55 m above the table, table points at TCP heights 0.008-0.12 m lie 0.43-0.64 m from
that axis; the IK check (``safety.ik_check``) is the exact test."""


def _rack_pose(r: Reader) -> tuple[float, ...]:
    """The taught rack pose, or ``()`` when omitted: derived from the layout (needs the mount's
    rack point, so ``custom_mount = true`` requires it)."""
    if r.raw("rack_pose", default=None) is None:
        if r.boolean("custom_mount", default=False):
            raise ConfigError(r.key("rack_pose"), "is required with custom_mount = true")
        return ()
    return r.vector("rack_pose", 6)


def layout_rack_pose(
    T_base_table: np.ndarray, mount: ArmMount, tool: ToolConfig
) -> tuple[float, ...]:
    """The rack pose (UR pose vector, base frame) of a layout mount: the TCP ``tool.height_m``
    above the centre of the rack's top face (``mount.rack_xy``), pointing down, crossbar at
    heading 0 (as the twin stands the tool in its rack)."""
    x, y = mount.rack_xy
    pose = tool_path_to_tcp_poses(
        np.array([[x, y, 0.0]]), T_base_table, tool.height_m, tool.yaw_offset_rad
    )[0]
    return tuple(float(v) for v in pose)


def arm_config(r: Reader, name: str, layout: CellLayout) -> ArmConfig:
    """One ``[arms.<name>]`` table, validated (``layout`` gives the mount and rack)."""
    model = r.choice("model", tuple(MODEL_RATE_HZ))
    arm = ArmConfig(
        name=name,
        host=r.string("host"),
        model=model,
        T_base_table=_base_transform(r, name, layout),
        rack_pose=_rack_pose(r),
        rack_approach_m=r.number("rack_approach_m", 0.0, 0.3, default=0.05),
        reach_min_m=r.number("reach_min_m", 0.0, 1.0, default=0.12),
        reach_max_m=r.number("reach_max_m", 0.05, 1.5, default=REACH_MAX_M),
    )
    if arm.reach_min_m >= arm.reach_max_m:
        raise ConfigError(r.key("reach_min_m"), "must be less than reach_max_m")
    if not arm.host:
        raise ConfigError(r.key("host"), "must be a host name or IP address, got ''")
    r.done()
    return arm
