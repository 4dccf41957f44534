"""The scene knowledge graph (the paper's ODKG, after Lee et al. 2023) as a networkx graph.

Nodes (``kind`` attribute): ``arm:<side>``, ``tool:<side>``, ``rack:<side>``, ``table``,
``gate``, ``box``, ``group:<i>`` (particle groups on the table, largest first, with count,
centroid, cohesion and distance to the gate) and ``trajectory:<j>`` (the action tree's
candidate trajectories of one group: waypoints, length, whether the paper's rule picks it).
Edges carry a ``relation``: ``holds`` (arm -> tool), ``on`` (tool -> rack, rack/group ->
table), ``near`` (group -> gate within ``near_m``; box -> gate), ``toward`` (trajectory ->
gate), ``herds`` (trajectory -> group). The task state and the counts sit in
``graph.graph``. Everything is in the table frame, metres.

Only what perception and the task state know goes in: the particles seen on the table, the
first observation's count and the delivered estimate derived from them. The cell has no
sensor in the box, so no true in-box count ever enters the graph (or a prompt).

A new graph is built from each observation (:func:`observe`); :func:`to_json` /
:func:`from_json` round-trip it, and :func:`planner.tasks.grounding.grounding_text` renders
the text an LLM reads.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import networkx as nx
import numpy as np

from planner.errors import InvalidInput
from planner.geometry import as_points
from planner.tasks.actions import ARMS
from planner.tasks.candidates import CandidateSet, path_length_m
from planner.tasks.state import TaskState
from planner.workspace import Workspace

SCHEMA = "sheepdog-odkg/2"


class CohesionLike(Protocol):
    density: float
    regularity: float
    cohesiveness: float


class GroupLike(Protocol):
    """What the graph reads from a ``planner.scene.Group``."""

    @property
    def particle_count(self) -> int: ...

    centroid: np.ndarray
    cohesion: CohesionLike
    area: float
    occupied_area: float


class SceneLike(Protocol):
    """What the graph reads from a ``planner.scene.Scene`` (groups largest first)."""

    @property
    def groups(self) -> Sequence[Any]: ...


@dataclass(frozen=True)
class GroupNode:
    """A particle group as the graph records it (table frame, metres)."""

    index: int
    particle_count: int
    centroid: tuple[float, float]
    density: float
    regularity: float
    cohesiveness: float
    distance_to_gate_m: float
    area_m2: float
    side: str
    near_gate: bool


@dataclass(frozen=True)
class TrajectoryNode:
    """A candidate trajectory as the graph records it (table frame, metres)."""

    index: int
    points: tuple[tuple[float, float], ...]
    length_m: float
    group_index: int
    rule_choice: bool

    @property
    def start(self) -> tuple[float, float]:
        return self.points[0]


@dataclass(frozen=True)
class SceneGraph:
    """One observation's knowledge graph; read it through the properties."""

    graph: nx.DiGraph

    @property
    def state(self) -> TaskState:
        """The symbolic task state."""
        return TaskState.from_dict(self.graph.graph["task"])

    @property
    def gate(self) -> np.ndarray:
        """The gate point (2,), metres."""
        return np.array(self.graph.nodes["gate"]["position"], dtype=float)

    @property
    def groups(self) -> tuple[GroupNode, ...]:
        """The particle groups on the table, largest first."""
        nodes = [d for _, d in self.graph.nodes(data=True) if d.get("kind") == "group"]
        nodes.sort(key=lambda d: d["index"])
        return tuple(
            GroupNode(
                index=int(d["index"]),
                particle_count=int(d["particle_count"]),
                centroid=(float(d["centroid"][0]), float(d["centroid"][1])),
                density=float(d["density"]),
                regularity=float(d["regularity"]),
                cohesiveness=float(d["cohesiveness"]),
                distance_to_gate_m=float(d["distance_to_gate_m"]),
                area_m2=float(d["area_m2"]),
                side=str(d["side"]),
                near_gate=bool(d["near_gate"]),
            )
            for d in nodes
        )

    @property
    def trajectories(self) -> tuple[TrajectoryNode, ...]:
        """The candidate trajectories, by index (empty when none were given)."""
        nodes = [d for _, d in self.graph.nodes(data=True) if d.get("kind") == "trajectory"]
        nodes.sort(key=lambda d: d["index"])
        return tuple(
            TrajectoryNode(
                index=int(d["index"]),
                points=tuple((float(p[0]), float(p[1])) for p in d["points"]),
                length_m=float(d["length_m"]),
                group_index=int(d["group_index"]),
                rule_choice=bool(d["rule_choice"]),
            )
            for d in nodes
        )

    @property
    def trajectory_starts(self) -> np.ndarray:
        """Start points (k, 2) of the candidate trajectories (k may be 0)."""
        return np.array([t.start for t in self.trajectories], dtype=float).reshape(-1, 2)

    @property
    def trajectory_count(self) -> int | None:
        """How many candidate trajectories the graph lists, None when none were given."""
        return self.graph.graph.get("trajectories")

    @property
    def trajectories_group(self) -> int | None:
        """Index of the group the candidates serve, None when none were given."""
        v = self.graph.graph.get("trajectories_group")
        return None if v is None or self.trajectory_count is None else int(v)

    @property
    def rule_trajectory(self) -> int | None:
        """Index of the candidate the paper's rule picks, None when not known."""
        v = self.graph.graph.get("trajectories_rule_choice")
        return None if v is None else int(v)

    @property
    def particles_on_table(self) -> int:
        """Particles perception counts on the table now."""
        return int(self.graph.graph["particles_on_table"])

    @property
    def seen_initial(self) -> int | None:
        """What the first observation counted on the table."""
        v = self.graph.graph.get("seen_initial")
        return None if v is None else int(v)

    @property
    def delivered_estimate(self) -> int | None:
        """``seen_initial - particles_on_table`` (>= 0): an estimate, not a measurement."""
        v = self.graph.graph.get("delivered_estimate")
        return None if v is None else int(v)

    def relations(self, relation: str) -> list[tuple[str, str]]:
        """Edges (u, v) carrying ``relation``."""
        return [(u, v) for u, v, r in self.graph.edges(data="relation") if r == relation]


def side_of(y: float) -> str:
    """The arm side of a table-frame y: the left arm works the +y half (y points left)."""
    return "left" if y >= 0.0 else "right"


def _count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise InvalidInput(f"{name} must be a particle count >= 0, got {value!r}")
    return int(value)


def observe(
    scene: SceneLike,
    workspace: Workspace,
    state: TaskState,
    *,
    on_table: int | None = None,
    candidates: CandidateSet | Sequence[object] | None = None,
    candidates_group: int = 0,
    rule_choice: int | None = None,
    near_m: float = 0.15,
) -> SceneGraph:
    """Build the knowledge graph of one observation.

    Args:
        scene: the observed scene in the table frame (``planner.scene.Scene`` or alike).
        workspace: the cell geometry (gate, table, box, tool length).
        state: the task state before this observation; its counts are updated.
        on_table: particles perception counts on the table; defaults to the scene's count.
        candidates: the candidate trajectories, a :class:`CandidateSet` (which names its group
            and rule choice) or a sequence of (m, 2) trajectories ending at the gate.
        candidates_group: with a plain sequence, the group the candidates herd.
        rule_choice: with a plain sequence, the index the paper's rule picks (optional).
        near_m: a group is ``near`` the gate when its centroid is within this distance.

    Raises:
        InvalidInput: a pixel-frame scene, bad counts, or malformed candidates.
    """
    if getattr(scene, "frame", "table") != "table":
        raise InvalidInput(f"the knowledge graph needs a table-frame scene, got {scene.frame!r}")  # type: ignore[attr-defined]
    if not (np.isfinite(near_m) and near_m > 0):
        raise InvalidInput(f"near_m must be a positive distance in metres, got {near_m}")
    groups = list(scene.groups)
    scene_count = sum(int(g.particle_count) for g in groups)
    table_count = scene_count if on_table is None else _count("on_table", on_table)
    state = state.observe(table_count)
    gate = workspace.gate
    g = nx.DiGraph()
    g.graph.update(
        schema=SCHEMA,
        frame="table",
        task=state.to_dict(),
        particles_on_table=table_count,
        seen_initial=state.seen_initial,
        delivered_estimate=state.delivered_estimate,
        near_m=float(near_m),
        trajectories=None,
    )
    g.add_node(
        "table",
        kind="table",
        x_range=list(workspace.table_x),
        y_range=list(workspace.table_y),
        particles=table_count,
    )
    g.add_node(
        "gate", kind="gate", position=gate.tolist(), opening_m=float(workspace.gate_opening_m)
    )
    g.add_node("box", kind="box", x_range=list(workspace.box_x), y_range=list(workspace.box_y))
    g.add_edge("box", "gate", relation="near")
    for arm in ARMS:
        holding = state.holds(arm)
        g.add_node(f"arm:{arm}", kind="arm", side=arm, holding=holding)
        g.add_node(f"tool:{arm}", kind="tool", shape="T", length_m=float(workspace.tool_length_m))
        g.add_node(f"rack:{arm}", kind="rack", side=arm)
        g.add_edge(f"rack:{arm}", "table", relation="on")
        if holding:
            g.add_edge(f"arm:{arm}", f"tool:{arm}", relation="holds")
        else:
            g.add_edge(f"tool:{arm}", f"rack:{arm}", relation="on")
    for i, grp in enumerate(groups):
        centroid = as_points(np.reshape(grp.centroid, (1, 2)), f"group {i} centroid")[0]
        c = grp.cohesion
        dist = float(np.linalg.norm(centroid - gate))
        node = f"group:{i}"
        g.add_node(
            node,
            kind="group",
            index=i,
            particle_count=_count(f"group {i} particle_count", grp.particle_count),
            centroid=centroid.tolist(),
            density=float(c.density),
            regularity=float(c.regularity),
            cohesiveness=float(c.cohesiveness),
            distance_to_gate_m=dist,
            area_m2=float(grp.area),
            side=side_of(float(centroid[1])),
            near_gate=dist <= near_m,
        )
        g.add_edge(node, "table", relation="on")
        if dist <= near_m:
            g.add_edge(node, "gate", relation="near")
    if candidates is not None:
        _add_candidates(g, candidates, candidates_group, rule_choice, len(groups))
    return SceneGraph(g)


def _add_candidates(
    g: nx.DiGraph,
    candidates: CandidateSet | Sequence[object],
    group: int,
    rule_choice: int | None,
    n_groups: int,
) -> None:
    if isinstance(candidates, CandidateSet):
        group, rule_choice = candidates.group_index, candidates.rule_choice
        trajectories: Sequence[object] = candidates.trajectories
    else:
        trajectories = candidates
    if isinstance(group, bool) or not isinstance(group, int):
        raise InvalidInput(f"candidates_group must be a group index, got {group!r}")
    if n_groups and not 0 <= group < n_groups:
        raise InvalidInput(f"candidates_group must be in 0..{n_groups - 1}, got {group}")
    k = len(trajectories)
    bad = isinstance(rule_choice, bool) or not isinstance(rule_choice, int)
    if rule_choice is not None and (bad or not 0 <= rule_choice < k):
        raise InvalidInput(f"rule_choice must be an index in 0..{k - 1}, got {rule_choice!r}")
    g.graph["trajectories"] = k
    g.graph["trajectories_group"] = group
    g.graph["trajectories_rule_choice"] = rule_choice
    for j, traj in enumerate(trajectories):
        pts = as_points(traj, f"candidate trajectory {j}", min_points=2)
        node = f"trajectory:{j}"
        g.add_node(
            node,
            kind="trajectory",
            index=j,
            group_index=group,
            points=pts.tolist(),
            start=pts[0].tolist(),
            end=pts[-1].tolist(),
            waypoints=int(pts.shape[0]),
            length_m=path_length_m(pts),
            rule_choice=j == rule_choice,
        )
        g.add_edge(node, "gate", relation="toward")
        if group < n_groups:
            g.add_edge(node, f"group:{group}", relation="herds")


def to_json(graph: SceneGraph) -> dict[str, Any]:
    """JSON-ready node-link data of the graph (``json.dumps`` it as is)."""
    return nx.node_link_data(graph.graph, edges="edges")


def from_json(data: object) -> SceneGraph:
    """Inverse of :func:`to_json`.

    Raises:
        InvalidInput: not node-link data of this schema.
    """
    if not isinstance(data, dict) or data.get("graph", {}).get("schema") != SCHEMA:
        raise InvalidInput(f"expected node-link data of schema {SCHEMA!r}")
    try:
        g = nx.node_link_graph(data, directed=True, multigraph=False, edges="edges")
    except (KeyError, TypeError, nx.NetworkXError) as exc:
        raise InvalidInput(f"malformed knowledge graph JSON: {exc}") from None
    graph = SceneGraph(g)
    try:
        graph.state  # noqa: B018 - validates the embedded task state
    except (KeyError, ValueError, TypeError) as exc:
        raise InvalidInput(f"knowledge graph JSON holds no valid task state: {exc}") from None
    return graph
