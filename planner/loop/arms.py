"""Which arm executes a stroke, and the idle arm's fence beside it (``fenced``)."""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from planner.errors import PlannerError
from planner.fence import FencedStroke, FenceSettings, fence_candidates
from planner.strategies.base import Motion
from planner.stroke.value import Stroke, StrokeSettings
from planner.workspace import Workspace

log = logging.getLogger(__name__)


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


MAX_SCORE = 1.0
"""The highest score an arm can have on a stroke (``planner.feasibility``'s scores are 0..1)."""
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
    stays with the planned arm (and its refusal) for the executor to refuse.

    The planned arm's stroke is scored first: when that arm alone holds its tool and scores
    within ``HANDOVER_GAIN`` of ``MAX_SCORE``, no other arm can win it, so the others are
    neither planned nor scored (the same choice, without their arm checks)."""
    first = float(score(stroke))
    others = [a for a in arms if a != stroke.arm]
    if (
        first > 0
        and holds(stroke.arm)
        and not any(holds(a) for a in others)
        and first + HANDOVER_GAIN >= MAX_SCORE
    ):
        return stroke, None
    strokes = {stroke.arm: stroke}
    for arm in arms:
        if arm != stroke.arm:
            try:
                strokes[arm] = replan(arm)
            except PlannerError:
                continue
    scores = {arm: first if arm == stroke.arm else float(score(s)) for arm, s in strokes.items()}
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


MAX_SLOWDOWN = 4.0
"""Most a stroke is slowed (its times stretched) to bring an arm's joint speeds within limits."""
SLOWDOWN_MARGIN = 1.1
"""Slowing factor over the peak joint-speed fraction (10 % under the limit)."""


@dataclass(frozen=True)
class ArmChooser:
    """Finds the arm and the stroke the cell executes for a motion (one loop step's view).

    Attributes:
        plan: the stroke planner for a motion at this step (the loop's ``stroke``).
        refusal: the executor's ``refusal``.
        holds: whether an arm holds its tool.
        score: the executor's feasibility score (``choose_arm``), or None.
        speed: the executor's ``speed_fraction`` (peak joint speed over its limit for the
            stroke's arm, > 1 too fast), or None when it cannot tell.
        arms: every arm of the cell.
    """

    plan: Callable[[Motion], Stroke]
    refusal: Callable[[Stroke], str | None]
    holds: Callable[[str], bool]
    score: Callable[[Stroke], float] | None
    speed: Callable[[Stroke], float] | None
    arms: Sequence[str]

    def choose(
        self, motion: Motion, first: Stroke, factor: float = 1.0
    ) -> tuple[Stroke, str | None]:
        """``choose_arm`` for ``motion`` planned as ``first``, every arm's stroke slowed by
        ``factor``."""

        def replan(arm: str) -> Stroke:
            s = self.plan(replace(motion, arm=arm))  # type: ignore[arg-type]
            return s if factor == 1 else s.slowed(factor)

        first = first if factor == 1 else first.slowed(factor)
        return choose_arm(first, replan, self.refusal, self.arms, self.holds, self.score)

    def slowdowns(self, motion: Motion, first: Stroke) -> list[float]:
        """Factors that bring each arm's peak joint speed on the stroke within its limit
        (``SLOWDOWN_MARGIN`` under it, at most ``MAX_SLOWDOWN``), smallest first; none when
        the executor cannot tell joint speeds."""
        if self.speed is None:
            return []
        factors = set()
        for arm in self.arms:
            try:
                s = first if arm == first.arm else self.plan(replace(motion, arm=arm))  # type: ignore[arg-type]
            except PlannerError:
                continue
            peak = float(self.speed(s))
            if peak > 1 and peak * SLOWDOWN_MARGIN <= MAX_SLOWDOWN:
                factors.add(round(peak * SLOWDOWN_MARGIN, 3))
        return sorted(factors)

    def executable(self, motion: Motion, stroke: Stroke) -> tuple[Stroke, str | None]:
        """The stroke to execute for ``motion`` (planned as ``stroke``) and why the first
        choice was not taken (None when it was). When no arm can execute it, in order: the
        same stroke slowed where only a joint's speed was too high (near a singularity a
        path turns a wrist fast); each of ``alternatives(motion)`` (the action tree's other
        candidates, the crossbar turned half a turn), as planned and slowed likewise. When
        nothing helps, the planned stroke stays with its refusal, for the executor to
        refuse."""
        chosen, why = self.choose(motion, stroke)
        if why is None or chosen.arm != stroke.arm or self.refusal(chosen) is None:
            return chosen, why
        for f in self.slowdowns(motion, stroke):
            slowed, _ = self.choose(motion, stroke, f)
            if self.refusal(slowed) is None:
                log.info("the %s is slowed %.2fx to keep joint speeds in limit", stroke.name, f)
                return slowed, f"{why}; slowed {f:.2f}x to keep the joint speeds within limits"
        for alt in alternatives(motion):
            try:
                first = self.plan(alt)
                for f in (1.0, *self.slowdowns(alt, first)):
                    other, _ = self.choose(alt, first, f)
                    if self.refusal(other) is None:
                        log.info("no arm can execute the %s; an alternative is used", stroke.name)
                        slow = "" if f == 1 else f", slowed {f:.2f}x"
                        return other, f"{why}; replaced by an alternative path{slow}"
            except PlannerError:
                continue
        return chosen, why


def fenced(
    stroke: Stroke,
    centres: np.ndarray,
    workspace: Workspace,
    idle: str,
    settings: StrokeSettings,
    refusal: Callable[[Stroke], str | None],
    fence_settings: FenceSettings | None = None,
) -> FencedStroke | None:
    """``stroke`` with the ``idle`` arm's fence when it herds near an open edge, a clear fence
    position exists (``planner.fence.fence_candidates``) and the executor accepts one of
    the first ``MAX_FENCE_TRIES`` (its ``refusal`` of a ``FencedStroke`` checks the fence
    arm's reach and both arms' links); else None (the stroke goes as it is)."""
    if stroke.kind != "herd" or idle == stroke.arm:
        return None
    fields = {f: getattr(stroke, f) for f in _STROKE_FIELDS}
    tried = fence_candidates(stroke, centres, workspace, idle, settings, fence_settings)
    for fence in itertools.islice(tried, MAX_FENCE_TRIES):
        candidate = FencedStroke(**fields, fence=fence)
        why = refusal(candidate)
        if why is None:
            return candidate
        log.info("no fence at the %s edge at %s: %s", fence.edge, fence.pose[:2].round(3), why)
    return None


MAX_FENCE_TRIES = 6
"""Fence positions (``planner.fence.fence_candidates``, best first) offered to the executor
for one stroke before it goes without a fence (each costs the executor's arm checks)."""
_STROKE_FIELDS = tuple(Stroke.__dataclass_fields__)
