"""Where the two UR3s are mounted: the one description the twin and the robot config share.

A mount is the pose of an arm's base frame (the UR base frame: z along joint 1's axis) in the
table frame, given as a position and roll-pitch-yaw angles with ``R = Rz(yaw) Ry(pitch)
Rx(roll)`` (PyBullet's ``getQuaternionFromEuler`` convention). The twin builds its arms from
it (``twin.arms``); the robot config derives each arm's ``T_base_table`` from it or checks a
calibrated one against it (``clients.config``).

Assumption (no drawing of the real cell exists): both UR3s hang from a gantry beam 0.55 m
above the table, on brackets at y = +-0.28 m (over the table's side edges) that turn their
bases sideways: base z axis horizontal, pointing at the table's centre line. Why:
- A vertical base, upright or hanging, has a dead zone of radius d4 = 0.112 m around its axis
  where the tool cannot point down, and a UR3's ~0.45 m tool-down reach cannot cover this
  0.56 m table from outside it; so with vertical bases some table point is always out of an
  arm's reach (the old layout: 87 % of the table per arm).
- Turned sideways, the dead zone is a horizontal cylinder around the bracket's axis 0.55 m
  up, far above the tool's working heights (flange 0.19-0.29 m above the table).
- The top-down camera (0.75 m up) must not see the shoulders, which never move: a shoulder
  at |y| < 0.12 m (0.55 m up) would hide up to a 0.17 m disc of the table's back corners.
  Bases at |y| = 0.28 m put the shoulders at |y| = 0.128 m, just outside the view.
Measured (``planner.reach.reach_map``, 3 cm grid over the table within 2 cm of its edges plus
the gate entry, tooltip heights 0.002/0.06/0.10 m, 8 headings; margins >= 0.04 m from the
shoulder singularity, |sin q3|, |sin q5| >= 0.2, one IK branch per arm): both arms reach
97.6 % of the points, and together they reach all of them; what one arm misses are the two
far corners on the other arm's side (|y| > 0.23 m at x < -0.33 m or x > 0.13 m). Both arms
reaching the whole table and the shoulders out of view exclude each other with a UR3.
Racks and park points lie behind the table's back edge, outside the camera's view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidInput

ARM_NAMES = ("left", "right")


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation (3, 3) ``Rz(yaw) Ry(pitch) Rx(roll)``, radians."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _finite(name: str, values: tuple[float, ...], n: int) -> None:
    if len(values) != n or not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        raise InvalidInput(f"{name} must be {n} finite numbers, got {values!r}")


@dataclass(frozen=True)
class ArmMount:
    """One arm's base pose, tool rack and park point (table frame, metres, radians).

    Attributes:
        arm: ``"left"`` or ``"right"``.
        base_xyz: origin of the UR base frame.
        base_rpy: its orientation, ``Rz(yaw) Ry(pitch) Rx(roll)``.
        rack_xy: centre of the rack's top face (z = 0), where the tool stands when not held.
        park_xy: where the held tool waits between strokes (at ``CellLayout.park_z_m``),
            chosen so that the arm stays out of the camera's view.
    """

    arm: str
    base_xyz: tuple[float, float, float]
    base_rpy: tuple[float, float, float]
    rack_xy: tuple[float, float]
    park_xy: tuple[float, float]

    def __post_init__(self) -> None:
        if self.arm not in ARM_NAMES:
            raise InvalidInput(f"arm must be one of {ARM_NAMES}, got {self.arm!r}")
        _finite("base_xyz", tuple(self.base_xyz), 3)
        _finite("base_rpy", tuple(self.base_rpy), 3)
        _finite("rack_xy", tuple(self.rack_xy), 2)
        _finite("park_xy", tuple(self.park_xy), 2)

    @property
    def T_table_base(self) -> np.ndarray:
        """Base pose (4, 4) in the table frame: base-frame points -> table frame."""
        T = np.eye(4)
        T[:3, :3] = rpy_matrix(*self.base_rpy)
        T[:3, 3] = self.base_xyz
        return T

    @property
    def T_base_table(self) -> np.ndarray:
        """Table-frame points -> this arm's base frame (4, 4) (the robot config's key)."""
        T = self.T_table_base
        out = np.eye(4)
        out[:3, :3] = T[:3, :3].T
        out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
        return out


def _default_mounts() -> tuple[ArmMount, ArmMount]:
    h = math.pi / 2
    return (
        ArmMount("left", (-0.10, 0.28, 0.55), (h, 0.0, 0.0), (-0.44, 0.24), (-0.44, 0.24)),
        ArmMount("right", (-0.10, -0.28, 0.55), (-h, 0.0, 0.0), (-0.44, -0.24), (-0.44, -0.24)),
    )


@dataclass(frozen=True)
class CellLayout:
    """The arms of the cell and the tool they hold.

    Attributes:
        mounts: one ``ArmMount`` per arm, names unique.
        tool_mate_z_m: height of the tool's grip face (mates with the flange) above its tip.
        transit_z_m: tooltip height for moves through the air (above walls and particles).
        park_z_m: tooltip height at the park point.
    """

    mounts: tuple[ArmMount, ...] = field(default_factory=_default_mounts)
    tool_mate_z_m: float = 0.185
    transit_z_m: float = 0.10
    park_z_m: float = 0.10

    def __post_init__(self) -> None:
        names = [m.arm for m in self.mounts]
        if not names or len(set(names)) != len(names):
            raise InvalidInput(f"mounts need unique arm names, got {names}")
        for name in ("tool_mate_z_m", "transit_z_m", "park_z_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v < 1):
                raise InvalidInput(f"{name} must be in (0, 1) m, got {v!r}")

    @property
    def arms(self) -> tuple[str, ...]:
        """The mounted arms' names."""
        return tuple(m.arm for m in self.mounts)

    def mount(self, arm: str) -> ArmMount:
        """The mount of ``arm``; raises ``InvalidInput`` for an arm not in the layout."""
        for m in self.mounts:
            if m.arm == arm:
                return m
        raise InvalidInput(f"arm must be one of {self.arms}, got {arm!r}")

    @property
    def T_tip_flange(self) -> np.ndarray:
        """Flange pose (4, 4) in the tooltip frame: on the grip face, z down the handle."""
        return np.array(
            [
                [1.0, 0, 0, 0],
                [0, -1.0, 0, 0],
                [0, 0, -1.0, self.tool_mate_z_m],
                [0, 0, 0, 1.0],
            ]
        )


def default_layout() -> CellLayout:
    """The layout the twin builds and the example robot config describes."""
    return CellLayout()
