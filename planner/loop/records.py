"""What the loop records: one value per observation and one per executed action (table
frame, metres, seconds of the executor's clock)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

ActionKind = Literal["grasp", "herd", "push", "check", "release"]
CLUSTER_MIN_PARTICLES = 3  # the spec's clusters: separate groups of 3 or more particles


@dataclass(frozen=True)
class ObservationRecord:
    """What the loop saw at one observation.

    Attributes:
        sim_time_s: simulated time of the observation.
        on_table: true particles on the table; ``in_box``: true particles in the box.
        seen: particles perception found on the table.
        clusters: separate groups of >= 3 particles seen.
        main_count: particles in the main group (0 when none).
        density, regularity, cohesiveness: the main group's cohesion (NaN when none).
        centroid_gate_m: distance of the main group's centroid to the gate (NaN when none).
        contour: the main group's expanded contour (m, 2); ``fourier``: its Fourier
            contour sampled (64, 2); ``particles``: perceived centres (n, 2).
        image: the camera image (H, W, 3) when frames are recorded.
    """

    sim_time_s: float
    on_table: int
    in_box: int
    seen: int
    clusters: int
    main_count: int
    density: float
    regularity: float
    cohesiveness: float
    centroid_gate_m: float
    contour: np.ndarray | None = None
    fourier: np.ndarray | None = None
    particles: np.ndarray | None = None
    image: np.ndarray | None = None


@dataclass(frozen=True)
class ActionRecord:
    """One executed action: what, why, and what it achieved.

    For a herd/push: ``path`` the stroke's planned path (m, 2), its candidates, the MPC's
    status and solve time, ``duration_s`` the stroke's executed duration (s), ``lifted``
    whether it started in the air, ``timed_by_mpc`` whether the MPC's speeds timed it, and
    the stroke's poses (k, 4) ``(x, y, z, yaw)`` and times (k,), table frame;
    ``selected_by`` who chose the candidate followed (``"rules"``, ``"llm"``, ``"vlm"``,
    ``"fallback"``, or ``"strategy"`` when the strategy did not follow the planner's index,
    e.g. a sweep) and ``rule_choice`` the paper's rule's index among the same candidates;
    ``fence`` the idle arm's fence held during the stroke (``planner.fence.Fence.to_dict``),
    or None.
    """

    action: ActionKind
    arm: str | None
    reason: str
    source: str
    sim_time_s: float
    on_table_before: int
    delivered: int
    path: np.ndarray | None = None
    candidates: tuple[np.ndarray, ...] = ()
    selected: int | None = None
    mpc_status: str | None = None
    mpc_solve_s: float | None = None
    duration_s: float | None = None
    lifted: bool | None = None
    timed_by_mpc: bool | None = None
    stroke_poses: np.ndarray | None = None
    stroke_times: np.ndarray | None = None
    selected_by: str | None = None
    rule_choice: int | None = None
    fence: dict[str, Any] | None = None

    @property
    def push_efficiency(self) -> float:
        """Fraction of the particles on the table that this action delivered into the box."""
        return self.delivered / self.on_table_before if self.on_table_before else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready entry of the spec's ``action_trace``."""
        d: dict[str, Any] = {
            "action": self.action,
            "arm": self.arm,
            "reason": self.reason,
            "source": self.source,
            "sim_time_s": round(self.sim_time_s, 4),
            "on_table_before": self.on_table_before,
            "delivered": self.delivered,
        }
        if self.path is not None:
            d["path"] = np.round(self.path, 5).tolist()
            d["selected"] = self.selected
            d["selected_by"] = self.selected_by
            d["rule_choice"] = self.rule_choice
            d["candidate_count"] = len(self.candidates)
            d["mpc_status"] = self.mpc_status
            d["mpc_solve_s"] = self.mpc_solve_s
        if self.stroke_poses is not None and self.stroke_times is not None:
            d["duration_s"] = self.duration_s
            d["lifted"] = self.lifted
            d["timed_by_mpc"] = self.timed_by_mpc
            d["stroke"] = {
                "poses": np.round(self.stroke_poses, 5).tolist(),
                "times": np.round(self.stroke_times, 4).tolist(),
            }
        if self.fence is not None:
            d["fence"] = self.fence  # the idle arm's fence held during the stroke (additive)
        return d
