"""Building the loop's records from observations and executed actions."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from planner.loop.protocol import LoopAction, LoopObservation
from planner.loop.records import CLUSTER_MIN_PARTICLES, ActionRecord, ObservationRecord
from planner.stroke.value import Stroke
from planner.tasks.base import Decision
from planner.tasks.candidates import CandidateSet
from planner.workspace import Workspace

if TYPE_CHECKING:
    from planner.loop.loop import Perceived


def observation_record(
    obs: LoopObservation, seen: Perceived, workspace: Workspace, keep_image: bool
) -> ObservationRecord:
    """The record of one observation (true counts when the executor knows them, else the
    perceived ones)."""
    scene = seen.scene
    image = obs.image if keep_image else None
    n_seen = int(seen.centres.shape[0])
    on_table = n_seen if obs.on_table is None else int(obs.on_table)
    in_box = 0 if obs.in_box is None else int(obs.in_box)
    if scene is None or not scene.groups:
        nan = float("nan")
        return ObservationRecord(
            obs.time_s, on_table, in_box, n_seen, 0, 0, nan, nan, nan, nan, image=image
        )
    main = scene.main_group
    c = main.cohesion
    return ObservationRecord(
        sim_time_s=obs.time_s,
        on_table=on_table,
        in_box=in_box,
        seen=n_seen,
        clusters=sum(1 for g in scene.groups if g.particle_count >= CLUSTER_MIN_PARTICLES),
        main_count=int(main.particle_count),
        density=float(c.density),
        regularity=float(c.regularity),
        cohesiveness=float(c.cohesiveness),
        centroid_gate_m=float(np.linalg.norm(main.centroid - workspace.gate)),
        contour=np.asarray(main.contour),
        fourier=main.fourier.sample(64),
        particles=seen.centres,
        image=image,
    )


def action_record(
    action: LoopAction,
    decision: Decision,
    before: LoopObservation,
    after: LoopObservation,
    source: str | None = None,
    candidates: CandidateSet | None = None,
) -> ActionRecord:
    """The record of one executed action; for a stroke, who chose its candidate
    (``selected_by``: the decision's ``trajectory_source`` when the stroke follows the
    decision's index among ``candidates``, else ``"strategy"``) and the rule's choice."""
    in_before = int(before.in_box or 0)
    total = before.particles_total
    on_before = before.on_table if total is None else total - in_before
    common = {
        "action": action.name,
        "arm": getattr(action, "arm", None),
        "reason": decision.reason,
        "source": source or decision.source,
        "sim_time_s": after.time_s - before.time_s,
        "on_table_before": int(on_before) if on_before is not None else 0,
        "delivered": int(after.in_box or 0) - in_before,
    }
    if not isinstance(action, Stroke):
        return ActionRecord(**common)  # type: ignore[arg-type]
    chosen = decision.trajectory_index is not None and action.selected == decision.trajectory_index
    from_tree = candidates is not None and len(action.candidates) == len(candidates)
    return ActionRecord(
        selected_by=decision.trajectory_source if chosen and from_tree else "strategy",
        rule_choice=candidates.rule_choice if candidates is not None and from_tree else None,
        **common,  # type: ignore[arg-type]
        path=np.asarray(action.path),
        candidates=action.candidates,
        selected=action.selected,
        mpc_status=action.mpc_status,
        mpc_solve_s=action.mpc_solve_s,
        duration_s=action.duration_s,
        lifted=action.lifted,
        timed_by_mpc=action.timed_by_mpc,
        stroke_poses=np.asarray(action.poses),
        stroke_times=np.asarray(action.times),
        fence=fence.to_dict() if (fence := getattr(action, "fence", None)) is not None else None,
    )
