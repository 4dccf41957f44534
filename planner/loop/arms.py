"""Which arm executes a stroke (one small function the arm-choice work can replace)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from planner.errors import PlannerError
from planner.strategies.base import Motion
from planner.stroke.value import Stroke


def choose_arm(
    stroke: Stroke,
    replan: Callable[[str], Stroke],
    refusal: Callable[[Stroke], str | None],
    arms: Sequence[str],
    holds: Callable[[str], bool],
    score: Callable[[Stroke], float] | None = None,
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
        score: how well an arm executes a stroke, 0..1 (0: it cannot), e.g. the twin's
            ``planner.feasibility`` score. When given, every arm's stroke is scored and the
            best goes (``best_scored``), an arm holding its tool winning unless another
            scores ``HANDOVER_GAIN`` more.
    """
    if score is not None:
        return best_scored(stroke, replan, refusal, arms, holds, score)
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


HANDOVER_GAIN = 0.25
"""Score margin by which an arm without its tool must beat one holding its tool to be handed
the stroke (fetching the tool from the rack costs ~10 s of cell time)."""


def best_scored(
    stroke: Stroke,
    replan: Callable[[str], Stroke],
    refusal: Callable[[Stroke], str | None],
    arms: Sequence[str],
    holds: Callable[[str], bool],
    score: Callable[[Stroke], float],
) -> tuple[Stroke, str | None]:
    """``choose_arm`` by score: each arm's stroke scored; the best of the arms holding a tool
    unless an arm without one scores ``HANDOVER_GAIN`` more; a stroke no arm can execute
    stays with the planned arm (and its refusal) for the executor to refuse."""
    strokes = {stroke.arm: stroke}
    for arm in arms:
        if arm != stroke.arm:
            try:
                strokes[arm] = replan(arm)
            except PlannerError:
                continue
    scores = {arm: float(score(s)) for arm, s in strokes.items()}
    able = {arm: v for arm, v in scores.items() if v > 0}
    if not able:
        return stroke, refusal(stroke) or "no arm can execute the stroke"
    top = max(able, key=lambda a: (able[a], a == stroke.arm))
    held = {a: v for a, v in able.items() if holds(a)}
    if held:
        top_held = max(held, key=lambda a: (held[a], a == stroke.arm))
        if able[top] <= held[top_held] + HANDOVER_GAIN:
            top = top_held
    if top == stroke.arm:
        return stroke, None
    return strokes[top], (
        f"the {top} arm executes it better (score {able[top]:.2f} against "
        f"{scores[stroke.arm]:.2f} for the {stroke.arm} arm)"
    )


def alternatives(motion: Motion) -> list[Motion]:
    """Motions to try when no arm can execute ``motion``'s stroke: the action tree's other
    candidate paths (unrefined: the stroke planner clears walls and the touch-down), then
    the same path with the crossbar turned half a turn (the T is symmetric, so only the
    wrist's angle changes)."""
    out = [
        replace(
            motion,
            path=np.asarray(c),
            headings=None,
            refined=None,
            selected=i,
            clear_walls=True,
            timed=False,
            touchdown=True,
        )  # fmt: skip
        for i, c in enumerate(motion.candidates)
        if i != motion.selected and len(c) >= 2
    ]
    path = np.asarray(motion.path, dtype=float)
    if motion.headings is not None:
        heads = np.asarray(motion.headings, dtype=float)
    else:
        d = np.diff(path, axis=0)
        heads = np.arctan2(d[:, 1], d[:, 0])
        heads = np.r_[heads, heads[-1:]]
    out.append(replace(motion, headings=(heads + 2 * np.pi) % (2 * np.pi) - np.pi))
    return out
