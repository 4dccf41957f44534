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
each other) and each UR3 multibody sleeps in Bullet (``ARM_ASLEEP``: no dynamics, motors or
bounding-box updates per step; a joint reset still places its links); a particle a link
touches is detected geometrically and counted in ``ArmRig.link_touches``. Moves through the
air, and the legs down to a rack and up, skip their physics steps once nothing on the table
can move (``ArmRig._play``): the candies rest (by the settling rule of
``HerdingCell._settle``) and the tool and links stay clear of them and of the walls (at a
rack: no candy within the tool's reach).
"""

from __future__ import annotations

import functools

import numpy as np
import pybullet

from planner.cell_layout import CellLayout
from planner.feasibility import StrokeCheck, cell_boxes
from planner.kinematics import fk_batch
from planner.reach import LINK_RADII_M
from twin.arm_kinematics import (
    FLANGE_LINK,
    HOME_POSE,
    JOINTS,
    TRANSIT_Z_M,
    ArmKinematics,
    arms_reaching,
    check_speed,
    joint_move,
)
from twin.arm_planning import ArmPlanning
from twin.arm_view import (
    SIDE_OUT_M,
    VIEW_MARGIN_M,
    ArmViewing,
    arm_pixels_over_work_area,
)
from twin.assets import urdf_path
from twin.errors import ToolStateError
from twin.tools import ARRIVED_M, SETTLE_STEPS, KinematicTools

FREE_MARGIN_M = 0.02
"""A move is in free space when the tooltip and every link capsule stay this far above the
highest particle and the gate walls' tops along it."""
__all__ = [
    "FLANGE_LINK",
    "HOME_POSE",
    "JOINTS",
    "SIDE_OUT_M",
    "TRANSIT_Z_M",
    "VIEW_MARGIN_M",
    "ArmKinematics",
    "ArmRig",
    "arm_pixels_over_work_area",
    "arms_reaching",
    "check_speed",
    "joint_move",
]
FLOOR_TOLERANCE_M = 1e-4
"""How far below its floor (``ArmRig._floor``) a free move may still count as clear (FK
rounding of a tooltip put exactly at the margin, e.g. hovering 2 cm above a wall's top)."""
RACK_CLEAR_M = 0.02
"""A move at the rack skips its steps once the particles rest only if every particle lies
this far beyond the tool's reach (half its length) from the rack, horizontally."""
TOUCH_MARGIN_M = 0.05
"""Touches are counted only while a link's capsule comes this close to the highest particle's
top (a particle moves far less than this during one motion)."""
TOUCH_CHECK_STEPS = 8
"""Physics steps between two checks for particles touched by an arm's links (every 33 ms)."""
ARM_ASLEEP = pybullet.ACTIVATION_STATE_ENABLE_SLEEPING | pybullet.ACTIVATION_STATE_SLEEP
"""Activation state of each UR3 multibody: it may sleep, and sleeps now (``ArmRig``)."""


class ArmRig(ArmPlanning, ArmViewing):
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
        self._particle_ids = np.asarray(world.particles, dtype=int)
        self.frozen: np.ndarray | None = None
        """(n,) the cell's dormant particles (``Dormancy.frozen``, shared), or None: a frozen
        particle is static with zero velocity, so ``_at_rest`` does not read it."""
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
            client.setJointMotorControlArray(  # hold still until asleep (the first step)
                rid, JOINTS, client.VELOCITY_CONTROL, targetVelocities=[0.0] * 6, forces=[500.0] * 6
            )
            self.robots[arm] = rid
            self.tools.place(arm, self.rack_pose[arm])
            # Asleep for good: Bullet then skips the multibody's dynamics, its joint motors
            # and its links' bounding-box updates (a settled 140-candy cell steps in ~17 us
            # against ~38 us with both arms awake); the arm only ever moves by joint resets,
            # which still place its links (poses, AABBs, closest points) exactly.
            client.changeDynamics(rid, -1, activationState=ARM_ASLEEP)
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

    def grasp(self, arm: str) -> None:
        """Fetch ``arm``'s tool from its rack (approach, attach, lift)."""
        if self.holding[arm]:
            raise ToolStateError(f"the {arm} arm already holds its tool")
        above, down = self._rack_legs(arm)
        self._play(arm, above, free=True)
        self._play(arm, down, at_rack=True)
        self.holding[arm] = True
        self._play(arm, down[::-1], at_rack=True)

    def release(self, arm: str) -> None:
        """Put ``arm``'s tool back on its rack and return above it."""
        self.require_tool(arm)
        above, down = self._rack_legs(arm)
        self._play(arm, above, free=True)
        self._play(arm, down, at_rack=True)
        self.holding[arm] = False
        self.tools.place(arm, self.rack_pose[arm])
        self._play(arm, down[::-1], at_rack=True)

    # -- internals --------------------------------------------------------------------------
    def _set_q(self, arm: str, q: np.ndarray, tip: np.ndarray | None = None) -> None:
        """Put the arm at q (at rest; its joint motors hold it still until the next
        command); a held tool is driven to the flange's tool pose (``tip``, (4,), by FK when
        None)."""
        self._reset_joints(self.robots[arm], JOINTS, [[v] for v in q.tolist()])
        if self.holding[arm]:
            self.tools.command(arm, self._tips(arm, q[None])[0] if tip is None else tip)
        self.q[arm] = np.array(q, dtype=float)

    def _play(self, arm: str, traj: np.ndarray, free: bool = False, at_rack: bool = False) -> None:
        """Play a joint trajectory, one row per physics step. A ``free`` move (through the
        air) is simulated until the particles are at rest (``_resting``); its remaining steps
        then only advance the clock (nothing on the table can move: no particle moves, and
        the tool and links stay ``FREE_MARGIN_M`` above every particle and wall), and the
        held tool is put on the flange at the end, where its constraint holds it. A move
        ``at_rack`` (down to the arm's rack and up, beside the table) is treated so once the
        particles rest if none lies within ``RACK_CLEAR_M`` (plus the tool's half length
        and a particle's radius) of the rack, horizontally: the tool and the links there
        cannot touch one (the links are 15 cm and more above the table)."""
        tips = self._tips(arm, traj) if self.holding[arm] else [None] * len(traj)
        near = self._near_particles(arm, traj)
        lowest: np.ndarray | None = None  # (k,) lowest point from each row on (suffix minima)
        before: np.ndarray | None = None  # particle centres at the last rest check
        for i, q in enumerate(traj):
            check = (free or at_rack) and self._idle is not None and i % self._settle_every == 0
            if check:
                rest, before = self._resting(before)
                if rest and at_rack:
                    if self._rack_clear(arm, before):
                        self._fast_forward(arm, traj[i:])
                        return
                elif rest:
                    if lowest is None:  # FK of the whole move once, not of its rest every check
                        gap = self._lowest(arm, traj) - self._floor(arm, traj)
                        lowest = np.minimum.accumulate(gap[::-1])[::-1]
                    if lowest[i] > -FLOOR_TOLERANCE_M:
                        self._fast_forward(arm, traj[i:])
                        return
            self._set_q(arm, q, tips[i])
            self._step(1)
            if i % TOUCH_CHECK_STEPS == 0 and near[i]:
                self._count_touches(arm)

    def _resting(self, before: np.ndarray | None) -> tuple[bool, np.ndarray]:
        """(whether the particles rest, their centres now (n, 3)) at a check of ``_play``,
        ``before`` the centres at its previous check (None at the first). At the first, by
        velocity (``_at_rest``); at the next, as ``HerdingCell._settle`` tells rest: every
        particle still in the cell (above the box floor) that is not frozen moved slower
        than the settling speed since the previous check, so solver jitter of a candy
        pressed by the lowered tool does not count."""
        if before is None:
            pose = self._pose
            return self._at_rest(), np.array([pose(b)[0] for b in self._particle_ids.tolist()])
        awake = slice(None) if self.frozen is None else ~self.frozen
        ids = self._particle_ids[awake]
        pose = self._pose
        now = np.array([pose(b)[0] for b in ids.tolist()]).reshape(-1, 3)
        moved = np.linalg.norm(now - before[awake], axis=1)[now[:, 2] > -0.2]
        before = before.copy()
        before[awake] = now
        speed = float(moved.max(initial=0.0)) / (self._settle_every * self._dt)
        return speed < self._settle_speed, before

    def _rack_clear(self, arm: str, centres: np.ndarray) -> bool:
        """Whether no particle centre (n, 3) lies within ``RACK_CLEAR_M`` plus the tool's
        half length and a particle's radius of ``arm``'s rack, horizontally."""
        if len(centres) == 0:
            return True
        gap = np.linalg.norm(centres[:, :2] - self.rack_pose[arm][:2], axis=1)
        return bool(np.min(gap) > RACK_CLEAR_M + self._tool_len / 2 + self._pr)

    def _at_rest(self) -> bool:
        """Whether every particle still in the cell (not fallen below the box floor) moves
        slower than the settling speed."""
        velocity, pose = self._velocity, self._pose
        limit = self._settle_speed**2
        ids = self._particle_ids if self.frozen is None else self._particle_ids[~self.frozen]
        for body in ids.tolist():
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
        return self._above_floor(float(np.min(self._lowest(arm, traj))))

    def _lowest(self, arm: str, traj: np.ndarray) -> np.ndarray:
        """(k,) height of the lowest point of ``arm``'s link capsules (beyond the base) and
        tooltip at each row of ``traj`` (table frame, metres)."""
        model = self.kin[arm].model
        frames = model.frames_many(traj)  # (k, 7, 3)
        low = np.minimum(frames[:, 1:-1, 2], frames[:, 2:, 2]) - np.asarray(LINK_RADII_M[1:])
        return np.minimum(np.min(low, axis=1), model.tooltips_z(traj))

    def _above_floor(self, z: float) -> bool:
        """Whether height z is ``FREE_MARGIN_M`` above the highest particle's top and the
        walls (``_clears``)."""
        top = self._particle_top()
        return z > max(self._clear_z, top + self._pr + FREE_MARGIN_M)

    def _floor(self, arm: str, traj: np.ndarray) -> np.ndarray:
        """(k,) the height the lowest point of ``arm``'s tool and links must clear at each row
        of ``traj`` for a free move to skip its steps: ``FREE_MARGIN_M`` above the highest
        particle's top, and above the gate walls' tops too where the tooltip comes within
        the tool's half length plus ``FREE_MARGIN_M`` of a wall, horizontally (the links,
        15 cm and more above the tooltip, pass high over the walls)."""
        tips = self._tips(arm, traj)[:, :2]
        floor = np.full(len(tips), self._particle_top() + self._pr + FREE_MARGIN_M)
        reach = self._tool_len / 2 + FREE_MARGIN_M
        for box in self.boxes:
            if box.name != "a gate wall":
                continue
            lo, hi = np.asarray(box.lo[:2]), np.asarray(box.hi[:2])
            off = np.maximum(np.maximum(lo - tips, 0.0), np.maximum(tips - hi, 0.0))
            near = np.linalg.norm(off, axis=1) < reach
            floor = np.where(near, np.maximum(floor, self._clear_z), floor)
        return floor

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
