"""Kinematic tool driving: each T-tool is a dynamic body pulled along by a fixed constraint.

The constraint's target follows the commanded tooltip pose every physics step with a bounded
force, so the tool pushes particles through real contacts (and lags a little under load)
instead of teleporting through them. ``place`` teleports a tool that is in the air.
"""

from __future__ import annotations

import numpy as np

from twin.errors import ToolStateError

SETTLE_STEPS = 20  # physics steps a stroke's last pose is held for the tool to reach it
ARRIVED_M = 1e-4  # the tool has reached its last pose within this distance


def yaw_quat(client, yaw: float) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation about the table's z axis."""
    return list(client.getQuaternionFromEuler([0.0, 0.0, float(yaw)]))


class KinematicTools:
    """Constraint-driven tools, one per arm.

    Args:
        client: the cell's BulletClient.
        tools: {arm: tool body id}.
        tool_com_m: (3,) the tool's COM in its tooltip frame, metres.
        max_force_n: force limit of the driving constraint.
    """

    def __init__(self, client, tools: dict[str, int], tool_com_m: np.ndarray, max_force_n: float):
        self._c = client
        self._tools = tools
        self._com = np.asarray(tool_com_m, dtype=float)
        self._force = max_force_n
        self._cid: dict[str, int] = {}
        for arm in tools:
            self.attach(arm)

    def detach(self, arm: str) -> None:
        """Drop the world constraint of ``arm``'s tool (an arm takes it over)."""
        if arm in self._cid:
            self._c.removeConstraint(self._cid.pop(arm))

    def attach(self, arm: str) -> None:
        """Hold ``arm``'s tool at its current pose with a world constraint again."""
        if arm in self._cid:
            return
        pose = self.pose(arm)
        self._cid[arm] = self._c.createConstraint(
            self._tools[arm],
            -1,
            -1,
            -1,
            self._c.JOINT_FIXED,
            [0, 0, 0],
            parentFramePosition=(-self._com).tolist(),
            childFramePosition=pose[:3].tolist(),
            childFrameOrientation=yaw_quat(self._c, pose[3]),
        )
        self._c.changeConstraint(self._cid[arm], maxForce=self._force)

    def pose(self, arm: str) -> np.ndarray:
        """Tooltip pose (4,) ``(x, y, z, yaw)`` of ``arm``'s tool, table frame."""
        pos, quat = self._c.getBasePositionAndOrientation(self._tools[arm])
        R = np.array(self._c.getMatrixFromQuaternion(quat)).reshape(3, 3)
        tip = np.asarray(pos) - R @ self._com
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
        return np.array([tip[0], tip[1], tip[2], yaw])

    def place(self, arm: str, pose: np.ndarray) -> None:
        """Teleport ``arm``'s tool (in the air, out of contact) to ``pose`` and hold it there."""
        quat = yaw_quat(self._c, pose[3])
        R = np.array(self._c.getMatrixFromQuaternion(quat)).reshape(3, 3)
        com = np.asarray(pose[:3], dtype=float) + R @ self._com
        self._c.resetBasePositionAndOrientation(self._tools[arm], com.tolist(), quat)
        self._c.resetBaseVelocity(self._tools[arm], [0, 0, 0], [0, 0, 0])
        self.command(arm, pose)

    def command(self, arm: str, pose: np.ndarray) -> None:
        """Set the target of ``arm``'s tool for the next physics step."""
        self._c.changeConstraint(
            self._cid[arm],
            jointChildPivot=[float(pose[0]), float(pose[1]), float(pose[2])],
            jointChildFrameOrientation=yaw_quat(self._c, pose[3]),
            maxForce=self._force,
        )


class KinematicRig:
    """The ``kinematic`` mode: tools driven directly; grasp/release move them to/from the racks.

    Moves through the air (rack to hover, stroke end to park) are teleports and take no
    physics time; the strokes themselves are simulated step by step.

    Args:
        client: the cell's BulletClient.
        world: the built world (``twin.world.World``).
        config: the ``CellConfig``.
        step: callable advancing the cell's physics by n steps.
    """

    def __init__(self, client, world, config, step):
        from twin.world import RACK_XY

        self._c = client
        self._step = step
        self._motion = config.motion
        self.tools = KinematicTools(
            client, world.tools, world.tool_com_m, config.physics.tool_max_force_n
        )
        self.holding = {arm: False for arm in world.tools}
        self.rack_pose = {arm: np.array([x, y, 0.0, 0.0]) for arm, (x, y) in RACK_XY.items()}
        self.park_pose = {
            arm: np.array([x, y, config.motion.hover_z_m + 0.05, 0.0])
            for arm, (x, y) in RACK_XY.items()
        }
        for arm in world.tools:
            self.tools.place(arm, self.rack_pose[arm])

    def pose(self, arm: str) -> np.ndarray:
        """Tooltip pose (4,) of ``arm``'s tool."""
        return self.tools.pose(arm)

    def require_tool(self, arm: str) -> None:
        """Raise ``ToolStateError`` unless ``arm`` holds its tool."""
        if not self.holding[arm]:
            raise ToolStateError(f"the {arm} arm holds no tool; send Grasp({arm!r}) first")

    def grasp(self, arm: str) -> None:
        """Take ``arm``'s tool from its rack to the park pose above it."""
        if self.holding[arm]:
            raise ToolStateError(f"the {arm} arm already holds its tool")
        self.tools.place(arm, self.park_pose[arm])
        self.holding[arm] = True

    def release(self, arm: str) -> None:
        """Put ``arm``'s tool back on its rack."""
        self.require_tool(arm)
        self.tools.place(arm, self.rack_pose[arm])
        self.holding[arm] = False

    def check_reachable(self, arm: str, poses: np.ndarray) -> None:
        """Every pose in the allowed region is reachable by a directly driven tool."""

    def follow(self, arm: str, poses: np.ndarray) -> float:
        """Drive the tool through ``poses`` (k, 4), one per physics step; returns the largest
        horizontal tracking error seen (metres, sampled every 8 steps)."""
        if np.linalg.norm(self.tools.pose(arm)[:3] - poses[0][:3]) > 2e-3:
            first = poses[0].copy()  # not running on from where the tool is: from the air
            first[2] = max(float(first[2]), self._motion.hover_z_m)
            self.tools.place(arm, first)
        lag = 0.0
        for i, pose in enumerate(poses):
            self.tools.command(arm, pose)
            self._step(1)
            if i % 8 == 0:
                lag = max(lag, float(np.linalg.norm(self.tools.pose(arm)[:2] - pose[:2])))
        for _ in range(SETTLE_STEPS):  # the tool trails its target: let it arrive
            if np.linalg.norm(self.tools.pose(arm)[:3] - poses[-1][:3]) < ARRIVED_M:
                break
            self.tools.command(arm, poses[-1])
            self._step(1)
        return lag

    def park(self, arm: str) -> None:
        """Move the held tool (in the air) to its park pose."""
        self.tools.place(arm, self.park_pose[arm])
