"""The per-step deadline shared by the LLM and VLM calls of one loop step.

The loop starts it when it asks for a decision (:meth:`StepDeadline.start`); every model
request of that step (the task decision, the VLM's count or start choice) runs with a
timeout of at most what is left, and none starts once it has run out: the step falls back
to the rules or the image processing. So a slow model delays a step by at most the budget,
which the robot loop allows its watchdog for (``Watchdog.allow(budget_s)``), and never
stalls the arms past it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from planner.errors import InvalidInput

MIN_REQUEST_S = 0.05
"""Shortest time worth starting a request with; less counts as expired."""


class StepDeadline:
    """A monotonic budget per loop step.

    Args:
        budget_s: seconds every model call of one step may take together; None = no
            deadline (each request still has its own timeout).
        clock: monotonic clock in seconds (injectable for tests).
    """

    def __init__(
        self, budget_s: float | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if budget_s is not None and not (math.isfinite(budget_s) and 0 < budget_s <= 600):
            raise InvalidInput(f"step deadline must be in (0, 600] seconds, got {budget_s!r}")
        self.budget_s = budget_s
        self._clock = clock
        self._end: float | None = None

    def start(self) -> None:
        """Start a new step: the full budget is available again."""
        self._end = None if self.budget_s is None else self._clock() + self.budget_s

    def remaining(self) -> float:
        """Seconds left in this step (``inf`` without a budget or before :meth:`start`)."""
        if self._end is None:
            return math.inf
        return max(0.0, self._end - self._clock())

    @property
    def expired(self) -> bool:
        """True when too little is left to start a request."""
        return self.remaining() < MIN_REQUEST_S
