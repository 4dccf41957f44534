"""Building the cell's PyBullet world from ``urdf/`` and reading the particles' state.

Everything is created in one client, in a fixed order, so two builds with the same inputs
give bit-identical simulations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.workspace import Workspace, default_workspace
from twin.assets import urdf_path
from twin.errors import InvalidConfig
from twin.kinds import CANDY, ParticleKind
from twin.physics import PhysicsSettings

PARTICLE_COLOURS = CANDY.colours
"""Saturated candy colours (HSV saturation >= 0.85) on the grey, unsaturated table."""

URDF_PARTICLE_RADIUS_M = 0.0065
RACK_XY: dict[str, tuple[float, float]] = {"left": (-0.22, 0.37), "right": (-0.22, -0.37)}
"""Rack top-face centres (table frame, metres): beside the table, one per arm."""


@dataclass
class World:
    """Body ids of one built cell (owned by the cell; rebuilt at every reset)."""

    table: int
    gate: int
    box: int
    racks: dict[str, int]
    tools: dict[str, int]
    particles: np.ndarray  # (n,) int body ids
    tool_com_m: np.ndarray  # (3,) COM of the tool in its tooltip frame


def check_geometry(ws: Workspace) -> None:
    """Raise ``InvalidConfig`` unless ``ws`` has the geometry the URDFs model."""
    ref = default_workspace()
    fields = (
        "table_x",
        "table_y",
        "gate_opening_m",
        "wall_thickness_m",
        "wall_height_m",
        "box_x",
        "box_y",
        "box_depth_m",
        "tool_length_m",
        "particle_radius_m",
    )
    for name in fields:
        if getattr(ws, name) != getattr(ref, name):
            raise InvalidConfig(
                f"workspace.{name} = {getattr(ws, name)} but the twin's URDF models "
                f"{getattr(ref, name)} (default_workspace()); edit urdf/ to change it"
            )


def configure(client, physics: PhysicsSettings) -> None:
    """Gravity and solver settings of a fresh simulation."""
    client.setGravity(0, 0, -9.81)
    client.setPhysicsEngineParameter(
        fixedTimeStep=physics.time_step_s,
        numSolverIterations=physics.solver_iterations,
        solverResidualThreshold=physics.solver_residual_threshold,
    )
    if physics.deterministic_pairs is not None:
        client.setPhysicsEngineParameter(
            deterministicOverlappingPairs=int(physics.deterministic_pairs)
        )
    if physics.contact_breaking_threshold_m is not None:
        client.setPhysicsEngineParameter(
            contactBreakingThreshold=physics.contact_breaking_threshold_m
        )


def build_static(client, ws: Workspace, physics: PhysicsSettings, kind: ParticleKind = CANDY):
    """Load table, gate, box, racks and any extra walls; returns (table, gate, box, racks).
    The table top takes the particle kind's table colour when it has one."""
    table = client.loadURDF(str(urdf_path("table")), useFixedBase=True)
    if kind.table_rgb is not None:
        client.changeVisualShape(table, -1, rgbaColor=[*kind.table_rgb, 1.0])
    gate = client.loadURDF(str(urdf_path("gate")), useFixedBase=True)
    box = client.loadURDF(str(urdf_path("box")), useFixedBase=True)
    racks = {
        arm: client.loadURDF(str(urdf_path("rack")), [x, y, 0.0], useFixedBase=True)
        for arm, (x, y) in RACK_XY.items()
    }
    for body in (table, gate, box):
        for link in range(-1, client.getNumJoints(body)):
            client.changeDynamics(
                body,
                link,
                lateralFriction=physics.table_friction,
                restitution=physics.particle_restitution,
            )
    for ends in ws.extra_walls:
        a, b = (np.asarray(end, float) for end in ends)
        length = float(np.linalg.norm(b - a))
        half = [length / 2, ws.wall_thickness_m / 2, ws.wall_height_m / 2]
        col = client.createCollisionShape(client.GEOM_BOX, halfExtents=half)
        vis = client.createVisualShape(
            client.GEOM_BOX, halfExtents=half, rgbaColor=[0.8, 0.8, 0.8, 1]
        )
        mid = (a + b) / 2
        yaw = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        client.createMultiBody(
            0,
            col,
            vis,
            [mid[0], mid[1], ws.wall_height_m / 2],
            client.getQuaternionFromEuler([0, 0, yaw]),
        )
    return table, gate, box, racks


def load_tools(client, physics: PhysicsSettings, table: int, racks: dict[str, int]):
    """Load one T-tool per arm, standing on its rack; returns (tools, tool COM offset).

    Tools use reduced coordinates: PyBullet cannot attach constraints to maximal-coordinate
    bodies (``createConstraint failed``), and there are only two of them.
    """
    tools = {}
    for arm, (x, y) in RACK_XY.items():
        tool = client.loadURDF(str(urdf_path("t_tool")), [x, y, 0.0])
        client.changeDynamics(
            tool, -1, lateralFriction=physics.tool_friction, linearDamping=0.0, angularDamping=0.0
        )
        for other in (table, *racks.values()):
            for link in range(-1, client.getNumJoints(other)):
                client.setCollisionFilterPair(tool, other, -1, link, 0)
        tools[arm] = tool
    com = np.array(client.getDynamicsInfo(tools["left"], -1)[3])
    if len(tools) == 2:
        client.setCollisionFilterPair(tools["left"], tools["right"], -1, -1, 0)
    return tools, com


def load_particles(
    client,
    rng: np.random.Generator,
    centres: np.ndarray,
    ws: Workspace,
    physics: PhysicsSettings,
    kind: ParticleKind = CANDY,
) -> np.ndarray:
    """Load one particle per centre (n, 2), resting on the table; colours (and, for a kind
    with a size spread, radii uniform within +-spread of the nominal) drawn from ``rng``."""
    variant = "particle" if physics.particle_shape == "sphere" else "disc"
    path = str(urdf_path("particle", variant))
    colours = rng.integers(len(kind.colours), size=len(centres))
    scale = np.ones(len(centres))
    if kind.size_spread > 0:
        scale = rng.uniform(1.0 - kind.size_spread, 1.0 + kind.size_spread, size=len(centres))
    ids = np.empty(len(centres), dtype=int)
    for i, (x, y) in enumerate(centres):
        r = ws.particle_radius_m * float(scale[i])
        z = r if physics.particle_shape == "sphere" else 0.003
        body = client.loadURDF(
            path,
            [float(x), float(y), z + 1e-4],
            useMaximalCoordinates=physics.maximal_coordinates,
            globalScaling=r / URDF_PARTICLE_RADIUS_M,
        )
        client.changeDynamics(
            body,
            -1,
            lateralFriction=physics.particle_friction,
            rollingFriction=physics.particle_rolling_friction_m,
            spinningFriction=physics.particle_spinning_friction_m,
            restitution=physics.particle_restitution,
            linearDamping=physics.particle_linear_damping,
            angularDamping=physics.particle_angular_damping,
            sleepThreshold=physics.sleep_threshold_mps,
            activationState=(
                client.ACTIVATION_STATE_ENABLE_SLEEPING
                if physics.enable_sleeping
                else client.ACTIVATION_STATE_DISABLE_SLEEPING
            ),
        )
        client.changeVisualShape(body, -1, rgbaColor=[*kind.colours[colours[i]], 1.0])
        ids[i] = body
    return ids


def particle_positions(client, ids: np.ndarray) -> np.ndarray:
    """Centres (n, 3) of the particles, table frame, metres."""
    out = np.empty((len(ids), 3))
    for i, body in enumerate(ids):
        out[i] = client.getBasePositionAndOrientation(int(body))[0]
    return out


def particle_max_speed(client, ids: np.ndarray) -> float:
    """Largest linear speed of any particle, m/s (0 for none)."""
    best = 0.0
    for body in ids:
        v = client.getBaseVelocity(int(body))[0]
        best = max(best, v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return float(np.sqrt(best))
