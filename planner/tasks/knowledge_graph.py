"""The scene knowledge graph (the paper's ODKG, after Lee et al. 2023) as a networkx graph.

Nodes (``kind`` attribute): ``arm:<side>``, ``tool:<side>``, ``rack:<side>``, ``table``,
``gate``, ``box``, ``particles:box`` (the set already in the box), ``group:<i>`` (particle
groups on the table, largest first, with count, centroid, cohesion and distance to the gate)
and ``trajectory:<j>`` (candidate trajectories, when given). Edges carry a ``relation``:
``holds`` (arm -> tool), ``on`` (tool -> rack, rack/group -> table), ``near`` (group -> gate
within ``near_m``; box -> gate), ``inside`` (particles:box -> box), ``toward`` (trajectory ->
gate), ``herds`` (trajectory -> group). The task state and the counts sit in
``graph.graph``. Everything is in the table frame, metres.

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
from planner.tasks.state import TaskState
from planner.workspace import Workspace

SCHEMA = "sheepdog-odkg/1"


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
    def trajectory_starts(self) -> np.ndarray:
        """Start points (k, 2) of the candidate trajectories (k may be 0)."""
        nodes = [d for _, d in self.graph.nodes(data=True) if d.get("kind") == "trajectory"]
        nodes.sort(key=lambda d: d["index"])
        return np.array([d["start"] for d in nodes], dtype=float).reshape(-1, 2)

    @property
    def trajectory_count(self) -> int | None:
        """How many candidate trajectories the graph lists, None when none were given."""
        return self.graph.graph.get("trajectories")

    @property
    def particles_on_table(self) -> int:
        return int(self.graph.graph["particles_on_table"])

    @property
    def particles_in_box(self) -> int | None:
        v = self.graph.graph.get("particles_in_box")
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
    in_box: int | None = None,
    candidates: Sequence[object] | None = None,
    candidates_group: int = 0,
    near_m: float = 0.15,
) -> SceneGraph:
    """Build the knowledge graph of one observation.

    Args:
        scene: the observed scene in the table frame (``planner.scene.Scene`` or alike).
        workspace: the cell geometry (gate, table, box, tool length).
        state: the task state before this observation; its counts are updated.
        on_table: particles on the table; defaults to the scene's particle count.
        in_box: particles in the box, when known.
        candidates: candidate trajectories (each (m, 2), metres, ending at the gate).
        candidates_group: index of the group the candidates herd (default the main group).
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
    box_count = None if in_box is None else _count("in_box", in_box)
    state = state.observe(table_count, box_count)
    gate = workspace.gate
    g = nx.DiGraph()
    g.graph.update(
        schema=SCHEMA,
        frame="table",
        task=state.to_dict(),
        particles_on_table=table_count,
        particles_in_box=box_count,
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
    g.add_node("particles:box", kind="particle_set", count=box_count)
    g.add_edge("particles:box", "box", relation="inside")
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
        if isinstance(candidates_group, bool) or not isinstance(candidates_group, int):
            raise InvalidInput(f"candidates_group must be a group index, got {candidates_group!r}")
        if groups and not 0 <= candidates_group < len(groups):
            raise InvalidInput(
                f"candidates_group must be in 0..{len(groups) - 1}, got {candidates_group}"
            )
        g.graph["trajectories"] = len(candidates)
        g.graph["trajectories_group"] = candidates_group
        for j, traj in enumerate(candidates):
            pts = as_points(traj, f"candidate trajectory {j}", min_points=2)
            node = f"trajectory:{j}"
            g.add_node(
                node,
                kind="trajectory",
                index=j,
                start=pts[0].tolist(),
                end=pts[-1].tolist(),
                waypoints=int(pts.shape[0]),
                length_m=float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))),
            )
            g.add_edge(node, "gate", relation="toward")
            if candidates_group < len(groups):
                g.add_edge(node, f"group:{candidates_group}", relation="herds")
    return SceneGraph(g)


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
