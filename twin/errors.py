"""The twin's exception hierarchy. Every input check in ``twin`` raises one of these.

``TwinError`` derives from ``ValueError`` (like ``planner.errors.PlannerError``) so callers that
treat any bad request as a value error keep working.
"""

from __future__ import annotations


class TwinError(ValueError):
    """Base class of every error the twin raises on bad input or an impossible request."""


class InvalidConfig(TwinError):  # noqa: N818
    """A ``CellConfig``/``PhysicsSettings``/``CameraSpec`` field is out of range."""


class InvalidOption(TwinError):  # noqa: N818
    """A ``reset`` option (particle count, layout name, ...) is not valid."""


class UnknownArm(TwinError):  # noqa: N818
    """An action names an arm other than ``"left"`` or ``"right"``."""


class InvalidPath(TwinError):  # noqa: N818
    """A path or heading array has the wrong shape or holds NaN/inf."""


class PathOutsideTable(TwinError):  # noqa: N818
    """A path leaves the region the tool may visit (the table top and a little into the gate)."""


class UnreachablePose(TwinError):  # noqa: N818
    """No joint configuration of the arm within its limits reaches the requested tool pose."""


class ToolStateError(TwinError):  # noqa: N818
    """The action needs a tool the arm does not hold (or grasps one it already holds)."""


class UnknownAction(TwinError):  # noqa: N818
    """``step`` received something that is not one of the planner's action values."""


class NotReset(TwinError):  # noqa: N818
    """The cell was stepped or rendered before ``reset`` (or after ``close``)."""


class UnsupportedShape(TwinError):  # noqa: N818
    """The raster renderer met a visual shape it does not draw (a mesh or a plane)."""
