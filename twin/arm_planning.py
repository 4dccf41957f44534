# mypy: disable-error-code="attr-defined"
# (a mixin: the state its methods read is set in ArmRig (twin.arms)'s __init__)
"""The trajectory planning half of ``twin.arms.ArmRig``: stroke checks, transits, parks.

``ArmPlanning`` is a mixin of ``ArmRig`` (moved from ``twin.arms``): it plans joint
trajectories (one row per physics step) from the rig's state (``kin``, ``q``, ``boxes``,
``park_q``, ``park_pose``, ``rack_pose``, the physics time step and lowering speed) and
moves nothing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.feasibility import PathSolutions, StrokeCheck, check_stroke
from planner.kinematics import VELOCITY_LIMIT_RADPS
from planner.reach import good_solutions
from twin.arm_kinematics import TRANSIT_Z_M, check_speed, joint_move
from twin.errors import UnreachablePose

CHECK_CACHE_SIZE = 32
"""Stroke checks ``ArmPlanning.stroke_check`` keeps (a dropped one is planned again)."""


class ArmPlanning:
    """Planning methods of ``ArmRig`` (see ``twin.arms``)."""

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
        near = other[0].tobytes() if other else b""
        if np.linalg.norm(self.kin[arm].tooltip(self.q[arm])[:3] - start[:3]) < 2e-3:
            # the tool is already there (a stroke that runs on from the last): no transit
            key: tuple[object, ...] = (arm, b"on", poses.tobytes(), self.q[arm].tobytes(), near)
            if key not in self._check_cache:
                times = np.arange(len(poses)) * self._dt
                check = check_stroke(model, poses, times, self.q[arm], self.boxes, other)
                self._remember(key, (check, np.zeros((0, 6)), 0))
            self._last_plan[arm] = self._check_cache[key]
            return self._last_plan[arm][0]
        above = np.array([start[0], start[1], TRANSIT_Z_M, start[3]])
        drop = self._vertical_poses(start, start[2])
        lift = self._vertical_poses(poses[-1], TRANSIT_Z_M, z0=poses[-1][2])
        path = np.vstack([drop, poses, lift])
        times = np.arange(len(path)) * self._dt
        key = (arm, path.tobytes(), self.q[arm].tobytes(), near)
        if key in self._check_cache:  # the same check (e.g. scored, then executed)
            self._last_plan[arm] = self._check_cache[key]
            return self._check_cache[key][0]
        starts = good_solutions(model, above)
        if len(starts) == 0:
            return StrokeCheck(
                arm,
                False,
                f"the {arm} arm cannot reach tool pose x={above[0]:.3f}, y={above[1]:.3f}, "
                f"z={above[2]:.3f} m (tool down, clear of singularities)",
                None,
            )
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
        solved: PathSolutions = {}  # the path's IK, the same from every branch's start
        for i, transit in enumerate(transits):  # rank the branches on a coarse pass
            rough = check_stroke(  # only the first's details are ever read (``best``)
                model,
                path,
                times,
                transit[-1],
                self.boxes,
                other,
                stride=coarse,
                solved=solved,
                detail=i == 0,
            )
            first = first or rough
            if rough.q is not None:
                ranked.append((rough.score if rough.feasible else -1.0, i))
        best: StrokeCheck = first or StrokeCheck(
            arm, False, f"the {arm} arm has no safe transit to above the stroke's start", None
        )
        best_transit = None
        for _, i in sorted(ranked, key=lambda t: -t[0])[:3]:
            check = check_stroke(
                model, path, times, transits[i][-1], self.boxes, other, solved=solved
            )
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
        self._remember(key, (best, best_transit, len(drop)))
        self._last_plan[arm] = self._check_cache[key]
        return best

    def _remember(self, key: tuple, plan: tuple[StrokeCheck, np.ndarray | None, int]) -> None:
        """Keep a stroke check's plan for ``key`` (arm, path, its joints and the other arm's
        at the check), the oldest of ``CHECK_CACHE_SIZE`` dropped: a check depends on nothing
        else, so the same key gets the same plan (the loop scores both arms' strokes, then
        the cell checks the chosen one again before it moves)."""
        while len(self._check_cache) >= CHECK_CACHE_SIZE:
            del self._check_cache[next(iter(self._check_cache))]
        self._check_cache[key] = plan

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
