"""The paper's iterative action tree (Alg. 1): farthest points, centroid levels, Dijkstra.

All coordinates are metres in the table frame. Choices the paper leaves open, fixed here:

* **Cohesion threshold**: ``TreeSettings.cohesion_threshold = 0.5`` (cohesiveness is a fraction
  in [0, 1], spec). The paper reports 0.68 for its herded groups and 0.34-0.47 for the scattered
  shapes of its Table I, so 0.5 splits "scattered" (select by distance from the group centroid,
  to restore compactness) from "compact" (select by distance from the gate, to make progress).
* **Farthest points with spacing**: the most outlying particle (largest score, ties to the lower
  index) anchors a chain that grows one particle at a time at either end: a particle may extend
  an end only if it lies within ``max_spacing_m`` of that end (strictly) and further round the
  group in that direction (angle about the group centroid); of all such extensions the one with
  the largest score wins (ties: the right/CCW end, then lower index). The chain stops at k points
  or when no particle can extend it, so a tiny or spread-out group gives fewer points.
  ``max_spacing_m`` defaults to the tool's crossbar length (0.10 m), the paper's "distance
  between the points is less than the length of the tool segment". Particles closer than 1e-9 m
  to a chosen point are skipped (coincident detections).
* **Order**: the chosen points are ordered by angle about the group centroid, counter-clockwise,
  which is their order along a star-shaped contour.
* **Levels**: level 0 holds the centroids of (P_j, P_j+1, gate) for consecutive points
  (no wrap-around: the chain is open), so k points give k-1 centroids; each next level holds the
  centroids of (C_j, C_j+1, gate) and has one fewer; building stops at the first level with at
  most two centroids. Hence k >= 3 points give k-2 levels (sizes k-1, ..., 2); k = 2 gives one
  level of one centroid; k = 1 gives no level (the candidate is the straight segment to the
  gate).
* **Edges**: a directed graph (``networkx.DiGraph``) whose edges point towards the gate: each
  farthest point to the (one or two) level-0 centroids of its triangles, each centroid to the
  next-level centroids it helped produce, and every centroid of the last level to the gate
  (the root). Weights are Euclidean lengths. Edges only go gate-wards, so every path visits
  exactly one node per level.
* **Search and ties**: Dijkstra from each farthest point to the gate (one reverse single-source
  run from the gate over the networkx graph's own adjacency gives them all, with a tie rule we
  control): ties between equal-length paths go to the node added to the graph first (lower
  level, then lower index; heap ties break on insertion order, relaxation uses a strict
  ``<``). The tests check every path length against ``networkx.dijkstra_path_length``;
  ``benchmarks/bench_action_tree.py`` measured networkx's per-point ``dijkstra_path`` 1.2x
  slower on k = 5, so the speed gain is small and the tie rule is the main reason.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import cv2
import networkx as nx
import numpy as np

from planner.errors import GateInsideGroup, InvalidInput, NoParticlesFound
from planner.geometry import as_points

GATE = "gate"
COINCIDENT_M = 1e-9


@dataclass(frozen=True)
class TreeSettings:
    """Settings of the farthest-point selection.

    Attributes:
        k: number of farthest points (the paper uses 5).
        cohesion_threshold: below it select by distance from the group centroid, else from the
            gate (cohesiveness fraction in [0, 1]).
        max_spacing_m: consecutive points are strictly closer than this; None means the
            tool's crossbar length given to the selection (0.10 m by default).
    """

    k: int = 5
    cohesion_threshold: float = 0.5
    max_spacing_m: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.k, int) or isinstance(self.k, bool) or not 1 <= self.k <= 64:
            raise InvalidInput(f"k must be an int 1..64, got {self.k!r}")
        if not (math.isfinite(self.cohesion_threshold) and 0 <= self.cohesion_threshold <= 1):
            raise InvalidInput(
                f"cohesion_threshold must be in [0, 1], got {self.cohesion_threshold!r}"
            )
        if self.max_spacing_m is not None and not (
            math.isfinite(self.max_spacing_m) and self.max_spacing_m > 0
        ):
            raise InvalidInput(f"max_spacing_m must be > 0 m or None, got {self.max_spacing_m!r}")


@dataclass(frozen=True, eq=False)
class ActionTree:
    """Alg. 1's structure for one group.

    Attributes:
        gate: (2,) the root.
        farthest_points: (k, 2) P, ordered CCW about the group centroid.
        levels: tuple of (n_i, 2) centroid arrays, level 0 first (n_0 = k - 1).
        graph: directed graph towards the gate; nodes ``("P", j)``, ``("C", i, j)`` and
            ``"gate"``, each with attribute ``xy`` (2,); edges weighted by length (``weight``).
    """

    gate: np.ndarray
    farthest_points: np.ndarray
    levels: tuple[np.ndarray, ...]
    graph: nx.DiGraph


def check_point(value: object, name: str) -> np.ndarray:
    """A finite (2,) point or InvalidInput."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name} must be [x, y]: {exc}") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be 2 finite numbers [x, y], got {value!r}")
    return arr


def _inside(point: np.ndarray, polygon: np.ndarray) -> bool:
    """Whether ``point`` lies inside or on the boundary of ``polygon`` (h >= 3, any orientation).

    Computed in the polygon's own frame shifted to the point, so float32 (OpenCV) keeps
    sub-micrometre precision at table scale.
    """
    rel = (polygon - point).astype(np.float32).reshape(-1, 1, 2)
    return bool(cv2.pointPolygonTest(rel, (0.0, 0.0), False) >= 0)


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (h, 2) of the points, h < 3 when they are fewer or collinear."""
    if np.unique(points, axis=0).shape[0] < 3:
        return points[:0]
    centre = points.mean(axis=0)
    idx = cv2.convexHull((points - centre).astype(np.float32), returnPoints=False)
    return points[idx.reshape(-1)]


def farthest_points(
    particles: object,
    centroid: object,
    cohesiveness: float,
    gate: object,
    settings: TreeSettings | None = None,
    tool_length_m: float = 0.10,
    contour: object = None,
) -> np.ndarray:
    """Choose up to k farthest particles of one group (plain-array form).

    Args:
        particles: (n, 2) particle centres, metres, table frame (n >= 1).
        centroid: (2,) group centroid.
        cohesiveness: group cohesiveness in [0, 1].
        gate: (2,) gate point.
        settings: k, threshold, spacing (defaults: 5, 0.5, the tool length).
        tool_length_m: crossbar length, the spacing bound when ``max_spacing_m`` is None.
        contour: optional (m, 2) group contour; the gate must lie outside it (else outside the
            particles' convex hull).

    Returns:
        (k', 2) points, 1 <= k' <= k, CCW about the centroid, consecutive ones closer than the
        spacing bound (see the module docstring for the rule).

    Raises:
        InvalidInput: NaN/inf, bad shapes, cohesiveness outside [0, 1], a non-positive tool
            length, or the gate inside the group.
        NoParticlesFound: an empty particle array.
    """
    s = settings if settings is not None else TreeSettings()
    if particles is None or np.size(particles) == 0:  # type: ignore[arg-type]
        raise NoParticlesFound("the group holds no particles")
    pts = as_points(particles, "particles", min_points=1)
    c = check_point(centroid, "centroid")
    g = check_point(gate, "gate")
    if not (math.isfinite(cohesiveness) and 0 <= cohesiveness <= 1):
        raise InvalidInput(f"cohesiveness must be in [0, 1], got {cohesiveness!r}")
    if not (math.isfinite(tool_length_m) and tool_length_m > 0):
        raise InvalidInput(f"tool_length_m must be a positive length, got {tool_length_m!r}")
    outline = as_points(contour, "contour", 3) if contour is not None else _hull(pts)
    if outline.shape[0] >= 3 and _inside(g, outline):
        raise GateInsideGroup(f"the gate {g.tolist()} lies inside the group: nothing to herd")
    spacing = s.max_spacing_m if s.max_spacing_m is not None else tool_length_m
    ref = c if cohesiveness < s.cohesion_threshold else g
    score = np.linalg.norm(pts - ref, axis=1)
    rel = pts - c
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    anchor = int(np.argmax(score))  # argmax takes the first (lowest index) of ties
    phi = np.angle(np.exp(1j * (angle - angle[anchor])))  # (-pi, pi] relative to the anchor
    chain = [anchor]
    used = np.zeros(pts.shape[0], dtype=bool)
    used[anchor] = True
    while len(chain) < s.k:
        best: tuple[float, int, int] | None = None  # (score, side, -index); side 1 = CCW end
        for side, end in ((1, chain[-1]), (0, chain[0])):
            dist = np.linalg.norm(pts - pts[end], axis=1)
            ahead = phi > phi[end] if side == 1 else phi < phi[end]
            idx = np.flatnonzero(~used & ahead & (dist < spacing) & (dist > COINCIDENT_M))
            if idx.size:
                top = int(idx[np.argmax(score[idx])])  # argmax: lowest index among ties
                key = (float(score[top]), side, -top)
                if best is None or key > best:
                    best = key
        if best is None:
            break
        side, i = best[1], int(-best[2])
        used[i] = True
        # points coincident with the new one are spent too
        used |= np.linalg.norm(pts - pts[i], axis=1) <= COINCIDENT_M
        if side == 1:
            chain.append(i)
        else:
            chain.insert(0, i)
    return pts[chain].copy()


def select_farthest_points(
    group: Any, gate: object, settings: TreeSettings | None = None, tool_length_m: float = 0.10
) -> np.ndarray:
    """:func:`farthest_points` for a ``planner.scene.Group`` (particles, centroid, cohesion,
    contour)."""
    return farthest_points(
        group.particles,
        group.centroid,
        float(group.cohesion.cohesiveness),
        gate,
        settings,
        tool_length_m,
        contour=getattr(group, "contour", None),
    )


def centroid_levels(points: np.ndarray, gate: np.ndarray) -> tuple[np.ndarray, ...]:
    """Alg. 1's centroid levels for ordered points (k, 2): see the module docstring."""
    if points.shape[0] < 2:
        return ()
    levels = [(points[:-1] + points[1:] + gate) / 3.0]
    while levels[-1].shape[0] > 2:
        c = levels[-1]
        levels.append((c[:-1] + c[1:] + gate) / 3.0)
    return tuple(levels)


def build_action_tree(points: object, gate: object) -> ActionTree:
    """Build the levels and the gate-rooted graph for ordered farthest points.

    Args:
        points: (k, 2) farthest points, in their contour order, k >= 1.
        gate: (2,) gate point.

    Raises:
        InvalidInput: NaN/inf, bad shapes, two coincident points or a point at the gate.
    """
    P = as_points(points, "points", min_points=1)
    g = check_point(gate, "gate")
    if np.any(np.linalg.norm(P - g, axis=1) <= COINCIDENT_M):
        raise InvalidInput("a farthest point coincides with the gate")
    diff = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
    np.fill_diagonal(diff, np.inf)
    if np.any(diff <= COINCIDENT_M):
        i, j = np.argwhere(diff <= COINCIDENT_M)[0]
        raise InvalidInput(f"farthest points {i} and {j} coincide at {P[i].tolist()}")
    levels = centroid_levels(P, g)
    G = nx.DiGraph()
    G.add_node(GATE, xy=g.copy())
    for j, p in enumerate(P):
        G.add_node(("P", j), xy=p.copy())
    for i, lev in enumerate(levels):
        for j, c in enumerate(lev):
            G.add_node(("C", i, j), xy=c.copy())

    def join(u: Any, v: Any) -> None:
        G.add_edge(u, v, weight=float(np.linalg.norm(G.nodes[u]["xy"] - G.nodes[v]["xy"])))

    if not levels:
        join(("P", 0), GATE)
    else:
        for j in range(P.shape[0]):  # P_j is a corner of triangles j-1 and j
            for c in (j - 1, j):
                if 0 <= c < levels[0].shape[0]:
                    join(("P", j), ("C", 0, c))
        for i in range(len(levels) - 1):
            for j in range(levels[i].shape[0]):
                for c in (j - 1, j):
                    if 0 <= c < levels[i + 1].shape[0]:
                        join(("C", i, j), ("C", i + 1, c))
        last = len(levels) - 1
        for j in range(levels[last].shape[0]):
            join(("C", last, j), GATE)
    for a in levels:
        a.setflags(write=False)
    P.setflags(write=False)
    return ActionTree(gate=g, farthest_points=P, levels=levels, graph=G)


def shortest_paths_to_gate(graph: nx.DiGraph) -> dict[Any, list[Any]]:
    """Dijkstra towards the gate on ``graph``: node -> node list ending at ``"gate"``.

    Runs once from the gate over reversed edges. Equivalent to
    ``networkx.single_source_dijkstra(graph.reverse(), "gate")`` with the tie rule of the
    module docstring.
    """
    pred_adj = graph.pred  # reversed adjacency without copying
    dist: dict[Any, float] = {GATE: 0.0}
    nxt: dict[Any, Any] = {}
    order = {n: i for i, n in enumerate(graph.nodes)}
    heap: list[tuple[float, int, Any]] = [(0.0, order[GATE], GATE)]
    done: set[Any] = set()
    while heap:
        d, _, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        for v, data in pred_adj[u].items():
            nd = d + data["weight"]
            if nd < dist.get(v, math.inf):
                dist[v] = nd
                nxt[v] = u
                heapq.heappush(heap, (nd, order[v], v))
    paths: dict[Any, list[Any]] = {}
    for node in dist:
        path = [node]
        while path[-1] != GATE:
            path.append(nxt[path[-1]])
        paths[node] = path
    return paths


def candidate_trajectories(tree: ActionTree) -> list[np.ndarray]:
    """Shortest path from each farthest point to the gate, (m, 2) each, in point order."""
    paths = shortest_paths_to_gate(tree.graph)
    out = []
    for j in range(tree.farthest_points.shape[0]):
        nodes = paths[("P", j)]
        out.append(np.array([tree.graph.nodes[n]["xy"] for n in nodes]))
    return out


def herd_segment(trajectory: object, step: int = 0) -> np.ndarray:
    """The herd move: waypoints ``step`` and ``step + 1`` of a candidate, (2, 2).

    Raises:
        InvalidInput: a trajectory of fewer than 2 points or ``step`` out of 0..m-2.
    """
    traj = as_points(trajectory, "trajectory", min_points=2)
    if not isinstance(step, int | np.integer) or not 0 <= step <= traj.shape[0] - 2:
        raise InvalidInput(f"step must be an int in 0..{traj.shape[0] - 2}, got {step!r}")
    return traj[step : step + 2].copy()


def push_segment(
    trajectory: object, overshoot_m: float = 0.0, direction: object = (1.0, 0.0)
) -> np.ndarray:
    """The push: the whole candidate to the gate, then ``overshoot_m`` on along ``direction``.

    The overshoot carries the tool through the opening so the particles in front of the
    crossbar cross the gate plane (the pipeline uses 4 particle radii).

    Raises:
        InvalidInput: fewer than 2 points, a negative/NaN overshoot or a zero direction.
    """
    traj = as_points(trajectory, "trajectory", min_points=2)
    if not (math.isfinite(overshoot_m) and overshoot_m >= 0):
        raise InvalidInput(f"overshoot_m must be a finite length >= 0, got {overshoot_m!r}")
    if overshoot_m == 0:
        return traj
    d = check_point(direction, "direction")
    norm = float(np.linalg.norm(d))
    if norm < 1e-12:
        raise InvalidInput("direction must be a non-zero vector")
    return np.vstack([traj, traj[-1] + overshoot_m * d / norm])
