"""The rule-based task planner: the paper's description-based planner as explicit rules.

Deterministic and offline: the default of the twin loop and CI, and the fallback of the LLM
planner. Rules, first match wins (the paper's sequence "grasp, herd, check, push, check,
release"):

1. the task is done -> ``done``;
2. the last check found no particle on the table -> ``release`` a held tool, else ``done``;
3. no tool held -> ``grasp`` with the configured arm, else the arm on the target group's side;
4. a push since the last check, ``check_every_herds`` herds since it, or (vision check,
   paper's "group size smaller than a certain size") few particles left after a motion ->
   ``check``; with ``skip_checks_below`` (half the first count by default) not in the end
   phase while the observation shows a group (the image already shows what is left: the
   motion follows at once, the check comes when no group is seen);
5. no group visible -> ``check`` (re-observe; the check's sensitive pass finds stragglers);
6. target: with several groups of ``min_group_particles`` or more, with
   ``clear_residue_first`` (off by default) a smaller group that is already near the gate
   and compact first (the flanks a push leaves beside the opening go through before the
   main group is pushed again), else the outlying one (centroid farthest from the gate,
   ties to the larger group: the rearmost group is herded up to the others, as
   ``planner.pipeline.plan_scene`` orders them), else the main group; with
   ``defer_below`` (10 by default) the choice is made among the groups of that many
   particles or more while there is one (the smaller ones wait); with no group of
   ``min_group_particles`` or more, with ``sweep_stragglers`` (on by default) the
   straggler whose straight push to the gate sweeps the most particles
   (:func:`planner.tasks.endgame.sweep_cover`), else the main group;
   ``herd`` it while it is far from the gate or loose (cohesiveness below the threshold),
   ``push`` it when it is close and compact, or in the end phase when it is compact and
   smaller than ``push_small_below`` (10 by default) wherever it is; when the graph lists
   candidate trajectories for that group, the decision names the one the paper's rule picks
   (the candidate starting at the most outlying farthest point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput
from planner.tasks.actions import ARMS
from planner.tasks.base import Decision
from planner.tasks.endgame import in_end_phase, sweep_cover
from planner.tasks.knowledge_graph import GroupNode, SceneGraph
from planner.tasks.state import DONE, TaskState


@dataclass(frozen=True)
class RuleSettings:
    """Thresholds of the rules (our choices; the paper gives no numbers).

    Attributes:
        near_gate_m: a group whose centroid is within this distance of the gate may be
            pushed; 0.15 m is about 1.5 pile radii of 140 particles of 6.5 mm radius.
        cohesion_threshold: cohesiveness (fraction) at or above which a group counts as
            compact; 0.5 sits between the scattered start and the paper's herded 0.68.
        min_group_particles: groups smaller than this are stragglers, not subgroups to
            herd first (the spec counts clusters of 3 or more).
        few_particles: at or below this many particles on the table a motion is followed
            by a check (the paper's vision verification when the group gets small).
        check_every_herds: also check after this many herds in a row (0: only after pushes).
        default_arm: arm to grasp with and herd with; None picks the target group's side.
        max_shaping_herds: a group near the gate that is still loose is pushed anyway after
            this many herds since the last check, so shaping that stalls cannot loop.
        clear_residue_first: push a smaller group that is near the gate and compact before
            working on the others (rule 6). Off: on four twin seeds (dt 1/180 s) it left the
            clusters unchanged and moved the mean cohesiveness by -0.012..+0.014.
        defer_below: while a group of this many particles or more is on the table, smaller
            groups are left for later (rule 6 chooses among the large ones; the stragglers
            are gathered, outlying first, once none is left); 0 = off. Herding the small
            groups of a scattered (``random``) layout into the pile one by one leaves bumps
            on it; with 10, on development seeds 0..49 (herd, arms) the herding-phase
            cohesiveness rose 0.701 -> 0.710 (random layout 0.649 -> 0.704, the others
            0.712 both) for 0.8 more actions (36.4) and 9 s more sim time (228 s), but seed
            38 ran out of its 80 actions with 3 candies left (49/50, the issue's 98 %; on
            main it took all 80). On seen test seeds 1000..1039: 0.698 -> 0.708, 40/40,
            38.6 actions (37.3). With 6: 0.712 on 0..49 but 48/50 (seeds 38, 39 out of
            actions). The default since the seventh session: with the other changes merged
            (arms planning, perception) development seeds 0..49 give 49/50 (seed 38 at the
            budget), cohesiveness 0.710 +- 0.024, 38.9 actions.
        skip_checks_below: the end phase, as a fraction of the first observation's count:
            once the table holds at most this fraction of it, a push (or, with few
            particles, a motion) is not followed by a check while the observation shows a
            group to work on; the check comes when no group is seen (rule 5), and ``done``
            still needs a check that counts none. In the straggler phase every push
            delivers one to three candies and was followed by a check that changes nothing
            the next push needs (development seed 38, arms: the last 20 candies took 40
            actions). 0 = off: a check after every push (the paper's sequence). 0.5 by
            default, the herding phase's own bound (the cohesion figures are taken while at
            least half is on the table, so they cannot change): on development seeds 0..49
            (herd, arms) 50/50 in the box (49/50 with 0: seed 38 out of its 80 actions),
            28.9 actions (38.9), the slowest 67 (81), cohesiveness 0.710 +- 0.024 (the
            same on every seed), none lost, no link touches, sim time 243 s (242 s).
        sweep_stragglers: with no group of ``min_group_particles`` or more left, work on
            the straggler whose straight run to the gate passes over the most particles
            (its own and those of the groups whose centroids lie in its corridor, ahead of
            it), ties to the one farthest from the gate; off: the main group. On by default
            with ``push_small_below`` 10 (below).
        sweep_half_width_m: half the width of that corridor (metres, table frame): the
            crossbar's half length (0.05 m) less a particle radius and some room for the
            MPC's path leaving the straight line.
        push_small_below: in the end phase (``skip_checks_below``), a compact group of
            fewer than this many particles is pushed to the gate and through it wherever it
            is, not herded there segment by segment; 0 = off. 10 by default, with
            ``sweep_stragglers``: on development seeds 0..49 (herd, arms) 50/50, 24.9
            actions against 28.9 with the checks skipped alone (38.9 on the seventh
            session's main), the slowest 42 (67), cohesiveness 0.711 +- 0.024 (one seed
            apart, 45: 0.712 against 0.704, run-to-run), none lost, no link touches, sim
            time 208 s (243 s). On the four slowest seeds 36..39 sweep alone gave 39.0
            actions (50.2), with both 34.2; an end-phase push carries 3.2-4.1 candies
            (2.3-2.9 before).
    """

    near_gate_m: float = 0.15
    cohesion_threshold: float = 0.5
    min_group_particles: int = 3
    few_particles: int = 10
    check_every_herds: int = 0
    default_arm: str | None = None
    max_shaping_herds: int = 6
    clear_residue_first: bool = False
    defer_below: int = 10
    skip_checks_below: float = 0.5
    sweep_stragglers: bool = True
    sweep_half_width_m: float = 0.035
    push_small_below: int = 10

    def __post_init__(self) -> None:
        if not (np.isfinite(self.near_gate_m) and self.near_gate_m > 0):
            raise InvalidInput(f"near_gate_m must be > 0 metres, got {self.near_gate_m}")
        if not (0.0 <= self.cohesion_threshold <= 1.0):
            raise InvalidInput(
                f"cohesion_threshold must be in [0, 1], got {self.cohesion_threshold}"
            )
        for name in (
            "min_group_particles",
            "few_particles",
            "check_every_herds",
            "max_shaping_herds",
            "defer_below",
            "push_small_below",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InvalidInput(f"{name} must be an integer >= 0, got {v!r}")
        f = self.skip_checks_below
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0.0 <= f <= 1.0:
            raise InvalidInput(f"skip_checks_below must be a fraction in [0, 1], got {f!r}")
        w = self.sweep_half_width_m
        if isinstance(w, bool) or not isinstance(w, int | float) or not (np.isfinite(w) and w > 0):
            raise InvalidInput(f"sweep_half_width_m must be > 0 metres, got {w!r}")
        if not isinstance(self.sweep_stragglers, bool):
            raise InvalidInput(
                f"sweep_stragglers must be true or false, got {self.sweep_stragglers!r}"
            )
        if self.min_group_particles < 1:
            raise InvalidInput("min_group_particles must be >= 1")
        if not isinstance(self.clear_residue_first, bool):
            raise InvalidInput(
                f"clear_residue_first must be true or false, got {self.clear_residue_first!r}"
            )
        if self.default_arm is not None and self.default_arm not in ARMS:
            raise InvalidInput(
                f"default_arm must be one of {ARMS} or None, got {self.default_arm!r}"
            )


def _ready(group: GroupNode, settings: RuleSettings) -> bool:
    """Near the gate and compact: a group the rules would push."""
    return (
        group.distance_to_gate_m <= settings.near_gate_m
        and group.cohesiveness >= settings.cohesion_threshold
    )


def target_group(
    groups: tuple[GroupNode, ...], settings: RuleSettings, gate: np.ndarray | None = None
) -> GroupNode | None:
    """The group to work on: among the groups of ``min_group_particles`` or more (only those
    of ``defer_below`` or more while there is one), a residue (a group other than the
    largest that is ready to push; the smallest, then the nearest the gate) when
    ``clear_residue_first``, else the one farthest from the gate (ties: more particles,
    then lower index); when no group is that large, the main group, or with
    ``sweep_stragglers`` and the ``gate`` (2,) given the one whose push sweeps the most
    particles (:func:`sweep_cover`; ties: farther from the gate, then lower index)."""
    if not groups:
        return None
    big = [g for g in groups if g.particle_count >= settings.min_group_particles]
    if not big:
        if not settings.sweep_stragglers or gate is None:
            return groups[0]
        w = settings.sweep_half_width_m
        return min(
            groups,
            key=lambda g: (-sweep_cover(g, groups, gate, w), -g.distance_to_gate_m, g.index),
        )
    large = [g for g in big if g.particle_count >= settings.defer_below]
    if settings.defer_below and large:
        big = large
    if settings.clear_residue_first:
        largest = max(g.particle_count for g in big)
        residues = [g for g in big if g.particle_count < largest and _ready(g, settings)]
        if residues:
            return min(residues, key=lambda g: (g.particle_count, g.distance_to_gate_m, g.index))
    return min(big, key=lambda g: (-g.distance_to_gate_m, -g.particle_count, g.index))


def end_phase(graph: SceneGraph, settings: RuleSettings) -> bool:
    """Whether ``graph`` is in the end phase of ``settings.skip_checks_below``
    (:func:`planner.tasks.endgame.in_end_phase`)."""
    return in_end_phase(graph.particles_on_table, graph.state.seen_initial,
                        settings.skip_checks_below)  # fmt: skip


def _arm_for(group: GroupNode | None, state: TaskState, settings: RuleSettings) -> str:
    """The arm for a motion: the only holder, else the configured arm, else the group's side."""
    candidates = state.holding or ARMS
    if len(candidates) == 1:
        return candidates[0]
    if settings.default_arm is not None:
        return settings.default_arm
    return group.side if group is not None else ARMS[0]


class RulePlanner:
    """The deterministic default :class:`~planner.tasks.base.TaskPlanner`."""

    def __init__(self, settings: RuleSettings | None = None) -> None:
        self.settings = settings or RuleSettings()

    def decide(self, graph: SceneGraph) -> Decision:
        """The next decision for ``graph`` (see the module docstring for the rules)."""
        opts, state = self.settings, graph.state
        groups = graph.groups
        if state.done:
            return Decision(DONE, reason="task complete")
        if state.checked_on_table == 0:
            if state.holding:
                return Decision("release", state.holding[0], reason="check found no particle left")
            return Decision(DONE, reason="no particle left and every tool is back")
        target = target_group(groups, opts, graph.gate)
        if not state.holding:
            if not groups and state.checked_on_table is None:
                return Decision("check", reason="no group visible: count what is left")
            arm = _arm_for(target, state, opts)
            return Decision("grasp", arm, reason=f"no tool held: grasp the {arm} tool")
        # in the end phase a visible group is the result a check would report
        unchecked = state.checked_on_table is None and not (
            target is not None and end_phase(graph, opts)
        )
        if unchecked and state.last_action == "push":
            return Decision("check", reason="check the progress after a push")
        if (
            unchecked
            and opts.check_every_herds
            and state.herds_since_check >= opts.check_every_herds
        ):
            return Decision("check", reason=f"{state.herds_since_check} herds since the last check")
        few = graph.particles_on_table <= opts.few_particles
        if unchecked and few and state.last_action in ("herd", "push"):
            return Decision(
                "check", reason=f"only {graph.particles_on_table} particles left: verify"
            )
        if target is None:
            return Decision("check", reason="no group visible but particles remain: re-observe")
        arm = _arm_for(target, state, opts)
        near = target.distance_to_gate_m <= opts.near_gate_m
        compact = target.cohesiveness >= opts.cohesion_threshold
        which = "main group" if target.index == 0 else f"outlying group {target.index}"
        stalled = near and state.herds_since_check >= opts.max_shaping_herds
        trajectory = graph.rule_trajectory if graph.trajectories_group == target.index else None
        small = target.particle_count < opts.push_small_below and end_phase(graph, opts)
        if small and compact and not near:
            return Decision(
                "push",
                arm,
                group_index=target.index,
                trajectory_index=trajectory,
                reason=f"{which} is small ({target.particle_count} particles) and compact in "
                f"the end phase ({target.distance_to_gate_m:.2f} m, cohesiveness "
                f"{target.cohesiveness:.2f}): one push to the gate",
            )
        if near and (compact or stalled):
            how = "compact" if compact else f"still loose after {state.herds_since_check} herds"
            return Decision(
                "push",
                arm,
                group_index=target.index,
                trajectory_index=trajectory,
                reason=f"{which} is near the gate and {how} "
                f"({target.distance_to_gate_m:.2f} m, cohesiveness {target.cohesiveness:.2f})",
            )
        why = "far from the gate" if not near else "loose"
        return Decision(
            "herd",
            arm,
            group_index=target.index,
            trajectory_index=trajectory,
            reason=f"{which} is {why} ({target.distance_to_gate_m:.2f} m, "
            f"cohesiveness {target.cohesiveness:.2f})",
        )
