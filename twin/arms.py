"""The ``arms`` mode: each T-tool is held by a UR3 whose joints follow analytic IK.

Placement: ``planner.cell_layout`` (the layout the robot config shares; its docstring gives
the assumption and the measured reach). Every stroke is checked by
``planner.feasibility.check_stroke`` (reach, joint limits and speeds, singularity margins,
link clearance to the cell and the other arm) before anything moves.

Motion: joint trajectories are planned completely before anything moves. The arm is played
back exactly (``resetJointState`` per physics step, like a servoJ stream on the real
controller); the held tool is a dynamic body driven every step to the pose the flange holds
it at (FK of the played joints) by the same force-limited constraint as ``kinematic`` mode,
so it meets the particles through real contacts and trails by the same few steps. (A
constraint between the flange link and the tool left the tool tilted by ~1.4 mrad, its tip
0.5-0.7 mm off the flange's pose: the solver's error between a 1 g link and the 250 g tool.)
The arm links do not collide with anything (the planner keeps them clear of the cell and of
each other); a particle a link touches is detected geometrically and counted in
``ArmRig.link_touches``. Moves through the air skip their physics steps once nothing on the
table can move (``ArmRig._play``).
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pybullet

from planner.cell_layout import CellLayout, default_layout
from planner.feasibility import StrokeCheck, cell_boxes, check_stroke
from planner.kinematics import VELOCITY_LIMIT_RADPS, fk_batch
from planner.reach import LINK_RADII_M, ArmModel, good_solutions
from twin.arm_view import arm_pixels_over_work_area, shades_area, surface_points
from twin.assets import urdf_path
from twin.errors import ToolStateError, UnreachablePose
from twin.tools import ARRIVED_M, SETTLE_STEPS, KinematicTools
from twin.visual_scene import _link_frames

FLANGE_LINK = 6
JOINTS = [0, 1, 2, 3, 4, 5]
"""The UR3's revolute joints in ur3.urdf."""
"""Link index of ``tool0`` in ur3.urdf."""
TRANSIT_Z_M = default_layout().transit_z_m
"""Tooltip height for moves through the air (above walls and particles)."""
FREE_MARGIN_M = 0.02
"""A move is in free space when the tooltip and every link capsule stay this far above the
highest particle and the gate walls' tops along it."""
VIEW_MARGIN_M = 0.01
"""A shape's projection within this of the work area counts as hiding it (``hides_view``)."""
__all__ = ["ArmKinematics", "ArmRig", "arm_pixels_over_work_area", "arms_reaching"]
SIDE_OUT_M = 0.035
"""How far beyond the table's side edge the tool waits between strokes (out of the view)."""
TOUCH_MARGIN_M = 0.05
"""Touches are counted only while a link's capsule comes this close to the highest particle's
top (a particle moves far less than this during one motion)."""
TOUCH_CHECK_STEPS = 8
"""Physics steps between two checks for particles touched by an arm's links (every 33 ms)."""
HOME_POSE = np.array([-0.08, 0.0, 0.10, 0.0])
"""The tool pose whose best-margin joint solution picks each arm's working IK branch."""


class ArmKinematics:
    """Tool-down IK for one arm in the table frame."""

    def __init__(self, arm: str, layout: CellLayout | None = None):
        self.layout = layout or default_layout()
        self.arm = arm
        self.model = ArmModel(self.layout.mount(arm), self.layout)
        self.kin = self.model.kin
        self.T_base_table = self.model.T_base_table

    def flange_target(self, pose: np.ndarray) -> np.ndarray:
        """``T_base_flange`` that puts the tooltip at ``pose`` (x, y, z, yaw), tool down."""
        return self.model.flange_target(pose)

    def tooltip(self, q: np.ndarray) -> np.ndarray:
        """Tooltip position (3,) in the table frame for joints q."""
        return self.model.tooltip(q)[:3, 3]

    def home(self) -> np.ndarray:
        """The working branch's joints at ``HOME_POSE`` (best singularity margins)."""
        sols = good_solutions(self.model, HOME_POSE)
        scores = [min(m.shoulder_m / 0.1, m.elbow, m.wrist) for m in map(self.model.margins, sols)]
        return sols[int(np.argmax(scores))]

    def park_joints(self, pose: np.ndarray, rack: np.ndarray) -> np.ndarray:
        """The joints holding the tool at the park ``pose`` from which the vertical descent
        to ``rack`` (a tool pose below it) stays clear of the singularities, keeping the
        links farthest from the table's centre line (y = 0), where the other arm works.

        Raises:
            UnreachablePose: no such joint solution.
        """
        best, best_y = None, -1.0
        for q0 in self.model.solutions(pose):
            q, ok = q0, self.model.margins(q0).ok()
            for z in np.linspace(pose[2], rack[2], 11)[1:]:
                q_next = self.model.nearest(np.array([rack[0], rack[1], z, rack[3]]), q)
                ok = ok and q_next is not None and self.model.margins(q_next).ok()
                ok = ok and float(np.max(np.abs(q_next - q))) < 0.3  # type: ignore[operator]
                if not ok:
                    break
                q = q_next  # type: ignore[assignment]
            y = float(np.min(np.abs(self.model.frames(q0)[2:6, 1])))
            if ok and y > best_y:
                best, best_y = q0, y
        if best is None:
            raise UnreachablePose(
                f"the {self.arm} arm cannot park at {pose.tolist()} over its rack"
            )
        return best

    def solve(self, pose: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """Joints nearest ``q_ref`` reaching ``pose``; raises ``UnreachablePose``."""
        q = self.model.nearest(pose, q_ref)
        if q is None:
            others = [
                a
                for a in self.layout.arms
                if a != self.arm and ArmKinematics(a, self.layout).reachable(pose)
            ]
            hint = f"; the {others[0]} arm can" if others else ""
            raise UnreachablePose(
                f"the {self.arm} arm cannot reach tool pose x={pose[0]:.3f}, y={pose[1]:.3f}, "
                f"z={pose[2]:.3f} m (base at {self.model.mount.base_xyz}, tool down){hint}"
            )
        return q

    def reachable(self, pose: np.ndarray) -> bool:
        """Whether a joint solution clearing the singularity margins reaches ``pose``."""
        return len(good_solutions(self.model, pose)) > 0

    def cartesian(self, poses: np.ndarray, q0: np.ndarray, stride: int = 4) -> np.ndarray:
        """Joint trajectory (k, 6) through tool poses (k, 4): IK every ``stride`` poses
        (continuing from the previous solution), joints interpolated in between."""
        idx = np.unique(np.r_[np.arange(0, len(poses), stride), len(poses) - 1])
        qs_arr, bad = self.model.nearest_path(poses[idx], q0)
        if qs_arr is None:  # say why, pose by pose (``solve`` raises with the reason)
            q = q0
            for i in idx[: bad + 1]:
                q = self.solve(poses[i], q)
            raise UnreachablePose(f"the {self.arm} arm cannot reach tool pose {poses[idx[bad]]}")
        out = np.empty((len(poses), 6))
        for j in range(6):
            out[:, j] = np.interp(np.arange(len(poses)), idx, qs_arr[:, j])
        return out


def arms_reaching(
    points: np.ndarray, heights: tuple[float, ...], layout: CellLayout | None = None
) -> tuple[str, ...]:
    """The arms that reach every tooltip position (n, 2) at every height, tool down."""
    layout = layout or default_layout()
    out = []
    for arm in layout.arms:
        kin = ArmKinematics(arm, layout)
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

    def __init__(self, client, world, config, step, idle=None, recording=None):
        self._c = client
        self._reset_joints = functools.partial(
            pybullet.resetJointStatesMultiDof, physicsClientId=client._client
        )  # one call per step for the six joints (6 resetJointState calls cost 8x more)
        self._step = step
        self._pose = client.getBasePositionAndOrientation  # bound once: hot loops
        self._velocity = client.getBaseVelocity
        self._idle = idle
        self._recording = recording or (lambda: False)
        self._settle_speed = config.physics.settle_speed_mps
        self._settle_every = max(
            1, int(round(config.physics.settle_check_s / config.physics.time_step_s))
        )
        self._clear_z = max(config.workspace.wall_height_m, 0.0) + FREE_MARGIN_M
        ws = config.workspace
        self._eye = np.array([*config.camera.centre_xy, config.camera.height_m])
        self._area = (ws.table_x[0], ws.box_x[1], ws.table_y[0], ws.table_y[1])
        self._side_x = (ws.table_x[0] - 0.04, ws.table_x[1] - 0.05)
        self._tool_len = ws.tool_length_m
        self._pr = config.workspace.particle_radius_m
        self.skipped_steps = 0
        self._shapes: dict[str, tuple] = {}  # visual shapes of each arm and its tool
        self._dt = config.physics.time_step_s
        self._force = config.physics.tool_max_force_n
        self._lower_mps = config.physics.lower_speed_mps
        self._world = world
        layout: CellLayout = config.cell_layout
        self.layout = layout
        self.tools = KinematicTools(client, world.tools, world.tool_com_m, self._force)
        self.kin = {arm: ArmKinematics(arm, layout) for arm in world.tools}
        self.boxes = cell_boxes(config.workspace, layout)
        self.holding = {arm: False for arm in world.tools}
        self.rack_pose = {
            m.arm: np.array([*m.rack_xy, 0.0, 0.0]) for m in layout.mounts if m.arm in world.tools
        }
        self.park_pose = {
            m.arm: np.array([*m.park_xy, layout.park_z_m, 0.0])
            for m in layout.mounts
            if m.arm in world.tools
        }
        self.link_touches: dict[str, set[int]] = {arm: set() for arm in world.tools}
        self._particles = {int(b) for b in world.particles}
        self._check_cache: dict[tuple, tuple[StrokeCheck, np.ndarray | None, int]] = {}
        self._last_plan: dict[str, tuple[StrokeCheck, np.ndarray | None, int]] = {}
        self.robots: dict[str, int] = {}
        self.q: dict[str, np.ndarray] = {}
        for arm in world.tools:
            mount = layout.mount(arm)
            quat = client.getQuaternionFromEuler(list(mount.base_rpy))
            rid = client.loadURDF(
                str(urdf_path("ur3")), list(mount.base_xyz), quat, useFixedBase=True
            )
            for link in range(-1, client.getNumJoints(rid)):
                client.setCollisionFilterGroupMask(rid, link, 0, 0)
            client.setJointMotorControlArray(  # hold still between two joint resets
                rid, JOINTS, client.VELOCITY_CONTROL, targetVelocities=[0.0] * 6, forces=[500.0] * 6
            )
            self.robots[arm] = rid
            self.tools.place(arm, self.rack_pose[arm])
        self.park_q = {
            arm: self.kin[arm].park_joints(self.park_pose[arm], self.rack_pose[arm])
            for arm in self.robots
        }
        for arm in self.robots:
            self._set_q(arm, self.park_q[arm])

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

    def follow(self, arm: str, poses: np.ndarray, hold_at: tuple[int, ...] = ()) -> float:
        """Execute the planned stroke; returns the largest tooltip tracking error (m). At
        the indices in ``hold_at`` (a stroke's touch-down and lift-off) and at the end the
        arm holds still, up to ``SETTLE_STEPS`` steps, until the tool trailing the flange
        has reached the pose (as ``KinematicRig.follow``), so no corner is cut."""
        transit, drop, stroke_q = self._plan
        holds = set(hold_at) | {len(stroke_q) - 1}
        stroke_q = self._pinned(arm, stroke_q, poses, holds, len(drop))
        self._play(arm, transit, free=True)
        self._play(arm, drop, free=True)
        lag = 0.0
        tips = self._tips(arm, stroke_q)
        near = self._near_particles(arm, stroke_q)
        for i, q in enumerate(stroke_q):
            self._set_q(arm, q, tips[i])
            self._step(1)
            if i % TOUCH_CHECK_STEPS == 0 and near[i]:
                self._count_touches(arm)
            if i % 8 == 0:
                lag = max(lag, float(np.linalg.norm(self.tools.pose(arm)[:2] - poses[i][:2])))
            if i in holds:
                for _ in range(SETTLE_STEPS):
                    if np.linalg.norm(self.tools.pose(arm)[:3] - poses[i][:3]) < ARRIVED_M:
                        break
                    self._step(1)
        return lag

    def _pinned(
        self, arm: str, stroke_q: np.ndarray, poses: np.ndarray, at: set[int], offset: int
    ) -> np.ndarray:
        """The planned stroke's joints with exact IK at the poses ``at`` too (the corners of
        touch-down and lift-off). The plan solved IK at every 4th pose of its path (the
        stroke starts at path index ``offset``) and interpolated the joints in between,
        which cuts a corner falling between two of them; here each such corner is solved
        and the joints between its two neighbouring solved poses are re-interpolated through
        it (a hat-shaped correction, zero at the neighbours)."""
        out = stroke_q.copy()
        n = len(out)
        model = self.kin[arm].model
        idx = np.arange(n)
        for h in sorted(i for i in at if 0 <= i < n and (i + offset) % 4 != 0):
            q_h = model.nearest(poses[h], out[h])
            if q_h is None or np.max(np.abs(q_h - out[h])) > 0.05:
                continue  # keep the checked plan (never seen: the same pose was solved)
            a = h - (h + offset) % 4
            b = a + 4
            hat = np.where(idx <= h, (idx - a) / (h - a), (b - idx) / (b - h))
            hat = np.clip(np.where((idx < max(a, 0)) | (idx > b), 0.0, hat), 0.0, 1.0)
            out += hat[:, None] * (q_h - out[h])[None, :]
        return out

    def park(self, arm: str) -> None:
        """Lift the held tool and move it out of the camera's view: in a straight line at
        transit height to just beyond the table's side edge on the arm's own side (the
        nearest such pose, ``side_pose``) when the arm and tool hide nothing there
        (``hides_view``), else to the park pose above the rack."""
        now = self.kin[arm].tooltip(self.q[arm])
        yaw = float(self.pose(arm)[3])
        lift = self._vertical(arm, now[:2], yaw, now[2], TRANSIT_Z_M, self.q[arm])
        self._play(arm, lift, free=True)
        side = self.transit_joints(arm, self.side_pose(arm))
        if side is not None and self.keeps_clear(arm, side) and not self.hides_view(arm, side[-1]):
            self._play(arm, side, free=True)
            return
        for leg in self.park_route(arm):
            self._play(arm, leg, free=True)

    def park_route(self, arm: str, q0: np.ndarray | None = None) -> list[np.ndarray]:
        """Joint trajectories from q0 (default: now; the tool lifted to ``TRANSIT_Z_M``) to
        the park joints that keep the tool clear of the table (``keeps_clear``): a straight
        line at transit height to the park pose, else through one of ``park_vias``, each
        followed by the joint move to ``park_q``; else that joint move alone, from transit
        height, through the working branch at ``HOME_POSE``, or from higher up. A joint move
        between IK branches can swing the tool far below the line between its ends: from
        over the table's right half the left arm's dipped to 2.5 cm and flung a candy off
        the table (test seed 1000, arms)."""
        q = self.q[arm] if q0 is None else np.asarray(q0, dtype=float)
        park_q = self.park_q[arm]
        for via in (None, *self.park_vias(arm)):
            legs: list[np.ndarray] = []
            at = q
            for target in ([] if via is None else [via]) + [self.park_pose[arm]]:
                line = self.transit_joints(arm, target, at)
                if line is None:
                    break
                legs.append(line)
                at = line[-1]
            else:
                move = joint_move(at, park_q, self._dt)
                if self.keeps_clear(arm, np.vstack([*legs, move])):
                    return [*legs, move]
        move = joint_move(q, park_q, self._dt)
        if self.keeps_clear(arm, move):
            return [move]
        home = self.kin[arm].home()  # change branch where the tool is high, then go on
        to_home = joint_move(q, home, self._dt)
        line = self.transit_joints(arm, self.park_pose[arm], home)
        if line is not None:
            legs = [to_home, line, joint_move(line[-1], park_q, self._dt)]
            if self.keeps_clear(arm, np.vstack(legs)):
                return legs
        tip = self.kin[arm].model.tooltip(q)
        xy, yaw = tip[:2, 3], float(np.arctan2(tip[1, 0], tip[0, 0]))
        for z in (0.2, 0.3):
            try:
                up = self._vertical(arm, xy, yaw, float(tip[2, 3]), z, q)
            except UnreachablePose:
                continue
            move = joint_move(up[-1], park_q, self._dt)
            if self.keeps_clear(arm, move):
                return [up, move]
        return [joint_move(q, park_q, self._dt)]  # nothing better: as before

    def park_vias(self, arm: str) -> tuple[np.ndarray, ...]:
        """Tool poses at transit height on ``arm``'s side of the table that ``park_route``
        may pass through on its way to the park pose."""
        px, py = self.park_pose[arm][:2]
        return tuple(
            np.array([x, f * py, TRANSIT_Z_M, 0.0])
            for x, f in ((-0.10, 0.5), (0.05, 0.5), (-0.25, 0.6), (-0.10, 0.0))
        )

    def clear_view(self) -> bool:
        """Move every arm that may hide part of the table or the box (``hides_view``) out
        of the view (``park``; an arm without its tool straight to its park joints), so the
        next image hides nothing; whether any arm moved. After every action the arms are
        already out of the view, so this normally moves nothing."""
        moved = False
        for arm in self.robots:
            if not self.hides_view(arm, self.q[arm]):
                continue
            moved = True
            if self.holding[arm]:
                self.park(arm)
            else:
                self._play(arm, joint_move(self.q[arm], self.park_q[arm], self._dt), free=True)
        return moved

    def side_pose(self, arm: str) -> np.ndarray:
        """The tool pose (4,) out of the view nearest the tool: at transit height,
        ``SIDE_OUT_M`` beyond the table's side edge on the arm's own side, the crossbar
        turned along that edge (heading +-pi/2, the one nearer the tool's)."""
        x, _, _, yaw = self._tips(arm, self.q[arm][None])[0]  # where the flange holds it
        sign = 1.0 if self.layout.mount(arm).base_xyz[1] > 0 else -1.0
        edge = self._area[3] if sign > 0 else -self._area[2]
        heading = min((np.pi / 2, -np.pi / 2), key=lambda h: abs(np.angle(np.exp(1j * (h - yaw)))))
        x = float(np.clip(x, *self._side_x))
        return np.array([x, sign * (edge + SIDE_OUT_M), TRANSIT_Z_M, heading])

    def hides_view(self, arm: str, q: np.ndarray) -> bool:
        """Whether ``arm`` at joints q, with its tool if it holds it, may hide part of the
        table or the box from the camera. The URDF's visual shapes of the arm's links (at q)
        and of the tool (where the flange holds it) are sampled on their surfaces (every
        ~5 mm along, 24 points around) and projected from the camera's optical centre onto
        the table plane; any point within 1 cm of the work area (table and box) counts.
        Nothing in the simulation changes (the joints are put back)."""
        rid, cid = self.robots[arm], self._c._client
        self._reset_joints(rid, JOINTS, [[v] for v in np.asarray(q, float).tolist()])
        try:
            frames = _link_frames(cid, rid)
        finally:
            self._reset_joints(rid, JOINTS, [[v] for v in self.q[arm].tolist()])
        if arm not in self._shapes:
            self._shapes[arm] = (
                pybullet.getVisualShapeData(rid, physicsClientId=cid),
                pybullet.getVisualShapeData(self._world.tools[arm], physicsClientId=cid),
            )
        pts = [surface_points(sh, *frames[sh[1]]) for sh in self._shapes[arm][0]]
        if self.holding[arm]:
            tip = self._tips(arm, np.asarray(q, float)[None])[0]
            c, s_ = np.cos(tip[3]), np.sin(tip[3])
            R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            pts += [surface_points(sh, R, tip[:3]) for sh in self._shapes[arm][1]]
        return shades_area(np.vstack(pts), self._eye, self._area, VIEW_MARGIN_M)

    def grasp(self, arm: str) -> None:
        """Fetch ``arm``'s tool from its rack (approach, attach, lift)."""
        if self.holding[arm]:
            raise ToolStateError(f"the {arm} arm already holds its tool")
        above, down = self._rack_legs(arm)
        self._play(arm, above, free=True)
        self._play(arm, down)
        self.holding[arm] = True
        self._play(arm, down[::-1])

    def release(self, arm: str) -> None:
        """Put ``arm``'s tool back on its rack and return above it."""
        self.require_tool(arm)
        above, down = self._rack_legs(arm)
        self._play(arm, above, free=True)
        self._play(arm, down)
        self.holding[arm] = False
        self.tools.place(arm, self.rack_pose[arm])
        self._play(arm, down[::-1])

    # -- internals --------------------------------------------------------------------------
    def _set_q(self, arm: str, q: np.ndarray, tip: np.ndarray | None = None) -> None:
        """Put the arm at q (at rest; its joint motors hold it still until the next
        command); a held tool is driven to the flange's tool pose (``tip``, (4,), by FK when
        None)."""
        self._reset_joints(self.robots[arm], JOINTS, [[v] for v in q.tolist()])
        if self.holding[arm]:
            self.tools.command(arm, self._tips(arm, q[None])[0] if tip is None else tip)
        self.q[arm] = np.array(q, dtype=float)

    def _play(self, arm: str, traj: np.ndarray, free: bool = False) -> None:
        """Play a joint trajectory, one row per physics step. A ``free`` move (through the
        air) is simulated until the particles are at rest; its remaining steps then only
        advance the clock (nothing on the table can move: no particle moves, and the tool and
        links stay ``FREE_MARGIN_M`` above every particle and wall), and the held tool is put
        on the flange at the end, where its constraint holds it."""
        tips = self._tips(arm, traj) if self.holding[arm] else [None] * len(traj)
        near = self._near_particles(arm, traj)
        for i, q in enumerate(traj):
            check = free and self._idle is not None and i % self._settle_every == 0
            if check and self._at_rest() and self._clears(arm, traj[i:]):
                self._fast_forward(arm, traj[i:])
                return
            self._set_q(arm, q, tips[i])
            self._step(1)
            if i % TOUCH_CHECK_STEPS == 0 and near[i]:
                self._count_touches(arm)

    def _at_rest(self) -> bool:
        """Whether every particle still in the cell (not fallen below the box floor) moves
        slower than the settling speed."""
        velocity, pose = self._velocity, self._pose
        limit = self._settle_speed**2
        for body in self._particles:
            v = velocity(body)[0]
            fast = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] > limit
            if fast and pose(body)[0][2] > -0.2:
                return False
        return True

    def _particle_top(self) -> float:
        """Height of the highest particle centre (table frame, metres; 0 without particles)."""
        pose = self._pose
        return max((pose(b)[0][2] for b in self._particles), default=0.0)

    def _near_particles(self, arm: str, traj: np.ndarray) -> np.ndarray:
        """(k,) whether a link of ``arm`` comes within ``TOUCH_MARGIN_M`` of the height of
        the highest particle at each row of ``traj``: only there can a link touch one, so
        only there are touches counted (``_count_touches``)."""
        if len(traj) == 0:
            return np.zeros(0, dtype=bool)
        top = self._particle_top()
        frames = self.kin[arm].model.frames_many(traj)
        low = np.minimum(frames[:, :-1, 2], frames[:, 1:, 2]) - np.asarray(LINK_RADII_M)
        return np.min(low, axis=1) < top + self._pr + TOUCH_MARGIN_M

    def _clears(self, arm: str, traj: np.ndarray) -> bool:
        """Whether the tooltip and every link capsule of ``arm`` along ``traj`` (and of the
        other arms where they are) stay ``FREE_MARGIN_M`` above the highest particle and the
        walls (then no particle can be touched by them)."""
        top = self._particle_top()
        floor = max(self._clear_z, top + self._pr + FREE_MARGIN_M)
        model = self.kin[arm].model
        frames = model.frames_many(traj)  # (k, 7, 3)
        low = np.minimum(frames[:, 1:-1, 2], frames[:, 2:, 2]) - np.asarray(LINK_RADII_M[1:])
        tip = model.tooltips_z(traj)
        return bool(np.min(low) > floor and np.min(tip) > floor)

    def _fast_forward(self, arm: str, traj: np.ndarray) -> None:
        """Advance the clock over ``traj`` without physics steps (see ``_play``)."""
        assert self._idle is not None
        if self._recording():  # the video shows the arm moving
            for q in traj:
                self._set_q(arm, q)
                self._idle(1)
        else:
            self._idle(len(traj))
        self._set_q(arm, traj[-1])
        self.skipped_steps += len(traj)
        if self.holding[arm]:
            self._carry(arm)

    def _carry(self, arm: str) -> None:
        """Put ``arm``'s held tool where the flange holds it (at rest)."""
        self.tools.place(arm, self._tips(arm, self.q[arm][None])[0])

    def _tips(self, arm: str, q: np.ndarray) -> np.ndarray:
        """Tool poses (k, 4) ``(x, y, z, yaw)`` the flange holds at joints q (k, 6)."""
        model = self.kin[arm].model
        T = model.T_table_base @ fk_batch(model.kin, q) @ model.T_flange_tip
        return np.column_stack([T[:, :3, 3], np.arctan2(T[:, 1, 0], T[:, 0, 0])])

    def _count_touches(self, arm: str) -> None:
        """Record the particles any link of ``arm``'s UR3 (not the tool) touches now."""
        rid = self.robots[arm]
        for link in range(-1, FLANGE_LINK):
            lo, hi = self._c.getAABB(rid, link)
            near = self._c.getOverlappingObjects(lo, hi) or ()
            for body, _ in near:
                if body in self._particles and self._c.getClosestPoints(
                    rid, body, 0.0, linkIndexA=link
                ):
                    self.link_touches[arm].add(int(body))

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
        above = joint_move(self.q[arm], self.park_q[arm], self._dt)
        down = self._vertical(arm, rack[:2], rack[3], TRANSIT_Z_M, rack[2], above[-1])
        return above, down

    def other_capsules(self, arm: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The link capsules of the arm that is not ``arm``, at its current joints."""
        others = [a for a in self.kin if a != arm]
        if not others:
            return None
        return self.kin[others[0]].model.capsules(self.q[others[0]])

    def stroke_check(self, arm: str, poses: np.ndarray) -> StrokeCheck:
        """``planner.feasibility`` verdict on ``arm`` executing the stroke ``poses`` (k, 4),
        one per physics step, from above its first pose (after the transit)."""
        start = poses[0]
        model = self.kin[arm].model
        other = self.other_capsules(arm)
        if np.linalg.norm(self.kin[arm].tooltip(self.q[arm])[:3] - start[:3]) < 2e-3:
            # the tool is already there (a stroke that runs on from the last): no transit
            times = np.arange(len(poses)) * self._dt
            check = check_stroke(model, poses, times, self.q[arm], self.boxes, other)
            self._last_plan[arm] = (check, np.zeros((0, 6)), 0)
            return check
        above = np.array([start[0], start[1], TRANSIT_Z_M, start[3]])
        starts = good_solutions(model, above)
        if len(starts) == 0:
            return StrokeCheck(
                arm,
                False,
                f"the {arm} arm cannot reach tool pose x={above[0]:.3f}, y={above[1]:.3f}, "
                f"z={above[2]:.3f} m (tool down, clear of singularities)",
                None,
            )
        drop = self._vertical_poses(start, start[2])
        lift = self._vertical_poses(poses[-1], TRANSIT_Z_M, z0=poses[-1][2])
        path = np.vstack([drop, poses, lift])
        times = np.arange(len(path)) * self._dt
        key = (arm, path.tobytes(), self.q[arm].tobytes(), other[0].tobytes() if other else b"")
        if key in self._check_cache:
            self._last_plan[arm] = self._check_cache[key]
            return self._check_cache[key][0]
        transits: list[np.ndarray] = []
        line = self.transit_joints(arm, above)
        if line is not None:
            transits.append(line)
        for q_above in starts:  # other IK branches, reached by a joint move kept off the table
            q_above = q_above.copy()
            q_above[5] = (q_above[5] + np.pi) % (2 * np.pi) - np.pi
            move = joint_move(self.q[arm], q_above, self._dt)
            if self.keeps_clear(arm, move):
                transits.append(move)
        coarse = max(4, len(path) // 16)
        ranked: list[tuple[float, int]] = []
        first: StrokeCheck | None = None
        for i, transit in enumerate(transits):  # rank the branches on a coarse pass
            rough = check_stroke(model, path, times, transit[-1], self.boxes, other, stride=coarse)
            first = first or rough
            if rough.q is not None:
                ranked.append((rough.score if rough.feasible else -1.0, i))
        best: StrokeCheck = first or StrokeCheck(
            arm, False, f"the {arm} arm has no safe transit to above the stroke's start", None
        )
        best_transit = None
        for _, i in sorted(ranked, key=lambda t: -t[0])[:3]:
            check = check_stroke(model, path, times, transits[i][-1], self.boxes, other)
            if check.feasible or best.q is None:
                best, best_transit = check, transits[i]
            if check.feasible:
                break
        if best_transit is None and best.feasible:
            # only the coarse pass passed: no branch survives the full check, so the stroke
            # has no plan (a coarse verdict alone once reached execution without a transit)
            best = replace(
                best,
                feasible=False,
                reason=f"the {arm} arm has no joint branch that passes the full stroke check",
                score=0.0,
            )
        if len(self._check_cache) > 8:
            self._check_cache.clear()
        self._check_cache[key] = self._last_plan[arm] = (best, best_transit, len(drop))
        return best

    def transit_joints(
        self, arm: str, target: np.ndarray, q0: np.ndarray | None = None
    ) -> np.ndarray | None:
        """Joints, one row per physics step, moving the tool from where it is (at joints q0,
        default now) up to ``TRANSIT_Z_M`` and in a straight line at that height to the tool
        pose ``target`` (heading turned on the way), continuing the current IK branch; timed
        so that no joint exceeds half its speed limit and the tool 0.25 m/s. None when the
        line leaves reach."""
        model = self.kin[arm].model
        q_start = self.q[arm] if q0 is None else np.asarray(q0, dtype=float)
        T = model.tooltip(q_start)
        now = np.array([T[0, 3], T[1, 3], max(T[2, 3], TRANSIT_Z_M)])
        yaw0 = float(np.arctan2(T[1, 0], T[0, 0]))
        dyaw = (float(target[3]) - yaw0 + np.pi) % (2 * np.pi) - np.pi
        dist = float(np.linalg.norm(target[:2] - now[:2]))
        n = max(2, int(np.ceil(max(dist / 0.005, abs(dyaw) / 0.05))) + 1)
        s = np.linspace(0, 1, n)
        poses = np.column_stack(
            [
                now[0] + s * (target[0] - now[0]),
                now[1] + s * (target[1] - now[1]),
                now[2] + s * (target[2] - now[2]),
                yaw0 + s * dyaw,
            ]
        )
        path, _ = model.nearest_path(poses, q_start)
        if path is None or not np.all(model.margins_ok(path)):
            return None
        q_arr = np.vstack([q_start, path])
        seg = np.max(np.abs(np.diff(q_arr, axis=0)) / (0.5 * VELOCITY_LIMIT_RADPS), axis=1)
        seg = np.maximum(seg, np.r_[0.0, np.full(n - 1, dist / max(n - 1, 1) / 0.25)])
        t = np.r_[0.0, np.cumsum(seg)]
        steps = np.arange(1, max(1, int(np.ceil(t[-1] / self._dt))) + 1) * self._dt
        out = np.empty((len(steps), 6))
        for j in range(6):
            out[:, j] = np.interp(steps, t, q_arr[:, j])
        return out

    def keeps_clear(self, arm: str, traj: np.ndarray, z_min: float = 0.06) -> bool:
        """Whether the tooltip stays above ``z_min`` wherever it is over the table or the
        box (3 cm margin) along the joint trajectory ``traj``."""
        qs = np.asarray(traj, dtype=float)[:: max(1, len(traj) // 40)]
        if len(qs) == 0:
            return True
        p = self._tips(arm, qs)  # (k, 4): FK of every sampled row at once
        over = (p[:, 0] > -0.39) & (p[:, 0] < 0.39) & (p[:, 1] > -0.31) & (p[:, 1] < 0.31)
        return not bool(np.any(over & (p[:, 2] < z_min)))

    def _vertical_poses(self, at: np.ndarray, z1: float, z0: float = TRANSIT_Z_M) -> np.ndarray:
        """Tool poses (k, 4), one per physics step, moving vertically at the lowering speed
        from height z0 to z1 over ``at``'s (x, y) with its heading (excluding z0)."""
        k = max(1, int(np.ceil(abs(z1 - z0) / (self._lower_mps * self._dt))))
        z = z0 + (z1 - z0) * np.arange(1, k + 1) / k
        return np.column_stack([np.tile(at[:2], (k, 1)), z, np.full(k, at[3])])

    def _plan_stroke(
        self, arm: str, poses: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint trajectories of the transit to above ``poses[0]``, of the drop from there and
        of the stroke, checked by ``stroke_check``. The transit goes to the working branch's joints
        with wrist 3 within +-pi of zero (the tool only spins about its own axis), so the
        stroke's heading changes cannot run it into its +-2 pi limit, where the nearest IK
        solution would jump to another branch. Raises ``UnreachablePose`` with the reason."""
        check = self.stroke_check(arm, poses)
        if not check.feasible or check.q is None:
            raise UnreachablePose(str(check.reason))
        q = check.q
        _, transit, k = self._last_plan[arm]  # q = [drop (k), stroke, lift]
        if transit is None:
            raise UnreachablePose(f"the {arm} arm has no transit to above the stroke's start")
        return transit, q[:k], q[k : k + len(poses)]
