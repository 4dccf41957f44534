"""Which arms one run may use and whether the idle arm fences (episode params ``arms.*``).

``arms.only=left|right`` restricts the loop to one arm (the other stays parked out of the
camera's view at its reset pose); ``arms.fence=true`` lets the idle arm lower its tool as a
static fence between the pile and an open table edge while the other herds near it
(``planner.fence``). Both default to today's behaviour: two arms, no fence.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from planner.errors import InvalidInput
from planner.tasks.actions import ARMS

ARM_PARAM_PREFIX = "arms."
"""Episode params named ``arms.<field>`` set ``ArmOptions`` (``sheepdog eval --param
arms.only=left`` or ``--param arms.fence=true``)."""

_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


@dataclass(frozen=True)
class ArmOptions:
    """The arms a run may use.

    Attributes:
        only: the one arm the loop uses (``"left"`` or ``"right"``), or None for both.
        fence: whether the idle arm fences an open edge while the other herds near it
            (needs both arms: refused with ``only``).
    """

    only: str | None = None
    fence: bool = False

    def __post_init__(self) -> None:
        if self.only is not None and self.only not in ARMS:
            raise InvalidInput(f"arms.only must be one of {ARMS} (or unset), got {self.only!r}")
        if not isinstance(self.fence, bool):
            raise InvalidInput(f"arms.fence must be true or false, got {self.fence!r}")
        if self.fence and self.only is not None:
            raise InvalidInput("arms.fence needs both arms; it cannot be set with arms.only")

    @property
    def arms(self) -> tuple[str, ...]:
        """The arms the loop may use, in ``ARMS`` order."""
        return ARMS if self.only is None else (self.only,)

    @classmethod
    def from_params(cls, params: Mapping[str, Any] | None) -> ArmOptions:
        """The options named by ``arms.<field>`` entries of episode params.

        Raises:
            InvalidInput: an unknown ``arms.`` field or a bad value.
        """
        p = {
            k[len(ARM_PARAM_PREFIX) :]: v
            for k, v in (params or {}).items()
            if k.startswith(ARM_PARAM_PREFIX)
        }
        unknown = sorted(set(p) - set(cls.__dataclass_fields__))
        if unknown:
            raise InvalidInput(
                f"unknown arm settings {unknown}; valid: {sorted(cls.__dataclass_fields__)}"
            )
        only = p.get("only")
        if isinstance(only, str) and only.lower() in ("both", "none", ""):
            only = None
        return cls(only=only, fence=_flag(p.get("fence", False)))


def _flag(value: Any) -> Any:
    """A boolean param value (JSON ``true``/``false`` or their usual spellings); anything
    else is returned as it is, for ``ArmOptions`` to refuse."""
    if isinstance(value, str):
        if value.lower() in _TRUE:
            return True
        if value.lower() in _FALSE:
            return False
    if isinstance(value, int) and not isinstance(value, bool) and value in (0, 1):
        return bool(value)
    return value


def arm_usage(options: ArmOptions, actions: Sequence[Any]) -> dict[str, Any]:
    """The report row's additive arm fields for a run's action records
    (``planner.loop.records.ActionRecord``): ``arms_only`` (the one arm, or None),
    ``arms_used`` (the arms that executed a herd or push, sorted, as ``"left+right"``; ``""``
    for none) and ``fences`` (strokes with the idle arm's fence)."""
    used = sorted({a.arm for a in actions if a.action in ("herd", "push") and a.arm is not None})
    return {
        "arms_only": options.only,
        "arms_used": "+".join(used),
        "fences": sum(1 for a in actions if getattr(a, "fence", None) is not None),
    }
