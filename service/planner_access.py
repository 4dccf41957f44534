"""Late imports of the planner and twin modules the routes call.

The routes import these when a request needs them, so the app starts (and health, metrics
and cohesion work) even where an optional module is not installed; a missing module answers
503 ``not-available`` problem+json rather than a crash.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from service.errors import NotAvailableError


def require(module: str) -> ModuleType:
    """Import ``module`` or raise :class:`NotAvailableError` naming it.

    Raises:
        NotAvailableError: the module (or one of its dependencies) cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise NotAvailableError(f"{module} is not available in this installation: {exc}") from None
