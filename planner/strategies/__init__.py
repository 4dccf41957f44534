"""Herding strategies, one module each behind :class:`planner.strategies.base.Strategy`."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.strategies.base import Strategy, StrategyContext

STRATEGY_MODULES: dict[str, str] = {
    "herd": "planner.strategies.herd:HerdStrategy",
    "direct": "planner.strategies.direct:DirectStrategy",
    "mpc-direct": "planner.strategies.mpc_direct:MpcDirectStrategy",
    "landmark": "planner.strategies.landmark:LandmarkStrategy",
    "strombom": "planner.strategies.strombom:StrombomStrategy",
}
STRATEGY_NAMES: tuple[str, ...] = tuple(STRATEGY_MODULES)


class UnknownStrategy(ValueError):
    """A strategy name outside ``STRATEGY_NAMES``, or one not built in this version."""


def make_strategy(name: str, ctx: StrategyContext) -> Strategy:
    """Instantiate the strategy called ``name`` (imported lazily)."""
    import importlib

    if name not in STRATEGY_MODULES:
        raise UnknownStrategy(f"unknown strategy {name!r}; valid: {', '.join(STRATEGY_NAMES)}")
    module_name, cls_name = STRATEGY_MODULES[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        raise UnknownStrategy(f"strategy {name!r} is not available in this version") from None
    cls: type[Strategy] = getattr(module, cls_name)
    return cls(ctx)
