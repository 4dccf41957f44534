"""Values recorded during one closed-loop episode, and the report row computed from them.

Everything is in the table frame (metres) and sim seconds; the row's field names are the
spec's ``report.json`` fields.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.loop.records import CLUSTER_MIN_PARTICLES, ActionRecord, ObservationRecord

__all__ = [
    "CLUSTER_MIN_PARTICLES",
    "ActionRecord",
    "EpisodeConfig",
    "ObservationRecord",
    "cohesion_summary",
    "report_row",
]

FINAL_MIN_ON_TABLE = 10  # the spec's cohesion.final: last observation with >= 10 on the table


@dataclass(frozen=True)
class EpisodeConfig:
    """One episode's set-up.

    Attributes:
        seed: scenario and physics seed.
        strategy: one of ``planner.strategies.STRATEGY_NAMES``.
        particles: particle count (planner.workspace.PARTICLE_RANGE, 74..1000).
        layout: scenario layout name, or None to draw one from the seed.
        mode: twin tool-motion mode, ``"arms"`` (the default: two UR3s move the tools, as
            on the real cell) or ``"kinematic"`` (tools without arms).
        harmonics: Fourier harmonics N of the contours.
        farthest_points: k of the action tree.
        max_actions: budget of executed actions.
        max_sim_time_s: budget of simulated seconds.
        ground_truth: plan on the true particle positions instead of the camera image.
        planner: task planner backend, ``"rules"`` or ``"llm"``.
        record_frames: keep the camera image of every observation (for the video).
        params: strategy and planner parameters (see the strategy docstrings).
        task_settings: task planner settings (rules, LLM/VLM endpoints, vision check);
            None = the defaults (rule-based, image-processing check, no network).
        camera: camera preset, ``"ideal"`` or ``"realistic"`` (``twin.camera_effects``).
        particle_kind: ``"candy"``, ``"pale"`` or ``"dark"`` (``twin.kinds``).
    """

    seed: int = 0
    strategy: str = "herd"
    particles: int = 140
    layout: str | None = None
    mode: str = "arms"
    harmonics: int = 5
    farthest_points: int = 5
    max_actions: int = 80
    max_sim_time_s: float = 900.0
    ground_truth: bool = False
    planner: str = "rules"
    record_frames: bool = False
    params: Mapping[str, Any] = field(default_factory=dict)
    task_settings: Any = None
    camera: str = "ideal"
    particle_kind: str = "candy"


def _stat(values: Sequence[float], fn: Any) -> float | None:
    vals = [v for v in values if np.isfinite(v)]
    return float(fn(vals)) if vals else None


def cohesion_summary(observations: Sequence[ObservationRecord], total: int) -> dict[str, Any]:
    """The spec's ``cohesion`` object and the per-term means over the herding phase.

    ``mean``/``min`` are over the observations while at least half of the particles are still
    outside the box; ``final`` is the last observation with >= 10 particles on the table.
    """
    coh = [o.cohesiveness for o in observations]
    herding = [o for o in observations if o.in_box * 2 <= total]
    late = [o for o in observations if o.on_table >= FINAL_MIN_ON_TABLE]
    return {
        "initial": _stat(coh[:1], np.mean),
        "final": _stat([late[-1].cohesiveness] if late else [], np.mean),
        "mean": _stat([o.cohesiveness for o in herding], np.mean),
        "min": _stat([o.cohesiveness for o in herding], np.min),
        "peak": _stat(coh, np.max),
        "density_mean": _stat([o.density for o in herding], np.mean),
        "regularity_mean": _stat([o.regularity for o in herding], np.mean),
        "herding_observations": len(herding),
    }


def report_row(
    config: EpisodeConfig,
    observations: Sequence[ObservationRecord],
    actions: Sequence[ActionRecord],
    *,
    particles_total: int,
    particles_in_box: int,
    sim_time_s: float,
    wall_time_s: float,
    layout: str,
    stop_reason: str,
) -> dict[str, Any]:
    """The spec's report.json / eval row for one episode."""

    def r(v: float) -> float | None:
        return round(float(v), 5) if np.isfinite(v) else None

    return {
        "seed": config.seed,
        "strategy": config.strategy,
        "particles_total": particles_total,
        "particles_in_box": particles_in_box,
        "success": particles_in_box == particles_total,
        "actions": len(actions),
        "sim_time_s": round(sim_time_s, 3),
        "wall_time_s": round(wall_time_s, 3),
        "cohesion": cohesion_summary(observations, particles_total),
        "clusters_max": max((o.clusters for o in observations), default=0),
        "cohesion_trace": [r(o.cohesiveness) for o in observations],
        "density_trace": [r(o.density) for o in observations],
        "regularity_trace": [r(o.regularity) for o in observations],
        "on_table_trace": [o.on_table for o in observations],
        "in_box_trace": [o.in_box for o in observations],
        "action_trace": [a.to_dict() for a in actions],
        "layout": layout,
        "mode": config.mode,
        "planner": config.planner,
        "harmonics": config.harmonics,
        "farthest_points": config.farthest_points,
        "ground_truth": config.ground_truth,
        "camera": config.camera,
        "particle_kind": config.particle_kind,
        "stop_reason": stop_reason,
    }
