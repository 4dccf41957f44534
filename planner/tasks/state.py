"""Symbolic task state and the preconditions/effects of the Table II actions.

The state is what the symbolic planner knows beyond the scene geometry: which arm holds its
tool, the latest particle counts, what the last ``check`` found and what happened since.
``violations`` lists why an action may not run now; ``apply`` returns the state after it.
Each arm has its own T-tool on its own rack (``tool:left`` on ``rack:left`` ...).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from planner.errors import InvalidAction
from planner.tasks.actions import ACTION_KINDS, ARM_ACTIONS, ARMS, Action

DONE = "done"
"""A terminal decision (not a Table II action): nothing left to do, every tool is back."""


@dataclass(frozen=True)
class TaskPolicy:
    """What the preconditions allow beyond the safe defaults.

    Attributes:
        allow_release_with_particles: let ``release`` run while the last check found particles
            on the table (or no check ran since the last motion). Off by default: the paper
            releases only "if there are no remains".
    """

    allow_release_with_particles: bool = False


def _count(name: str, value: object) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidAction(f"{name} must be a particle count >= 0 or None, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class TaskState:
    """The symbolic state of one episode.

    Attributes:
        holding: arms that hold their tool, in ``ARMS`` order.
        particles_on_table: latest count on the table (observation or check), or None.
        seen_initial: what the first observation counted on the table (perception), or None
            before it; ``seen_initial - particles_on_table`` estimates what was delivered
            (the cell has no sensor in the box, so the planner never knows the true count).
        checked_on_table: what the latest ``check`` counted on the table, or None when no
            check ran since the last herd/push (the count is then stale).
        herds: herd actions so far.
        pushes: push actions so far.
        herds_since_check: herd actions since the last check.
        last_action: kind of the last applied action, or None at the start.
        steps: actions applied so far.
        done: every tool is back and the last check found no particle on the table.
    """

    holding: tuple[str, ...] = ()
    particles_on_table: int | None = None
    seen_initial: int | None = None
    checked_on_table: int | None = None
    herds: int = 0
    pushes: int = 0
    herds_since_check: int = 0
    last_action: str | None = None
    steps: int = 0
    done: bool = False

    def __post_init__(self) -> None:
        holding = tuple(self.holding)
        bad = [a for a in holding if a not in ARMS]
        if bad or len(set(holding)) != len(holding):
            raise InvalidAction(f"holding must be distinct arms from {ARMS}, got {holding!r}")
        object.__setattr__(self, "holding", tuple(a for a in ARMS if a in holding))
        for name in ("particles_on_table", "seen_initial", "checked_on_table"):
            _count(name, getattr(self, name))
        for name in ("herds", "pushes", "herds_since_check", "steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InvalidAction(f"{name} must be an integer >= 0, got {v!r}")
        if self.last_action is not None and self.last_action not in ACTION_KINDS:
            raise InvalidAction(f"last_action must be one of {ACTION_KINDS} or None")
        if not isinstance(self.done, bool):
            raise InvalidAction(f"done must be a bool, got {self.done!r}")

    def holds(self, arm: str) -> bool:
        """Whether ``arm`` holds its tool."""
        return arm in self.holding

    def observe(self, on_table: int | None) -> TaskState:
        """The state with the count of a new observation (None keeps the previous count);
        the first count becomes ``seen_initial``."""
        on_table = _count("on_table", on_table)
        if on_table is None:
            return self
        initial = on_table if self.seen_initial is None else self.seen_initial
        return replace(self, particles_on_table=on_table, seen_initial=initial)

    @property
    def delivered_estimate(self) -> int | None:
        """Particles presumed delivered: ``seen_initial - particles_on_table`` (>= 0), an
        estimate from the camera's counts, None before the first observation."""
        if self.seen_initial is None or self.particles_on_table is None:
            return None
        return max(0, self.seen_initial - self.particles_on_table)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (lists for tuples)."""
        d = asdict(self)
        d["holding"] = list(self.holding)
        return d

    @classmethod
    def from_dict(cls, data: object) -> TaskState:
        """Inverse of :meth:`to_dict`; unknown keys are rejected.

        Raises:
            InvalidAction: not a dict, unknown keys, or ill-typed values.
        """
        if not isinstance(data, dict):
            raise InvalidAction(f"task state must be a JSON object, got {type(data).__name__}")
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise InvalidAction(f"unknown task state fields {sorted(unknown)}")
        d = dict(data)
        if "holding" in d:
            if not isinstance(d["holding"], list | tuple):
                raise InvalidAction(f"holding must be a list of arms, got {d['holding']!r}")
            d["holding"] = tuple(d["holding"])
        return cls(**d)


def violations(
    kind: str, arm: str | None, state: TaskState, policy: TaskPolicy | None = None
) -> tuple[str, ...]:
    """Why action ``kind`` by ``arm`` may not run in ``state`` (empty when it may).

    Preconditions: nothing runs once the task is done; ``grasp`` needs an empty-handed arm;
    ``herd``/``push`` need the arm to hold its tool and particles on the table; ``release``
    needs the tool and, unless the policy allows otherwise, a check since the last motion
    that found no particle on the table; ``done`` needs every tool back and such a check.
    """
    policy = policy or TaskPolicy()
    if kind != DONE and kind not in ACTION_KINDS:
        return (f"unknown action {kind!r}; valid: {ACTION_KINDS + (DONE,)}",)
    if state.done:
        return () if kind == DONE else ("the task is done; nothing may run after it",)
    problems: list[str] = []
    if kind in ARM_ACTIONS and arm not in ARMS:
        return (f"{kind} needs an arm in {ARMS}, got {arm!r}",)
    if kind == "grasp" and arm is not None and state.holds(arm):
        problems.append(f"the {arm} arm already holds its tool")
    if kind in ("herd", "push", "release") and arm is not None and not state.holds(arm):
        problems.append(f"the {arm} arm holds no tool; grasp first")
    if kind in ("herd", "push") and state.particles_on_table == 0:
        problems.append(f"no particle on the table to {kind}")
    clear = state.checked_on_table == 0
    if kind == "release" and not clear and not policy.allow_release_with_particles:
        found = (
            "no check since the last motion"
            if state.checked_on_table is None
            else f"the last check found {state.checked_on_table} on the table"
        )
        problems.append(f"release needs a check that found no particle on the table ({found})")
    if kind == DONE:
        if state.holding:
            problems.append(f"tools still held by {list(state.holding)}; release first")
        if not clear:
            problems.append("done needs a check that found no particle on the table")
    return tuple(problems)


def validate(
    kind: str, arm: str | None, state: TaskState, policy: TaskPolicy | None = None
) -> None:
    """Raise :class:`InvalidAction` naming every violated precondition."""
    problems = violations(kind, arm, state, policy)
    if problems:
        raise InvalidAction(f"{kind}({arm or ''}) not allowed: " + "; ".join(problems))


def apply(
    kind: str,
    arm: str | None,
    state: TaskState,
    *,
    check_count: int | None = None,
    policy: TaskPolicy | None = None,
) -> TaskState:
    """The state after action ``kind`` (validated first).

    Args:
        kind: an entry of ``ACTION_KINDS`` or ``"done"``.
        arm: the acting arm (ignored for ``check``/``done``).
        state: the state before the action.
        check_count: for ``check``, the particles it counted on the table (defaults to the
            latest observed count).
        policy: precondition policy.

    Raises:
        InvalidAction: a precondition does not hold, or ``check`` has no count at all.
    """
    validate(kind, arm, state, policy)
    if kind == DONE:
        return replace(state, done=True)
    before = state
    state = replace(state, last_action=kind, steps=state.steps + 1)
    if kind == "grasp":
        return replace(state, holding=(*state.holding, str(arm)))
    if kind == "herd":
        return replace(
            state,
            herds=state.herds + 1,
            herds_since_check=state.herds_since_check + 1,
            checked_on_table=None,
        )
    if kind == "push":
        return replace(state, pushes=state.pushes + 1, checked_on_table=None)
    if kind == "check":
        count = _count("check_count", check_count)
        if count is None:
            count = before.particles_on_table
        if count is None:
            raise InvalidAction("check needs a count: pass check_count or observe first")
        return replace(
            state,
            checked_on_table=count,
            particles_on_table=count,
            herds_since_check=0,
        )
    holding = tuple(a for a in state.holding if a != arm)
    done = not holding and state.checked_on_table == 0
    return replace(state, holding=holding, done=done)


def apply_action(
    action: Action,
    state: TaskState,
    *,
    check_count: int | None = None,
    policy: TaskPolicy | None = None,
) -> TaskState:
    """:func:`apply` for an action value (``Grasp``, ``Herd``, ...)."""
    return apply(
        action.name,
        getattr(action, "arm", None),
        state,
        check_count=check_count,
        policy=policy,
    )
