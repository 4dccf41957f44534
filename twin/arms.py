"""The ``arms`` mode: each T-tool is held by a UR3 whose joints follow analytic IK.

Placement: both UR3s hang upside down from a gantry 0.55 m above the table, over the centre
lines of the two table halves (bases at x = -0.08 m, y = +-0.14 m). Side-mounted UR3s (reach
~0.5 m, and a ~0.11 m dead zone around the base axis) cannot cover a 0.56 m x 0.56 m table
with the tool pointing down; from this placement every table point within 2 cm of the edges
and the gate entry is reachable by at least one arm (``tests/twin/test_arms.py``). Each
arm's dead zone lies in the other's reach.

Motion: joint trajectories are planned completely (and checked for reach, joint limits and
UR3 joint speed limits) before anything moves. The arm is played back exactly
(``resetJointState`` per physics step, like a servoJ stream on the real controller); the
tool is a dynamic body fixed to the flange by a force-limited constraint, so it meets the
particles through real contacts. The arm links do not collide (the tool does).
"""

from __future__ import annotations

import numpy as np

from planner.kinematics import JOINT_LIMIT_RAD, VELOCITY_LIMIT_RADPS, UR3Kinematics
from twin.assets import urdf_path
from twin.errors import ToolStateError, UnreachablePose
from twin.tools import KinematicTools
from twin.world import RACK_XY

BASE_XYZ: dict[str, tuple[float, float, float]] = {
    "left": (-0.08, 0.14, 0.55),
    "right": (-0.08, -0.14, 0.55),
}
"""UR3 base origins, table frame, metres; each base is turned by Rx(pi) (hanging)."""
TOOL_MATE_Z_M = 0.185
"""Height of the tool's grip face (mates with the flange) in the tooltip frame (t_tool.urdf)."""
FLANGE_LINK = 6
"""Link index of ``tool0`` in ur3.urdf."""
TRANSIT_Z_M = 0.10
"""Tooltip height for moves through the air (above walls and particles)."""


def _T(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


T_TIP_FLANGE = np.array(
    [[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, TOOL_MATE_Z_M], [0, 0, 0, 1.0]]
)
"""Flange pose in the tooltip frame: on the grip face, z axis pointing down the handle."""


def base_pose(arm: str) -> np.ndarray:
    """``T_table_base`` (4, 4) of ``arm``'s UR3."""
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = BASE_XYZ[arm]
    return T


class ArmKinematics:
    """Tool-down IK for one arm in the table frame."""

    def __init__(self, arm: str):
        self.arm = arm
        self.kin = UR3Kinematics()
        self.T_base_table = np.linalg.inv(base_pose(arm))

    def flange_target(self, pose: np.ndarray) -> np.ndarray:
        """``T_base_flange`` that puts the tooltip at ``pose`` (x, y, z, yaw), tool down."""
        return self.T_base_table @ _T(*pose) @ T_TIP_FLANGE

    def tooltip(self, q: np.ndarray) -> np.ndarray:
        """Tooltip position (3,) in the table frame for joints q."""
        T = base_pose(self.arm) @ self.kin.fk(q) @ np.linalg.inv(T_TIP_FLANGE)
        return T[:3, 3]

    def solve(self, pose: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """Joints nearest ``q_ref`` reaching ``pose``; raises ``UnreachablePose``."""
        q = self.kin.ik_nearest(self.flange_target(pose), q_ref)
        if q is None or np.any(np.abs(q) > JOINT_LIMIT_RAD):
            others = [a for a in BASE_XYZ if a != self.arm and ArmKinematics(a).reachable(pose)]
            hint = f"; the {others[0]} arm can" if others else ""
            raise UnreachablePose(
                f"the {self.arm} arm cannot reach tool pose x={pose[0]:.3f}, y={pose[1]:.3f}, "
                f"z={pose[2]:.3f} m (base at {BASE_XYZ[self.arm]}, tool down){hint}"
            )
        return q

    def reachable(self, pose: np.ndarray) -> bool:
        """Whether any IK solution reaches ``pose``."""
        return len(self.kin.ik(self.flange_target(pose))) > 0

    def cartesian(self, poses: np.ndarray, q0: np.ndarray, stride: int = 4) -> np.ndarray:
        """Joint trajectory (k, 6) through tool poses (k, 4): IK every ``stride`` poses
        (continuing from the previous solution), joints interpolated in between."""
        idx = np.unique(np.r_[np.arange(0, len(poses), stride), len(poses) - 1])
        qs = []
        q = q0
        for i in idx:
            q = self.solve(poses[i], q)
            qs.append(q)
        qs_arr = np.array(qs)
        out = np.empty((len(poses), 6))
        for j in range(6):
            out[:, j] = np.interp(np.arange(len(poses)), idx, qs_arr[:, j])
        return out


def arms_reaching(points: np.ndarray, heights: tuple[float, ...]) -> tuple[str, ...]:
    """The arms that reach every tooltip position (n, 2) at every height, tool down."""
    out = []
    for arm in BASE_XYZ:
        kin = ArmKinematics(arm)
        if all(kin.reachable(np.array([x, y, z, 0.0])) for x, y in points for z in heights):
            out.append(arm)
    return tuple(out)


def joint_move(q0: np.ndarray, q1: np.ndarray, dt_s: float, speed_frac: float = 0.5):
    """Joint trajectory (k, 6) from q0 to q1 at ``speed_frac`` of the UR3 speed limits
    (smooth cosine time law)."""
    dur = float(np.max(np.abs(q1 - q0) / (speed_frac * VELOCITY_LIMIT_RADPS))) * np.pi / 2
    k = max(1, int(np.ceil(dur / dt_s)))
    s = (1 - np.cos(np.pi * np.arange(1, k + 1) / k)) / 2
    return q0 + s[:, None] * (q1 - q0)


def check_speed(traj: np.ndarray, dt_s: float, arm: str) -> None:
    """Raise ``UnreachablePose`` if a joint trajectory exceeds the UR3 speed limits."""
    if len(traj) < 2:
        return
    v = np.max(np.abs(np.diff(traj, axis=0)), axis=0) / dt_s
    if np.any(v > VELOCITY_LIMIT_RADPS * 1.0001):
        j = int(np.argmax(v / VELOCITY_LIMIT_RADPS))
        raise UnreachablePose(
            f"the {arm} arm would need joint {j + 1} at {v[j]:.2f} rad/s (limit "
            f"{VELOCITY_LIMIT_RADPS[j]:.2f}); the path turns too sharply near a singularity"
        )


class ArmRig:
    """Two UR3s holding the tools (``arms`` mode); same methods as ``KinematicRig``."""

    def __init__(self, client, world, config, step):
        self._c = client
        self._step = step
        self._dt = config.physics.time_step_s
        self._force = config.physics.tool_max_force_n
        self._lower_mps = config.physics.lower_speed_mps
        self._world = world
        self.tools = KinematicTools(client, world.tools, world.tool_com_m, self._force)
        self.kin = {arm: ArmKinematics(arm) for arm in world.tools}
        self.holding = {arm: False for arm in world.tools}
        self.rack_pose = {arm: np.array([x, y, 0.0, 0.0]) for arm, (x, y) in RACK_XY.items()}
        self.park_pose = {
            arm: np.array([x, y, TRANSIT_Z_M, 0.0]) for arm, (x, y) in RACK_XY.items()
        }
        self.robots: dict[str, int] = {}
        self.q: dict[str, np.ndarray] = {}
        self._grip: dict[str, int] = {}
        for arm in world.tools:
            T = base_pose(arm)
            quat = client.getQuaternionFromEuler([np.pi, 0, 0])
            rid = client.loadURDF(str(urdf_path("ur3")), T[:3, 3].tolist(), quat, useFixedBase=True)
            for link in range(-1, client.getNumJoints(rid)):
                client.setCollisionFilterGroupMask(rid, link, 0, 0)
            self.robots[arm] = rid
            self.tools.place(arm, self.rack_pose[arm])
            q = self.kin[arm].solve(self.park_pose[arm], np.array([0, -np.pi / 2, 0, 0, 0, 0.0]))
            self._set_q(arm, q)

    # -- shared rig interface ---------------------------------------------------------------
    def pose(self, arm: str) -> np.ndarray:
        """Tooltip pose (4,) of ``arm``'s tool."""
        return self.tools.pose(arm)

    def require_tool(self, arm: str) -> None:
        """Raise ``ToolStateError`` unless ``arm`` holds its tool."""
        if not self.holding[arm]:
            raise ToolStateError(f"the {arm} arm holds no tool; send Grasp({arm!r}) first")

    def check_reachable(self, arm: str, poses: np.ndarray) -> None:
        """Plan the whole stroke (transit, stroke, retreat); raise before anything moves."""
        self._plan = self._plan_stroke(arm, poses)

    def follow(self, arm: str, poses: np.ndarray) -> float:
        """Execute the planned stroke; returns the largest tooltip tracking error (m)."""
        transit, stroke_q = self._plan
        self._play(arm, transit)
        lag = 0.0
        for i, q in enumerate(stroke_q):
            self._set_q(arm, q)
            self._step(1)
            if i % 8 == 0:
                lag = max(lag, float(np.linalg.norm(self.tools.pose(arm)[:2] - poses[i][:2])))
        return lag

    def park(self, arm: str) -> None:
        """Lift and move the held tool to its park pose above the rack."""
        now = self.kin[arm].tooltip(self.q[arm])
        yaw = float(self.pose(arm)[3])
        lift = self._vertical(arm, now[:2], yaw, now[2], TRANSIT_Z_M, self.q[arm])
        self._play(arm, lift)
        self._play(arm, self._to(arm, self.park_pose[arm]))

    def grasp(self, arm: str) -> None:
        """Fetch ``arm``'s tool from its rack (approach, attach, lift)."""
        if self.holding[arm]:
            raise ToolStateError(f"the {arm} arm already holds its tool")
        above, down = self._rack_legs(arm)
        self._play(arm, above)
        self._play(arm, down)
        self.tools.detach(arm)
        self._grip[arm] = self._c.createConstraint(
            self.robots[arm],
            FLANGE_LINK,
            self._world.tools[arm],
            -1,
            self._c.JOINT_FIXED,
            [0, 0, 0],
            parentFramePosition=[0, 0, 0],
            childFramePosition=(np.array([0, 0, TOOL_MATE_Z_M]) - self._world.tool_com_m).tolist(),
            childFrameOrientation=[1.0, 0.0, 0.0, 0.0],
        )
        self._c.changeConstraint(self._grip[arm], maxForce=self._force)
        self.holding[arm] = True
        self._play(arm, down[::-1])

    def release(self, arm: str) -> None:
        """Put ``arm``'s tool back on its rack and return above it."""
        self.require_tool(arm)
        above, down = self._rack_legs(arm)
        self._play(arm, above)
        self._play(arm, down)
        self._c.removeConstraint(self._grip.pop(arm))
        self.tools.attach(arm)
        self.tools.place(arm, self.rack_pose[arm])
        self.holding[arm] = False
        self._play(arm, down[::-1])

    # -- internals --------------------------------------------------------------------------
    def _set_q(self, arm: str, q: np.ndarray) -> None:
        """Put the arm at q and hold it there (position motors) until the next command."""
        rid = self.robots[arm]
        for j in range(6):
            self._c.resetJointState(rid, j, float(q[j]))
        self._c.setJointMotorControlArray(
            rid,
            list(range(6)),
            self._c.POSITION_CONTROL,
            targetPositions=[float(v) for v in q],
            forces=[500.0] * 6,
        )
        self.q[arm] = np.array(q, dtype=float)

    def _play(self, arm: str, traj: np.ndarray) -> None:
        for q in traj:
            self._set_q(arm, q)
            self._step(1)

    def _to(self, arm: str, pose: np.ndarray, q0: np.ndarray | None = None) -> np.ndarray:
        """Joint move from q0 (default: now) to a pose reached tool down."""
        q0 = self.q[arm] if q0 is None else q0
        q1 = self.kin[arm].solve(pose, q0)
        return joint_move(q0, q1, self._dt)

    def _vertical(self, arm, xy, yaw, z0, z1, q0) -> np.ndarray:
        k = max(1, int(np.ceil(abs(z1 - z0) / (self._lower_mps * self._dt))))
        z = z0 + (z1 - z0) * np.arange(1, k + 1) / k
        poses = np.column_stack([np.tile(xy, (k, 1)), z, np.full(k, yaw)])
        traj = self.kin[arm].cartesian(poses, q0)
        check_speed(traj, self._dt, arm)
        return traj

    def _rack_legs(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        rack = self.rack_pose[arm]
        above = self._to(arm, self.park_pose[arm])
        down = self._vertical(arm, rack[:2], rack[3], TRANSIT_Z_M, rack[2], above[-1])
        return above, down

    def _plan_stroke(self, arm: str, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint trajectories of the transit to above ``poses[0]`` (with the drop) and of the
        stroke. The transit unwinds wrist 3 to within +-pi of zero (the tool only spins about
        its own axis), so the stroke's heading changes cannot run it into its +-2 pi limit,
        where the nearest IK solution would jump to another branch."""
        start = poses[0]
        if np.linalg.norm(self.kin[arm].tooltip(self.q[arm])[:3] - start[:3]) < 2e-3:
            stroke_q = self.kin[arm].cartesian(poses, self.q[arm])  # runs on from here
            check_speed(stroke_q, self._dt, arm)
            return np.zeros((0, 6)), stroke_q
        above = np.array([start[0], start[1], TRANSIT_Z_M, start[3]])
        q_ref = self.q[arm].copy()
        q_ref[5] = (q_ref[5] + np.pi) % (2 * np.pi) - np.pi
        transit = joint_move(self.q[arm], self.kin[arm].solve(above, q_ref), self._dt)
        drop = self._vertical(arm, start[:2], start[3], TRANSIT_Z_M, start[2], transit[-1])
        stroke_q = self.kin[arm].cartesian(poses, drop[-1])
        check_speed(stroke_q, self._dt, arm)
        end = poses[-1]
        self.kin[arm].solve(np.array([end[0], end[1], TRANSIT_Z_M, end[3]]), stroke_q[-1])
        return np.vstack([transit, drop]), stroke_q
