"""Can an arm execute a timed tool trajectory, and how well? (pure numpy)

For a table-frame tool-pose trajectory ``poses`` (n, 4) ``(x, y, z, yaw)`` with times
``times_s`` (n,), one arm's check:
- reach and joint limits: a joint solution for every pose, continued from the arm's current
  joints (``ik_nearest`` every ``stride`` poses, joints interpolated in between);
- joint speeds within the UR3 limits (``planner.kinematics.VELOCITY_LIMIT_RADPS``);
- singularity margins (``planner.reach.Margins``) and Yoshikawa manipulability;
- link clearance: the link capsules (``ArmModel.capsules``, sampled every ~2 cm along each
  link) against the obstacles' boxes (table top, gate walls, box, racks) and the other arm's
  capsules at its current joints. The tool itself is not checked (it is meant to touch the
  table and work beside the walls).

The score in [0, 1] says how well the arm executes the trajectory: 0 when infeasible, else
the smallest of the normalised margins (shoulder / 0.10 m, |sin q3| / 0.5, |sin q5| / 0.5,
clearance / 0.05 m, each capped at 1) times ``1 - 0.5 * peak joint-speed fraction``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from planner.cell_layout import CellLayout
from planner.errors import InvalidInput
from planner.kinematics import JOINT_LIMIT_RAD, VELOCITY_LIMIT_RADPS, nearest_chain
from planner.reach import ArmModel, Margins
from planner.workspace import Workspace

SCORE_REF = {"shoulder_m": 0.10, "elbow": 0.5, "wrist": 0.5, "clearance_m": 0.05}
"""Margins at which an arm counts as executing a stroke perfectly (score factor 1)."""
MIN_CLEARANCE_M = 0.01
"""Smallest allowed distance between a link's surface and an obstacle or the other arm."""
SAMPLE_M = 0.02


@dataclass(frozen=True)
class Box:
    """An axis-aligned obstacle box, table frame, metres: ``lo`` (3,) and ``hi`` (3,)."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


@dataclass(frozen=True)
class StrokeCheck:
    """One arm's verdict on a trajectory.

    Attributes:
        arm: the arm checked.
        feasible: every check passed.
        reason: why not (None when feasible), phrased for a log line.
        q: (n, 6) joint trajectory, or None when some pose has no solution.
        peak_speed_fraction: largest joint speed over its UR3 limit (>1: too fast).
        margins: the worst singularity margins over the trajectory.
        min_manipulability: smallest Yoshikawa measure at the checked poses.
        min_clearance_m: smallest link-to-obstacle/other-arm surface distance.
        score: how well the arm executes it, 0..1 (module docstring).
    """

    arm: str
    feasible: bool
    reason: str | None
    q: np.ndarray | None
    peak_speed_fraction: float = float("inf")
    margins: Margins | None = None
    min_manipulability: float = 0.0
    min_clearance_m: float = -float("inf")
    score: float = 0.0


def _link_points(model: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample points (k, 3) along the link capsules and their radii (k,)."""
    segs, radii = model.capsules(q)
    pts, rad = [], []
    for (a, b), r in zip(segs, radii, strict=True):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / SAMPLE_M)) + 1)
        t = np.linspace(0, 1, n)[:, None]
        pts.append(a + t * (b - a))
        rad.append(np.full(n, r))
    return np.vstack(pts), np.concatenate(rad)


def _box_distance(pts: np.ndarray, box: Box) -> np.ndarray:
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    d = np.maximum(np.maximum(lo - pts, 0), np.maximum(pts - hi, 0))
    outside = np.linalg.norm(d, axis=1)
    inside = np.min(np.minimum(pts - lo, hi - pts), axis=1)
    return np.where(np.all((pts >= lo) & (pts <= hi), axis=1), -inside, outside)


def _segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
    return np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)


def clearance(
    model: ArmModel,
    q: np.ndarray,
    boxes: tuple[Box, ...],
    other: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[float, str]:
    """Smallest surface distance (m) of ``model``'s links at q to ``boxes`` and to the
    ``other`` arm's capsules (segments (k, 2, 3), radii (k,)), and what it is to."""
    pts, rad = _link_points(model, q)
    best, what = float("inf"), ""
    for box in boxes:
        d = float(np.min(_box_distance(pts, box) - rad))
        if d < best:
            best, what = d, box.name
    if other is not None:
        for (a, b), r in zip(*other, strict=True):
            d = float(np.min(_segment_distance(pts, a, b) - rad - r))
            if d < best:
                best, what = d, "the other arm"
    return best, what


def clearance_many(
    model: ArmModel,
    qs: np.ndarray,
    boxes: tuple[Box, ...],
    other: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, list[str]]:
    """:func:`clearance` of many joint solutions (k, 6) at once: distances (k,) and what each
    is to (the same values and names, first minimum first, in the same order). The boxes are
    measured all at once, coordinate by coordinate (the norm as ``sqrt((x² + y²) + z²)``,
    the order ``np.linalg.norm`` sums in; bit-identical to one box at a time, 0.7x the CPU
    of that at 30 solutions and 6 boxes)."""
    qs = np.asarray(qs, dtype=float).reshape(-1, 6)
    f = model.frames_many(qs)  # (k, 7, 3)
    seg_a, seg_b = f[:, :-1], f[:, 1:]
    lengths = np.linalg.norm(seg_b[0] - seg_a[0], axis=1)  # rigid links: the same for every q
    pts, rad = [], []
    for j, r in enumerate(np.asarray(model.capsules(qs[0])[1]) if len(qs) else ()):
        n = max(2, int(np.ceil(lengths[j] / SAMPLE_M)) + 1)
        t = np.linspace(0, 1, n)[None, :, None]
        pts.append(seg_a[:, j, None] + t * (seg_b[:, j] - seg_a[:, j])[:, None])
        rad.append(np.full(n, r))
    if not pts:
        return np.zeros(0), []
    P, R = np.concatenate(pts, axis=1), np.concatenate(rad)  # (k, p, 3), (p,)
    cols, names = [], []
    if boxes:  # every box at once, per coordinate: the same operations as _box_distance
        xyz = [P[..., i, None] for i in range(3)]  # (k, p, 1) each
        lo = np.array([b.lo for b in boxes], dtype=float).T  # (3, boxes)
        hi = np.array([b.hi for b in boxes], dtype=float).T
        d = [
            np.maximum(np.maximum(lo[i] - c, 0), np.maximum(c - hi[i], 0))
            for i, c in enumerate(xyz)
        ]
        outside = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        m = [np.minimum(c - lo[i], hi[i] - c) for i, c in enumerate(xyz)]
        inside = np.minimum(np.minimum(m[0], m[1]), m[2])
        dist = np.where((m[0] >= 0) & (m[1] >= 0) & (m[2] >= 0), -inside, outside)
        cols.append(np.min(dist - R[None, :, None], axis=1))  # (k, boxes)
        names += [b.name for b in boxes]
    if other is not None:
        for (a, b), r in zip(*other, strict=True):
            ab = b - a
            t = np.clip(((P - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
            dist = np.linalg.norm(P - (a + t[..., None] * ab), axis=2)
            cols.append(np.min(dist - R - r, axis=1)[:, None])
            names.append("the other arm")
    if not cols:
        return np.full(len(qs), np.inf), [""] * len(qs)
    M = np.hstack(cols)
    j = np.argmin(M, axis=1)
    return M[np.arange(len(qs)), j], [names[i] for i in j]


PathSolutions = dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]
"""A memo of one path's IK per stride: stride -> (pose indices, solutions, validity) (the
IK of the poses does not depend on the start joints: ``ArmModel.solutions_many``)."""


def joint_trajectory(
    model: ArmModel,
    poses: np.ndarray,
    q0: np.ndarray,
    stride: int = 4,
    solved: PathSolutions | None = None,
) -> tuple[np.ndarray | None, int]:
    """Joints (n, 6) through ``poses`` continued from q0 (IK every ``stride`` poses, joints
    interpolated between), or (None, index of the first pose without a solution). ``solved``
    memoises the poses' IK for further calls on the same ``model`` and ``poses``."""
    if solved is not None and stride in solved:
        idx, sols, valid = solved[stride]
    else:
        idx = np.unique(np.r_[np.arange(0, len(poses), stride), len(poses) - 1])
        sols, valid = model.solutions_many(poses[idx])
        if solved is not None:
            solved[stride] = (idx, sols, valid)
    arr, bad = nearest_chain(sols, valid, np.asarray(q0, dtype=float), JOINT_LIMIT_RAD)
    if arr is None:
        return None, int(idx[bad])
    out = np.empty((len(poses), 6))
    for j in range(6):
        out[:, j] = np.interp(np.arange(len(poses)), idx, arr[:, j])
    return out, -1


def check_stroke(
    model: ArmModel,
    poses: np.ndarray,
    times_s: np.ndarray,
    q0: np.ndarray,
    boxes: tuple[Box, ...] = (),
    other: tuple[np.ndarray, np.ndarray] | None = None,
    stride: int = 4,
    solved: PathSolutions | None = None,
    detail: bool = True,
) -> StrokeCheck:
    """``model``'s verdict on the timed trajectory (module docstring). ``solved``: a memo
    of the poses' IK shared by checks of the same ``model`` and ``poses`` from several start
    joints (``joint_trajectory``; the verdicts are the same without it). Without ``detail``
    only the verdict and the score are computed (``feasible``, ``reason``, ``q``, ``score``,
    ``peak_speed_fraction`` and ``margins`` as with it): ``min_manipulability`` is NaN, and
    so is ``min_clearance_m`` when the speeds or the margins already refuse the stroke (e.g.
    to rank IK branches by score).

    Raises:
        InvalidInput: shapes disagree, values are not finite, or times do not increase.
    """
    poses = np.asarray(poses, dtype=float)
    times_s = np.asarray(times_s, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 4 or len(poses) == 0:
        raise InvalidInput(f"poses must have shape (n, 4), got {poses.shape}")
    if times_s.shape != (len(poses),):
        raise InvalidInput(f"times_s must have shape ({len(poses)},), got {times_s.shape}")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(times_s))):
        raise InvalidInput("poses and times_s must be finite")
    if len(times_s) > 1 and np.any(np.diff(times_s) <= 0):
        raise InvalidInput("times_s must increase strictly")
    arm = model.arm
    q, bad = joint_trajectory(model, poses, q0, stride, solved)
    if q is None:
        p = poses[bad]
        return StrokeCheck(
            arm,
            False,
            f"the {arm} arm cannot reach tool pose x={p[0]:.3f}, y={p[1]:.3f}, z={p[2]:.3f} m "
            f"(tool down, continuing from its current joints)",
            None,
        )
    if len(q) > 1:
        v = np.max(np.abs(np.diff(q, axis=0)) / np.diff(times_s)[:, None], axis=0)
    else:
        v = np.zeros(6)
    frac = v / VELOCITY_LIMIT_RADPS
    peak = float(np.max(frac))
    checked = np.unique(np.r_[np.arange(0, len(q), stride), len(q) - 1])
    ms = model.margins_many(q[checked]).min(axis=0)
    worst = Margins(float(ms[0]), float(ms[1]), float(ms[2]))
    manip = clear = float("nan")
    if detail:
        manip = float(np.min(model.manipulability_many(q[checked[:: max(1, len(checked) // 16)]])))
    what = ""
    if detail or (peak <= 1.0001 and worst.ok()):
        samples = q[checked[:: max(1, len(checked) // 24)]]
        dists, whats = clearance_many(model, samples, boxes, other)
        first = int(np.argmin(dists))
        clear, what = float(dists[first]), whats[first]
    reason = None
    if peak > 1.0001:
        j = int(np.argmax(frac))
        reason = (
            f"the {arm} arm would need joint {j + 1} at {v[j]:.2f} rad/s (limit "
            f"{VELOCITY_LIMIT_RADPS[j]:.2f}); the path turns too sharply near a singularity"
        )
    elif not worst.ok():
        reason = (
            f"the {arm} arm passes too near a singularity (shoulder {worst.shoulder_m:.3f} m, "
            f"|sin q3| {worst.elbow:.2f}, |sin q5| {worst.wrist:.2f})"
        )
    elif clear < MIN_CLEARANCE_M:
        reason = f"the {arm} arm's links come within {clear:.3f} m of {what}"
    if reason is not None:
        return StrokeCheck(arm, False, reason, q, peak, worst, manip, clear, 0.0)
    score = min(
        1.0,
        worst.shoulder_m / SCORE_REF["shoulder_m"],
        worst.elbow / SCORE_REF["elbow"],
        worst.wrist / SCORE_REF["wrist"],
        clear / SCORE_REF["clearance_m"],
    ) * (1 - 0.5 * min(peak, 1.0))
    return StrokeCheck(arm, True, None, q, peak, worst, manip, clear, float(score))


def best_arm(checks: Mapping[str, StrokeCheck], prefer: str | None = None) -> str | None:
    """The arm with the highest score among the feasible ``checks``, or None; ``prefer``
    wins ties within 0.05 (e.g. the arm that already holds its tool)."""
    ok = {arm: c for arm, c in checks.items() if c.feasible}
    if not ok:
        return None
    top = max(c.score for c in ok.values())
    if prefer in ok and ok[prefer].score >= top - 0.05:
        return prefer
    return max(ok, key=lambda arm: ok[arm].score)


def cell_boxes(ws: Workspace, layout: CellLayout) -> tuple[Box, ...]:
    """The cell's fixed obstacles as boxes: table top, the gate walls, the box, the racks
    (pedestals 0.06 m x 0.14 m, top at z = 0, as urdf/rack)."""
    t = ws.wall_thickness_m / 2
    half = ws.gate_opening_m / 2
    x = ws.gate_x
    boxes = [
        Box(
            "the table", (ws.table_x[0], ws.table_y[0], -0.05), (ws.table_x[1], ws.table_y[1], 0.0)
        ),
        Box("a gate wall", (x - t, half, 0.0), (x + t, ws.table_y[1], ws.wall_height_m)),
        Box("a gate wall", (x - t, ws.table_y[0], 0.0), (x + t, -half, ws.wall_height_m)),
        Box(
            "the box", (ws.box_x[0], ws.box_y[0], -ws.box_depth_m), (ws.box_x[1], ws.box_y[1], 0.0)
        ),
    ]
    for m in layout.mounts:
        rx, ry = m.rack_xy
        boxes.append(
            Box(f"the {m.arm} rack", (rx - 0.03, ry - 0.07, -0.10), (rx + 0.03, ry + 0.07, 0.0))
        )
    return tuple(boxes)
