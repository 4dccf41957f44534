"""Both tools at once: the idle arm's tool as a static fence at an open table edge.

Candies leave the table over its three open edges (the gate side has walls and the opening
into the box). When a herding stroke slides within ``FenceSettings.near_edge_m`` of an open
edge, the idle arm first lowers its tool on the empty table between the stroke and that
edge, its crossbar parallel to the edge (``plan_fence``), holds it there while the other arm
strokes, and lifts it after (``FencedStroke``: the herding stroke with its fence). Pure
geometry (table frame, metres, radians); the arms' reach and link clearance are checked by
the executor with ``planner.feasibility`` (``links_clear``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput
from planner.feasibility import clearance_many
from planner.reach import ArmModel
from planner.stroke.value import Stroke, StrokeSettings
from planner.workspace import Workspace

BAR_HALF_THICKNESS_M = 0.006
"""Half the crossbar's thickness along the heading (``urdf/t_tool``: 12 mm)."""
FENCE_SLIDE_M = 0.001
"""The fence's lowering slides this far along its own crossbar (a stroke needs a path)."""
ON_TABLE_TOL_M = 0.005
"""A stroke's pose this close above the working height counts as on the table (sliding)."""


@dataclass(frozen=True)
class FenceSettings:
    """Where a fence goes (metres).

    Attributes:
        near_edge_m: a stroke whose tooltip or crossbar ends slide within this distance of
            an open edge gets a fence at that edge.
        insets_m: distances of the fence's crossbar centre line from the edge, tried in turn.
        shifts_m: offsets along the edge from the stroke's nearest point, tried in turn
            (each with every inset).
        candy_clear_m: least gap between the fence crossbar and a candy (surface to surface).
        tool_clear_m: least gap (in plan view) between the fence crossbar's face and the
            herding tool's crossbar at any pose of its stroke (room for a candy to be
            pinned, not crushed, between them).
        end_margin_m: the fence crossbar's ends stay this far inside the table's corners.
    """

    near_edge_m: float = 0.08
    insets_m: tuple[float, ...] = (0.012, 0.02)
    shifts_m: tuple[float, ...] = (0.0, 0.03, -0.03, 0.06, -0.06, 0.09, -0.09, 0.12, -0.12)
    candy_clear_m: float = 0.005
    tool_clear_m: float = 0.015
    end_margin_m: float = 0.01

    def __post_init__(self) -> None:
        for name in ("near_edge_m", "candy_clear_m", "tool_clear_m", "end_margin_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InvalidInput(f"{name} must be a finite length >= 0, got {v!r}")
        if not self.insets_m or not all(np.isfinite(v) and v > 0 for v in self.insets_m):
            raise InvalidInput(f"insets_m must be positive lengths, got {self.insets_m!r}")
        if not self.shifts_m or not all(np.isfinite(v) for v in self.shifts_m):
            raise InvalidInput(f"shifts_m must be finite lengths, got {self.shifts_m!r}")


@dataclass(frozen=True)
class Edge:
    """An open table edge: the line ``point + s * along``, ``s`` in ``span``, with the unit
    ``inward`` normal (table frame)."""

    name: str
    point: tuple[float, float]
    along: tuple[float, float]
    inward: tuple[float, float]
    span: tuple[float, float]

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Signed distances (n,) of points (n, 2) from the edge, positive on the table."""
        return (np.asarray(xy, dtype=float) - self.point) @ np.asarray(self.inward)

    def coordinate(self, xy: np.ndarray) -> np.ndarray:
        """Positions (n,) of points (n, 2) along the edge."""
        return (np.asarray(xy, dtype=float) - self.point) @ np.asarray(self.along)


def open_edges(ws: Workspace) -> tuple[Edge, ...]:
    """The table's edges without a wall: the back (x = xmin) and the two sides (y = ymin,
    y = ymax); the gate side (x = xmax) has the walls and the opening."""
    (x0, x1), (y0, y1) = ws.table_x, ws.table_y
    return (
        Edge("x_min", (x0, 0.0), (0.0, 1.0), (1.0, 0.0), (y0, y1)),
        Edge("y_min", (0.0, y0), (1.0, 0.0), (0.0, 1.0), (x0, x1)),
        Edge("y_max", (0.0, y1), (1.0, 0.0), (0.0, -1.0), (x0, x1)),
    )


@dataclass(frozen=True)
class Fence:
    """The idle arm's tool lowered as a fence.

    Attributes:
        arm: the fencing arm.
        edge: the open edge it guards (``Edge.name``).
        pose: (4,) tooltip ``(x, y, z, yaw)`` on the table; the crossbar lies along the edge.
        stroke: the fence arm's lowering (approach above the pose, lower, hold; ends down).
    """

    arm: str
    edge: str
    pose: np.ndarray
    stroke: Stroke

    def to_dict(self) -> dict[str, object]:
        """The fence as the stroke trace records it."""
        return {"arm": self.arm, "edge": self.edge, "pose": [round(float(v), 5) for v in self.pose]}


@dataclass(frozen=True)
class FencedStroke(Stroke):
    """A herding stroke with the idle arm's fence (None: executed as a plain stroke).

    An executor lowers ``fence.stroke`` first (the fence holds still, down), executes the
    stroke itself, then lifts and parks the fence arm."""

    fence: Fence | None = None


def bar_ends(pose: np.ndarray, half_length_m: float) -> np.ndarray:
    """The crossbar's two ends (2, 2) for a tooltip pose ``(x, y, ..., yaw)``: the bar lies
    perpendicular to the heading."""
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[-1])
    d = np.array([-np.sin(yaw), np.cos(yaw)]) * half_length_m
    return np.array([[x, y] - d, [x, y] + d])


def point_segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (n,) of points (n, 2) from the segment a-b."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    ab = b - a
    t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)


def segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    """Distance between the plane segments a-b and c-d (0 when they cross)."""

    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
        return float((p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]))

    if cross(a, b, c) * cross(a, b, d) < 0 and cross(c, d, a) * cross(c, d, b) < 0:
        return 0.0
    return float(
        min(
            point_segment_distance(np.array([a, b]), c, d).min(),
            point_segment_distance(np.array([c, d]), a, b).min(),
        )
    )


def fence_stroke(arm: str, pose: np.ndarray, settings: StrokeSettings) -> Stroke:
    """The fence arm's stroke: above ``pose`` at hover height, lowered to the working
    height ``FENCE_SLIDE_M / 2`` to one side of it along the crossbar, then slid the
    ``FENCE_SLIDE_M`` along its own length to the other side (a path has nonzero length;
    sideways the bar pushes nothing); it ends down ``FENCE_SLIDE_M / 2`` from ``pose``."""
    yaw = float(pose[3])
    d = np.array([-np.sin(yaw), np.cos(yaw)]) * FENCE_SLIDE_M / 2
    a, b = np.asarray(pose[:2], dtype=float) - d, np.asarray(pose[:2], dtype=float) + d
    lower_s = (settings.hover_z_m - settings.work_z_m) / settings.lower_speed_mps
    poses = np.array(
        [[a[0], a[1], settings.hover_z_m, yaw], [a[0], a[1], settings.work_z_m, yaw],
         [b[0], b[1], settings.work_z_m, yaw]]
    )  # fmt: skip
    return Stroke(
        arm=arm,
        kind="herd",
        poses=poses,
        times=np.array([0.0, lower_s, lower_s + 0.1]),
        parts=("approach", "lower", "stroke"),
        path=poses[1:, :2],
        headings=poses[1:, 3],
        lifted=True,
        ends_down=True,
    )


def is_fence(stroke: Stroke) -> bool:
    """Whether a stroke is a fence's lowering: it ends down having moved at most
    ``FENCE_SLIDE_M`` (plus rounding) over the table (a herding slide is centimetres)."""
    xy = np.asarray(stroke.poses)[:, :2]
    return bool(stroke.ends_down and np.linalg.norm(np.ptp(xy, axis=0)) <= FENCE_SLIDE_M + 1e-6)


def plan_fence(
    stroke: Stroke,
    centres: np.ndarray,
    ws: Workspace,
    arm: str,
    stroke_settings: StrokeSettings,
    settings: FenceSettings | None = None,
) -> Fence | None:
    """The first of ``fence_candidates`` (the fence for a herding stroke), or None when it
    slides nowhere near an open edge or no fence position is clear."""
    return next(iter(fence_candidates(stroke, centres, ws, arm, stroke_settings, settings)), None)


def fence_candidates(
    stroke: Stroke,
    centres: np.ndarray,
    ws: Workspace,
    arm: str,
    stroke_settings: StrokeSettings,
    settings: FenceSettings | None = None,
) -> Iterator[Fence]:
    """The fence positions for a herding stroke, best first (none when it slides nowhere
    near an open edge or no position is clear).

    The edge is the open edge nearest to the stroke's slide (its poses on the table: tooltip
    and crossbar ends),
    when within ``near_edge_m``. The fence's crossbar lies along that edge, ``inset`` inside
    it, centred at the slide's nearest point's position along the edge plus ``shift``
    (clamped so the bar stays on the edge; the bar must overlap the slide's extent along
    the edge), for each ``shift`` then each ``inset`` in turn;
    the first position whose bar keeps ``candy_clear_m`` from every candy (it is lowered on
    empty table) and ``tool_clear_m`` from the herding crossbar at every pose of the stroke
    is given, in that order (an executor may refuse the first, e.g. for the arms' links).

    Args:
        stroke: the herding stroke (its arm is the herding arm).
        centres: (n, 2) candy centres on the table, table frame.
        ws: the cell geometry.
        arm: the fencing (idle) arm.
        stroke_settings: heights and lowering speed of the fence's stroke.
        settings: where a fence may go.
    """
    s = settings or FenceSettings()
    if arm == stroke.arm:
        raise InvalidInput(f"the fence needs the idle arm, not the herding {arm} arm")
    poses = np.asarray(stroke.poses)
    slide = poses[poses[:, 2] <= stroke_settings.work_z_m + ON_TABLE_TOL_M]  # on the table
    if len(slide) == 0:
        return
    half = ws.tool_length_m / 2
    pts = np.vstack([slide[:, :2], *(bar_ends(p, half) for p in slide)])
    edges = open_edges(ws)
    dists = [float(e.distance(pts).min()) for e in edges]
    k = int(np.argmin(dists))
    if dists[k] > s.near_edge_m:
        return
    edge = edges[k]
    nearest = pts[int(np.argmin(edge.distance(pts)))]
    base = float(edge.coordinate(nearest[None])[0])
    lo, hi = edge.span[0] + half + s.end_margin_m, edge.span[1] - half - s.end_margin_m
    if edge.name != "x_min":  # the side edges end at the gate walls
        hi = min(hi, ws.gate_x - ws.wall_thickness_m - half - s.end_margin_m)
    inward, along = np.asarray(edge.inward), np.asarray(edge.along)
    yaw = float(np.arctan2(-inward[1], -inward[0]))  # heading out over the edge
    herd_bars = [bar_ends(p, half) for p in stroke.poses]
    cs = np.asarray(centres, dtype=float).reshape(-1, 2)
    candy_gap = ws.particle_radius_m + BAR_HALF_THICKNESS_M + s.candy_clear_m
    span = edge.coordinate(pts)
    tip_d = float(edge.distance(slide[:, :2]).min())
    for shift in s.shifts_m:
        c_along = float(np.clip(base + shift, lo, hi))
        if not span.min() - half <= c_along <= span.max() + half:
            continue  # the bar must stand beside the slide, not beyond its ends
        for inset in s.insets_m:
            if inset >= tip_d:
                continue  # the fence must stand between the stroke and the edge
            xy = np.asarray(edge.point) + c_along * along + inset * inward
            pose = np.array([xy[0], xy[1], stroke_settings.work_z_m, yaw])
            a, b = bar_ends(pose, half + FENCE_SLIDE_M / 2)  # the bar and its 1 mm slide
            if len(cs) and point_segment_distance(cs, a, b).min() < candy_gap:
                continue
            tool_gap = min(segment_distance(a, b, *hb) for hb in herd_bars)
            if tool_gap < s.tool_clear_m + 2 * BAR_HALF_THICKNESS_M:
                continue
            yield Fence(arm, edge.name, pose, fence_stroke(arm, pose, stroke_settings))


def links_clear(
    herd: ArmModel, herd_q: np.ndarray, fence: ArmModel, fence_q: np.ndarray, min_m: float
) -> tuple[bool, float]:
    """Whether the herding arm's links along its joint trajectory ``herd_q`` (k, 6) keep
    ``min_m`` from the fence arm's links at its fence joints ``fence_q`` (6,), and the
    smallest surface distance (m)."""
    q = np.asarray(herd_q, dtype=float).reshape(-1, 6)
    rows = q[:: max(1, len(q) // 48)]
    d, _ = clearance_many(herd, np.vstack([rows, q[-1:]]), (), fence.capsules(fence_q))
    gap = float(np.min(d))
    return gap >= min_m, gap
