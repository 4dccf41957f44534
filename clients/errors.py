"""The robot client's exception hierarchy. Every fault the executor reacts to is one of these."""

# ruff: noqa: N818  (domain names, as in planner.errors: RobotFault, SafetyViolation, ...)

from __future__ import annotations


class ClientError(Exception):
    """Base class of every error raised by ``clients``."""


class ConfigError(ClientError):
    """A cell config value is missing, of the wrong type or out of range.

    Attributes:
        key: dotted name of the offending key, e.g. ``"arms.left.model"``.
    """

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key


class SafetyViolation(ClientError):
    """A pose, speed or plan failed a safety check before anything was sent to an arm."""


class RobotFault(ClientError):
    """An arm reported a fault: protective stop, e-stop, disconnect or a refused command."""


class DeadlineExceeded(ClientError):
    """A connect, motion or other call did not finish within our own deadline."""


class StoppedLatched(ClientError):
    """The cell is in the latched stop state; an operator must reset it before motion."""


class CameraFault(ClientError):
    """The camera gave no frame, a corrupt frame, or could not be opened."""


class CalibrationError(ClientError):
    """Calibration input is insufficient or degenerate (too few markers, collinear points)."""
