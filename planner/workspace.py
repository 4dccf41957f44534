"""Geometry of the cell as the planner sees it: table, gate walls, box, tool (table frame, metres).

The table frame (spec): origin at the centre of the table top, x toward the gate, y to the
left seen from the image top, z up. The twin builds its world from ``default_workspace()`` and
the robot client reads the same numbers from its config, so planner, twin and robot agree.

Layout (top view, metres)::

      y
      ^      wall (x = gate_x, y in [opening/2, table_ymax])
      |      |
      |------+ opening (width ``gate_opening_m``) -> box beyond x = gate_x
      |      |
      +------|----> x
             wall (x = gate_x, y in [table_ymin, -opening/2])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidInput

PARTICLE_RANGE = (74, 1000)
"""Particle counts a scenario may have (inclusive), the one constant the twin, the CLI, the
robot config and the service validate against."""


@dataclass(frozen=True)
class Workspace:
    """Cell geometry in the table frame (metres).

    Attributes:
        table_x: (xmin, xmax) of the table top; the gate stands at xmax.
        table_y: (ymin, ymax) of the table top.
        gate_opening_m: width of the opening between the two gate walls.
        wall_thickness_m: thickness of the gate walls (x extent).
        wall_height_m: height of the gate walls above the table.
        box_x: (xmin, xmax) of the box beyond the gate.
        box_y: (ymin, ymax) of the box.
        box_depth_m: depth of the box floor below the table top.
        tool_length_m: length of the T-tool's pushing crossbar.
        particle_radius_m: nominal particle radius.
    """

    table_x: tuple[float, float] = (-0.36, 0.20)
    table_y: tuple[float, float] = (-0.28, 0.28)
    gate_opening_m: float = 0.15
    wall_thickness_m: float = 0.01
    wall_height_m: float = 0.04
    box_x: tuple[float, float] = (0.20, 0.36)
    box_y: tuple[float, float] = (-0.12, 0.12)
    box_depth_m: float = 0.06
    tool_length_m: float = 0.10
    particle_radius_m: float = 0.0065
    extra_walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = field(default=())

    def __post_init__(self) -> None:
        for name in ("table_x", "table_y", "box_x", "box_y"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise InvalidInput(f"{name} must be (min, max) with min < max, got {(lo, hi)}")
        for name in (
            "gate_opening_m",
            "wall_thickness_m",
            "wall_height_m",
            "box_depth_m",
            "tool_length_m",
            "particle_radius_m",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InvalidInput(f"{name} must be a positive length in metres, got {v}")
        if self.gate_opening_m >= self.table_y[1] - self.table_y[0]:
            raise InvalidInput("gate_opening_m must be narrower than the table")

    @property
    def gate_x(self) -> float:
        """x of the gate plane (the table's far edge), metres."""
        return self.table_x[1]

    @property
    def gate(self) -> np.ndarray:
        """The gate point (2,): centre of the opening, table frame, metres."""
        return np.array([self.gate_x, 0.0])

    @property
    def gate_direction(self) -> np.ndarray:
        """Unit vector (2,) pointing through the gate into the box."""
        return np.array([1.0, 0.0])

    @property
    def walls(self) -> np.ndarray:
        """Wall segments (k, 2, 2): the two gate walls' centre lines, then any extra walls."""
        half = self.gate_opening_m / 2
        x = self.gate_x
        segs = [
            [[x, half], [x, self.table_y[1]]],
            [[x, self.table_y[0]], [x, -half]],
        ]
        segs.extend([list(map(list, w)) for w in self.extra_walls])
        return np.array(segs, dtype=float)

    def in_box(self, xy: np.ndarray) -> np.ndarray:
        """Boolean mask (n,) of points (n, 2) beyond the gate plane inside the box's footprint."""
        xy = np.asarray(xy, dtype=float)
        return (
            (xy[:, 0] > self.gate_x)
            & (xy[:, 0] < self.box_x[1])
            & (xy[:, 1] > self.box_y[0])
            & (xy[:, 1] < self.box_y[1])
        )

    def on_table(self, xy: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """Boolean mask (n,) of points (n, 2) over the table top, shrunk by ``margin_m``."""
        xy = np.asarray(xy, dtype=float)
        return (
            (xy[:, 0] >= self.table_x[0] + margin_m)
            & (xy[:, 0] <= self.table_x[1] - margin_m)
            & (xy[:, 1] >= self.table_y[0] + margin_m)
            & (xy[:, 1] <= self.table_y[1] - margin_m)
        )


def default_workspace() -> Workspace:
    """The cell the twin builds and the example robot config describes."""
    return Workspace()
