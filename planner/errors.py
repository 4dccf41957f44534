"""The planner's exception hierarchy. Every input check raises one of these."""

from __future__ import annotations


class PlannerError(ValueError):
    """Base class of every error the planner raises on bad input or an impossible request."""


class InvalidInput(PlannerError):
    """An argument has the wrong shape, dtype, range, or holds NaN/inf."""


class GateInsideGroup(InvalidInput):
    """The group's outline encloses the gate point, so the action tree has no direction."""


class NoParticlesFound(PlannerError):
    """The image or state holds no particle (or too few to form a group)."""


class DegenerateContour(PlannerError):
    """A contour has fewer than 3 distinct points or zero area."""


class InfeasibleTrajectory(PlannerError):
    """No trajectory satisfies the constraints (e.g. a goal inside a wall)."""


class InvalidAction(PlannerError):
    """An action's preconditions do not hold in the current state."""


class InvalidImage(InvalidInput):
    """Encoded image bytes are empty, truncated, corrupt, or declare too many pixels."""


class UnsupportedImageFormat(InvalidImage):
    """Encoded image bytes are not in an accepted format (PNG, JPEG, or BMP where allowed)."""
