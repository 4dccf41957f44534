"""Which arm executes a stroke (one small function the arm-choice work can replace)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from planner.stroke.value import Stroke


def choose_arm(
    stroke: Stroke,
    replan: Callable[[str], Stroke],
    refusal: Callable[[Stroke], str | None],
    arms: Sequence[str],
    holds: Callable[[str], bool],
) -> tuple[Stroke, str | None]:
    """The stroke to execute and why the first choice was refused (None when it was not).

    Today's rule: the planned arm if its UR3 can execute the stroke; else another arm that
    can (the one holding a tool first), with the stroke planned again for that arm's tool;
    a stroke no arm can execute stays with the planned arm, for the executor to refuse.

    Args:
        stroke: the stroke planned for the task planner's arm.
        replan: plans the same motion for another arm.
        refusal: the executor's ``refusal``.
        arms: every arm of the cell.
        holds: whether an arm holds its tool.
    """
    why = refusal(stroke)
    if why is None:
        return stroke, None
    others = [a for a in arms if a != stroke.arm]
    others.sort(key=lambda a: not holds(a))
    for arm in others:
        candidate = replan(arm)
        if refusal(candidate) is None:
            return candidate, why
    return stroke, why
