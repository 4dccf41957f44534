"""The two UR3s (planner.cell_layout mounts): every work-area point reachable by an arm,
IK within 1 mm on the URDF, limits respected, unreachable requests rejected, arms mode
behaving like kinematic mode, parked arms out of the camera view, link touches counted."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from planner.cell_layout import default_layout
from planner.kinematics import JOINT_LIMIT_RAD
from planner.tasks.actions import Grasp, Herd, Push, Release
from planner.workspace import default_workspace
from twin.arms import TRANSIT_Z_M, ArmKinematics, joint_move
from twin.assets import urdf_path
from twin.errors import NotReset, UnknownAction, UnreachablePose
from twin.physics import PhysicsSettings

WS = default_workspace()
LAYOUT = default_layout()
BASE_XYZ = {m.arm: m.base_xyz for m in LAYOUT.mounts}
T_TIP_FLANGE = LAYOUT.T_tip_flange
FAR_RIGHT_CORNER = np.array([[0.15, -0.25], [0.17, -0.26]])  # beyond the left arm's reach
WORK_Z = 0.002


def work_area_grid(step: float = 0.02) -> np.ndarray:
    """The table top within 2 cm of its edges, and the gate entry (table frame)."""
    xs = np.arange(WS.table_x[0] + 0.02, WS.gate_x - 0.02 + 1e-9, step)
    ys = np.arange(WS.table_y[0] + 0.02, WS.table_y[1] - 0.02 + 1e-9, step)
    table = np.array([(x, y) for x in xs for y in ys])
    gate = np.array([(x, y) for x in (WS.gate_x, WS.gate_x + 0.02) for y in (-0.05, 0, 0.05)])
    return np.vstack([table, gate])


def test_every_work_area_point_is_reachable_by_one_arm():
    kin = {arm: ArmKinematics(arm) for arm in BASE_XYZ}
    missing = []
    for x, y in work_area_grid():
        for z in (WORK_Z, TRANSIT_Z_M):
            if not any(k.reachable(np.array([x, y, z, 0.3])) for k in kin.values()):
                missing.append((x, y, z))
    assert missing == []


@pytest.fixture(scope="module")
def urdf_arms():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    robots = {
        arm: c.loadURDF(
            str(urdf_path("ur3")),
            BASE_XYZ[arm],
            c.getQuaternionFromEuler(list(LAYOUT.mount(arm).base_rpy)),
            useFixedBase=True,
        )
        for arm in BASE_XYZ
    }
    yield c, robots
    c.disconnect()


def test_ik_reaches_tool_targets_within_1mm_on_the_urdf(urdf_arms):
    c, robots = urdf_arms
    kin = {arm: ArmKinematics(arm) for arm in BASE_XYZ}
    rng = np.random.default_rng(0)
    grid = work_area_grid(0.04)
    tip_in_flange = np.linalg.inv(T_TIP_FLANGE)
    checked = 0
    for x, y in grid:
        yaw = rng.uniform(-np.pi, np.pi)
        pose = np.array([x, y, WORK_Z, yaw])
        for arm, k in kin.items():
            if not k.reachable(pose):
                continue
            q = k.solve(pose, k.home())
            assert np.all(np.abs(q) <= JOINT_LIMIT_RAD)
            for j in range(6):
                c.resetJointState(robots[arm], j, float(q[j]))
            st = c.getLinkState(robots[arm], 6, computeForwardKinematics=True)
            T = np.eye(4)
            T[:3, :3] = np.array(c.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            T[:3, 3] = st[4]
            tip = T @ tip_in_flange
            assert np.linalg.norm(tip[:3, 3] - pose[:3]) < 1e-3
            assert tip[2, 2] == pytest.approx(1.0, abs=1e-6)  # tool axis vertical
            heading = np.arctan2(tip[1, 0], tip[0, 0])
            assert abs((heading - yaw + np.pi) % (2 * np.pi) - np.pi) < 1e-3
            checked += 1
    assert checked > 0.9 * len(grid)


def test_far_pose_is_unreachable():
    with pytest.raises(UnreachablePose, match="cannot reach"):
        ArmKinematics("left").solve(np.array([1.5, 0.0, 0.0, 0.0]), np.zeros(6))


def test_reachable_arms_names_the_arm_that_can(make_cell):
    cell = make_cell()
    assert cell.reachable_arms(FAR_RIGHT_CORNER) == ("right",)
    assert set(cell.reachable_arms(np.array([[-0.08, 0.0], [0.0, 0.0]]))) <= {"left", "right"}


def test_arms_mode_rejects_unreachable_stroke_unchanged(make_cell, state_of):
    cell = make_cell(mode="arms")
    cell.reset(seed=0)
    cell.step(Grasp("left"))
    before, t0 = state_of(cell), cell.sim_time_s
    q0 = {arm: cell._rig.q[arm].copy() for arm in BASE_XYZ}
    with pytest.raises(UnreachablePose, match="left arm cannot reach"):
        cell.step(Herd("left", FAR_RIGHT_CORNER))
    np.testing.assert_array_equal(state_of(cell), before)
    assert cell.sim_time_s == t0
    for arm in BASE_XYZ:
        np.testing.assert_array_equal(cell._rig.q[arm], q0[arm])


def test_stroke_refusal_says_why_and_moves_nothing(make_cell, state_of):
    near_left_base = FAR_RIGHT_CORNER
    off_table = np.array([[0.0, 0.0], [0.0, 0.5]])
    arms = make_cell(mode="arms")
    arms.reset(seed=0)
    before = state_of(arms)
    assert "left arm cannot reach" in arms.stroke_refusal(Herd("left", near_left_base))
    assert arms.stroke_refusal(Herd("right", near_left_base)) is None  # no tool held: still planned
    assert "leaves the table" in arms.stroke_refusal(Push("right", off_table))
    np.testing.assert_array_equal(state_of(arms), before)
    kinematic = make_cell()
    kinematic.reset(seed=0)
    assert kinematic.stroke_refusal(Herd("left", near_left_base)) is None
    assert "leaves the table" in kinematic.stroke_refusal(Push("left", off_table))


def test_stroke_refusal_rejects_hostile_input(make_cell):
    cell = make_cell(mode="arms")
    with pytest.raises(NotReset):
        cell.stroke_refusal(Herd("left", np.array([[0.0, 0.0], [0.05, 0.0]])))
    cell.reset(seed=0)
    # Herd validates its fields; forge bad ones to reach the cell's own checks
    nan_path = Herd("left", np.array([[0.0, 0.0], [0.05, 0.0]]))
    object.__setattr__(nan_path, "path", np.array([[0.0, 0.0], [np.nan, 0.0]]))
    assert "NaN" in cell.stroke_refusal(nan_path)
    bad_arm = Herd("left", np.array([[0.0, 0.0], [0.05, 0.0]]))
    object.__setattr__(bad_arm, "arm", "middle")
    assert "arm must be one of" in cell.stroke_refusal(bad_arm)
    with pytest.raises(UnknownAction, match="Herd or Push"):
        cell.stroke_refusal(Grasp("left"))


@pytest.mark.parametrize("turn", [2.5, -2.5])
def test_stroke_planning_unwinds_wrist_3(make_cell, turn):
    """With wrist 3 wound up by a full turn (the same pose, 0.12 rad from its +2 pi limit,
    as earlier strokes can leave it), a stroke that turns the tool either way still plans:
    the transit unwinds the wrist instead of the stroke's IK running into the limit and
    jumping to another solution branch at an impossible joint speed."""
    cell = make_cell(mode="arms")
    cell.reset(seed=0)
    cell.step(Grasp("right"))
    rig = cell._rig
    q = rig.q["right"].copy()
    q[5] += -2 * np.pi if q[5] > 0 else 2 * np.pi  # the same pose, wrist 3 a turn away
    assert np.pi - 0.2 < abs(q[5]) < 2 * np.pi
    rig._set_q("right", q)
    path = np.array([[0.08, -0.06], [0.14, -0.06], [0.16, 0.0]])
    assert cell.stroke_refusal(Herd("right", path, np.array([0.0, 0.0, turn]))) is None
    transit, _drop, stroke_q = rig._plan
    assert abs(transit[-1][5]) <= np.pi + 0.05
    assert np.all(np.abs(stroke_q) <= JOINT_LIMIT_RAD)


def test_arms_mode_grasp_and_release_use_the_rack(make_cell):
    cell = make_cell(mode="arms")
    obs, _ = cell.reset(seed=0)
    rack = obs.tool_poses["right"].copy()
    obs, _, _, _, info = cell.step(Grasp("right"))
    assert obs.holding["right"] and info["sim_time_s"] > 0
    np.testing.assert_allclose(obs.tool_poses["right"][:2], rack[:2], atol=2e-3)
    assert obs.tool_poses["right"][2] > rack[2] + 0.05
    obs, *_ = cell.step(Release("right"))
    assert not obs.holding["right"]
    np.testing.assert_allclose(obs.tool_poses["right"], rack, atol=1e-6)


@pytest.mark.slow
def test_arms_and_kinematic_modes_end_alike(make_cell, push_through_gate):
    delivered = {}
    for mode in ("kinematic", "arms"):
        cell = make_cell(mode=mode, particles=100)
        obs, _ = cell.reset(seed=1)
        path = push_through_gate(obs)
        arm = cell.reachable_arms(path)[0]
        cell.step(Grasp(arm))
        obs, reward, _, _, info = cell.step(Push(arm, path))
        assert info["tool_lag_m"] < 0.005
        joints = cell._rig.q[arm] if mode == "arms" else np.zeros(6)
        assert np.all(np.abs(joints) <= JOINT_LIMIT_RAD)
        delivered[mode] = int(obs.in_box.sum())
    assert delivered["kinematic"] > 0 and delivered["arms"] > 0
    assert abs(delivered["arms"] - delivered["kinematic"]) <= 0.3 * delivered["kinematic"] + 3


def test_joint_moves_respect_ur3_speed_limits():
    from planner.kinematics import VELOCITY_LIMIT_RADPS
    from twin.arms import check_speed, joint_move

    dt = 1 / 240
    traj = joint_move(np.zeros(6), np.array([3.0, -2.0, 1.0, 6.0, -6.0, 6.2]), dt)
    speed = np.max(np.abs(np.diff(np.vstack([np.zeros(6), traj]), axis=0)), axis=0) / dt
    assert np.all(speed <= VELOCITY_LIMIT_RADPS)
    check_speed(traj, dt, "left")  # does not raise
    with pytest.raises(UnreachablePose, match="rad/s"):
        check_speed(np.array([np.zeros(6), np.full(6, 0.5)]), dt, "left")


def test_parked_arms_hide_nothing_and_link_touches_are_counted(make_cell):
    """After a grasp and a stroke the arms are parked: a segmentation render shows no arm
    pixel over the table or the box. A particle put inside a link is counted as touched."""
    cell = make_cell(mode="arms", particles=74)
    cell.reset(seed=2)
    assert cell.arm_pixels_in_view() == 0
    cell.step(Grasp("left"))
    cell.step(Herd("left", np.array([[-0.20, 0.05], [-0.10, 0.05]])))
    assert cell.arm_pixels_in_view() == 0
    assert cell.link_touches == 0  # the links stay far above the candies
    rig, c = cell._rig, cell.client
    parked = rig.q["left"].copy()
    rig._set_q(
        "left", rig.kin["left"].solve(np.array([-0.1, 0.0, 0.1, 0.0]), rig.kin["left"].home())
    )
    assert cell.arm_pixels_in_view() > 1000  # an arm over the table centre hides a lot
    rig._set_q("left", parked)
    elbow = c.getLinkState(rig.robots["right"], 3)[4]  # forearm link frame, in its capsule
    body = int(cell._world.particles[0])
    c.resetBasePositionAndOrientation(body, elbow, [0, 0, 0, 1])
    rig._play("right", np.array([rig.q["right"]]))
    assert cell.link_touches == 1
    kinematic = make_cell(particles=74)
    kinematic.reset(seed=2)
    assert kinematic.arm_pixels_in_view() == 0 and kinematic.link_touches == 0


def test_a_stroke_only_the_coarse_pass_accepts_is_refused_not_a_crash(make_cell, monkeypatch):
    """Seen in arms mode (test seed 1002): a stroke whose joint branches all passed the coarse
    ranking pass but failed the full check was reported feasible without a transit and the
    episode died on an assertion; it must be an ordinary refusal (the loop then tries the
    other arm or another candidate)."""
    from dataclasses import replace

    import twin.arm_planning as arms_module  # where ArmRig.stroke_check looks it up

    path = np.array([[-0.2, 0.1], [-0.1, 0.1]])
    plain = make_cell(mode="arms")
    plain.reset(seed=0)
    assert plain.stroke_refusal(Herd("left", path)) is None  # reachable as it is
    real = arms_module.check_stroke

    def full_pass_fails(*args, **kwargs):
        verdict = real(*args, **kwargs)
        return verdict if "stride" in kwargs else replace(verdict, feasible=False, reason="x")

    monkeypatch.setattr(arms_module, "check_stroke", full_pass_fails)
    cell = make_cell(mode="arms")
    cell.reset(seed=0)
    refusal = cell.stroke_refusal(Herd("left", path))
    assert refusal is not None and "left arm" in refusal


@pytest.mark.parametrize(
    ("arm", "pose"),
    [("left", (0.028, -0.072, 0.372)), ("left", (0.15, -0.25, 1.0)), ("right", (0.0, 0.25, -2.5))],
)
def test_parking_keeps_the_tool_clear_of_the_table_from_every_joint_branch(make_cell, arm, pose):
    """Seen in arms mode (test seed 1000): with no straight line to the park pose the arm
    took a plain joint move to its park joints, which swung the tool from over the table's
    far half down to 2.5 cm and flung a candy off the table. From every IK branch (the
    branch a stroke left the arm in) the park route must keep the tooltip 6 cm above the
    table, checked by forward kinematics at every step, and end at the park joints."""
    cell = make_cell(mode="arms")
    cell.reset(seed=0)
    rig = cell._rig
    model = rig.kin[arm].model
    lo, hi = np.array([WS.table_x[0], WS.table_y[0]]), np.array([WS.box_x[1], WS.table_y[1]])
    x, y, yaw = pose
    branches = [
        q for q in model.solutions(np.array([x, y, TRANSIT_Z_M, yaw])) if model.margins(q).ok()
    ]
    assert len(branches) >= 2
    for q in branches:
        route = np.vstack(rig.park_route(arm, q))
        tips = np.array([model.tooltip(qi)[:3, 3] for qi in route])
        over = np.all((tips[:, :2] >= lo - 0.03) & (tips[:, :2] <= hi + 0.03), axis=1)
        assert over.any() and tips[over, 2].min() >= 0.06, (q, tips[over, 2].min())
        np.testing.assert_allclose(route[-1], rig.park_q[arm], atol=1e-9)


def _herd_and_park(cell, skip: bool):
    """Grasp, one herd through the pile's edge and the park after it, with the free moves'
    fast-forward on or off; (particle centres, tool pose, arm joints, steps skipped)."""
    cell.reset(seed=4)
    if not skip:
        cell._rig._idle = None
    cell.step(Grasp("left"))
    cell.step(Herd("left", np.array([[-0.25, 0.06], [-0.12, 0.06], [-0.05, 0.03]])))
    obs = cell.observe()
    return obs.particles, obs.tool_poses["left"], cell._rig.q["left"].copy(), cell._rig


def test_free_moves_skip_physics_only_where_nothing_can_move(make_cell):
    """The arms' moves through the air skip their physics steps once the particles rest
    (the clock still runs): every particle ends where stepping those moves leaves it
    (within 0.5 mm), the held tool sits on the flange, and the sim time is the same."""
    stepped, skipped = make_cell(mode="arms"), make_cell(mode="arms")
    p_ref, tool_ref, q_ref, rig_ref = _herd_and_park(stepped, skip=False)
    p, tool, q, rig = _herd_and_park(skipped, skip=True)
    assert rig_ref.skipped_steps == 0 and rig.skipped_steps > 180  # over a second skipped
    assert skipped.sim_time_s == pytest.approx(stepped.sim_time_s)
    np.testing.assert_array_equal(q, q_ref)
    assert np.max(np.linalg.norm(p - p_ref, axis=1)) < 0.5e-3
    np.testing.assert_allclose(tool[:3], tool_ref[:3], atol=1e-3)
    tip = rig.kin["left"].tooltip(q)
    np.testing.assert_allclose(tool[:3], tip, atol=1e-3)


def _flick_during_a_free_move(cell, skip: bool):
    cell.reset(seed=4)
    cell.step(Grasp("left"))
    rig, c = cell._rig, cell.client
    if not skip:
        rig._idle = None
    body = int(cell._world.particles[0])
    start = np.array(c.getBasePositionAndOrientation(body)[0])
    c.changeDynamics(body, -1, activationState=c.ACTIVATION_STATE_WAKE_UP)
    c.resetBaseVelocity(body, [0.3, 0.0, 0.0], [0.0, 0.0, 0.0])
    target = rig.kin["left"].solve(np.array([-0.1, 0.2, TRANSIT_Z_M, 0.0]), rig.q["left"])
    move = joint_move(rig.q["left"], target, cell.config.physics.time_step_s)
    t0, skipped = cell.sim_time_s, rig.skipped_steps
    rig._play("left", move, free=True)
    assert cell.sim_time_s - t0 == pytest.approx(len(move) * cell.config.physics.time_step_s)
    end = np.array(c.getBasePositionAndOrientation(body)[0])
    return start, end, rig.skipped_steps - skipped


def test_no_step_is_skipped_while_a_particle_moves(make_cell):
    """A candy flicked over the table as a free move starts is simulated until it stops: it
    ends where the fully stepped move leaves it, not frozen where it was."""
    # dormancy off: the flick sets a velocity by hand, which a frozen (static) candy keeps
    # without moving; dormancy has its own tests (tests/twin/test_dormancy.py)
    still = PhysicsSettings(dormancy=False)
    start, ref, none = _flick_during_a_free_move(make_cell(mode="arms", physics=still), skip=False)
    _, end, skipped = _flick_during_a_free_move(make_cell(mode="arms", physics=still), skip=True)
    assert none == 0 and skipped > 0
    assert np.linalg.norm(ref[:2] - start[:2]) > 0.002  # it slid
    assert np.linalg.norm(end - ref) < 0.5e-3


def _hidden_px(cell) -> int:
    """Work-area pixels an arm's link or a held tool hides (a segmentation render)."""
    from twin.arms import arm_pixels_over_work_area

    rig = cell._rig
    bodies = dict(rig.robots)
    bodies.update({f"{a} tool": cell._world.tools[a] for a in rig.robots if rig.holding[a]})
    return arm_pixels_over_work_area(cell.client, cell.camera, bodies, cell.workspace)


@pytest.mark.parametrize("arm", ["left", "right"])
def test_after_a_stroke_the_arm_waits_beside_the_table_hiding_nothing(make_cell, arm):
    """From stroke ends all over the table the arm lifts and moves to its side of the table
    (not back to the rack), where neither its links nor its tool hide a pixel of the table
    or the box; the conservative projection check agrees (sound: it says "clear" only where
    the segmentation render shows nothing)."""
    cell = make_cell(mode="arms")
    cell.reset(seed=2)
    cell.step(Grasp(arm))
    rig = cell._rig
    sign = 1.0 if arm == "left" else -1.0
    for x, y in [(-0.3, 0.0), (-0.1, 0.2), (0.1, -0.05), (0.18, 0.1), (0.22, 0.0)]:
        q = rig.kin[arm].solve(np.array([x, sign * y, 0.06, 0.3]), rig.q[arm])
        rig._set_q(arm, q)
        rig._carry(arm)
        assert _hidden_px(cell) > 0 and rig.hides_view(arm, q)
        rig.park(arm)
        tool = rig.pose(arm)
        assert sign * tool[1] > WS.table_y[1] and tool[2] == pytest.approx(TRANSIT_Z_M, abs=2e-3)
        assert abs(tool[0] - np.clip(x, WS.table_x[0] - 0.04, WS.table_x[1] - 0.05)) < 2e-3
        assert not rig.hides_view(arm, rig.q[arm])
        assert _hidden_px(cell) == 0
    rng = np.random.default_rng(5)
    clear = 0
    for _ in range(40):
        pose = np.array([rng.uniform(-0.45, 0.3), sign * rng.uniform(-0.1, 0.42), 0.1, 0.0])
        pose[3] = rng.uniform(-np.pi, np.pi)
        if not rig.kin[arm].reachable(pose):
            continue
        rig._set_q(arm, rig.kin[arm].solve(pose, rig.q[arm]))
        rig._carry(arm)
        if not rig.hides_view(arm, rig.q[arm]):
            clear += 1
            assert _hidden_px(cell) == 0, pose
    assert clear >= 5


def test_an_occluded_candy_is_seen_not_declared_done(make_cell):
    """The last candy on the table lies under an arm (tool lowered over it, links above),
    where the camera does not see it: the observation the loop perceives and checks first
    moves the arm out of the view, so its image shows the candy (perception finds it, and
    nothing else) and no check can count an empty table."""
    from twin.executor import TwinExecutor
    from twin.perceive import centres_from_image

    # dormancy off: the candies are placed by hand, which frozen (static) candies ignore
    cell = make_cell(mode="arms", physics=PhysicsSettings(dormancy=False))
    cell.reset(seed=2)
    cell.step(Grasp("left"))
    c, rig = cell.client, cell._rig
    last = int(cell._world.particles[0])
    spot = np.array([-0.12, 0.10])
    for i, body in enumerate(cell._world.particles[1:]):  # every other candy is delivered
        xy = [0.24 + 0.016 * (i % 7), -0.05 + 0.016 * (i // 7 % 7)]
        c.resetBasePositionAndOrientation(int(body), [*xy, -0.05 + 0.014 * (i // 49)], [0, 0, 0, 1])
    c.resetBasePositionAndOrientation(last, [*spot, WS.particle_radius_m], [0, 0, 0, 1])
    for _ in range(90):
        c.stepSimulation()
    rig._set_q("left", rig.kin["left"].solve(np.array([*spot, 0.03, 0.0]), rig.q["left"]))
    rig._carry("left")
    assert _hidden_px(cell) > 0  # the candy is hidden now
    hidden = cell.camera.render(c)  # what a camera would see without the guard
    found = centres_from_image(hidden, cell.calibration, WS).reshape(-1, 2)
    # without the guard the image does not show the truth (one candy, at the spot): the
    # candy is hidden, and perception takes pieces of the arm for particles
    assert not (len(found) == 1 and np.linalg.norm(found[0] - spot) < 0.005)
    obs = TwinExecutor(cell, 74).observe()
    assert _hidden_px(cell) == 0 and not rig.hides_view("left", rig.q["left"])
    seen = centres_from_image(obs.image, cell.calibration, WS)
    assert len(seen) == 1 and np.linalg.norm(seen[0] - spot) < 0.005
    assert obs.on_table == 1


def test_a_herd_that_ends_down_is_not_observed_through_the_arm(make_cell):
    """Seen on main (development seed 0, 89 candies, arms): a herd that ends with the tool
    down left the arm over the table; the next image hid 56 637 work-area pixels and
    perception saw 0 of the 89 candies, so the loop checked, counted 0 and released (done,
    nothing in the box). The observation now moves the arm out of the view first: nothing
    is hidden and perception sees every candy on the table."""
    from dataclasses import replace

    from planner.strategies.paths import make_motion
    from planner.stroke import StrokeSettings, ToolState, plan_stroke
    from twin.executor import TwinExecutor
    from twin.perceive import centres_from_image

    cell = make_cell(mode="arms", particles=89)
    obs, _ = cell.reset(seed=0)
    cell.step(Grasp("left"))
    c = obs.particles[:, :2].mean(axis=0)
    path = np.array([[c[0] - 0.12, c[1] + 0.06], [c[0] - 0.02, c[1] + 0.04]])
    settings = replace(StrokeSettings(), run_on_m=0.03)
    stroke = plan_stroke(make_motion("herd", "left", path), None, ToolState(None), WS, settings)
    assert stroke.ends_down
    cell.step(stroke)
    assert cell._rig.hides_view("left", cell._rig.q["left"])  # the tool is down, arm above
    seen = TwinExecutor(cell, 89).observe()
    assert _hidden_px(cell) == 0
    found = centres_from_image(seen.image, cell.calibration, WS)
    assert abs(len(found) - seen.on_table) <= 2 and seen.on_table > 80


@pytest.mark.parametrize("arm", ["left", "right"])
def test_keeps_clear_is_the_tooltip_rule_at_every_sampled_row(make_cell, arm):
    """``keeps_clear`` (FK of the sampled rows at once) answers as the rule read row by row
    with the single-pose FK: no tooltip over the table or box (3 cm margin) below z_min.
    Joint moves between random IK branches of random poses, high and low, both verdicts."""
    cell = make_cell(mode="arms")
    cell.reset(seed=0)
    rig = cell._rig
    model = rig.kin[arm].model
    rng = np.random.default_rng(7)
    verdicts = set()
    for _ in range(40):
        pose = np.array([rng.uniform(-0.3, 0.2), rng.uniform(-0.25, 0.25), 0.0, 0.0])
        pose[2], pose[3] = rng.uniform(0.0, 0.2), rng.uniform(-np.pi, np.pi)
        sols = model.solutions(pose)
        if len(sols) == 0:
            continue
        traj = joint_move(rig.q[arm], sols[rng.integers(len(sols))], 1 / 180)
        z_min = rng.uniform(0.02, 0.1)
        expected = True
        for q in traj[:: max(1, len(traj) // 40)]:
            p = model.tooltip(q)[:3, 3]
            if -0.39 < p[0] < 0.39 and -0.31 < p[1] < 0.31 and p[2] < z_min:
                expected = False
        assert rig.keeps_clear(arm, traj, z_min) is expected
        verdicts.add(expected)
    assert verdicts == {True, False}


def test_frozen_particles_are_at_rest_so_the_rest_check_skips_them(make_cell, push_through_gate):
    """A dormant (frozen) particle's velocity is exactly zero, so ``_at_rest`` reading only
    the awake ones answers as reading all of them, during a push and after it."""
    cell = make_cell(mode="arms", particles=100)
    obs, _ = cell.reset(seed=4)
    rig = cell._rig
    assert rig.frozen is cell._dormancy.frozen
    answers = []
    inner = cell._step_physics

    def stepping(n: int = 1) -> None:
        inner(n)
        if cell.sim_time_s * 180 % 30 < n:  # every 30 steps
            frozen = cell._dormancy.frozen
            ids = cell._world.particles[frozen]
            speeds = [np.abs(cell.client.getBaseVelocity(int(b))[0]).max() for b in ids]
            assert max(speeds, default=0.0) == 0.0
            fast = rig._at_rest()
            rig.frozen = None
            answers.append((fast, rig._at_rest()))
            rig.frozen = frozen

    cell._step_physics = stepping
    rig._step = stepping
    path = push_through_gate(obs)
    arm = cell.reachable_arms(path)[0]
    cell.step(Grasp(arm))
    cell.step(Push(arm, path))
    assert len(answers) > 20 and all(a == b for a, b in answers)
    assert {a for a, _ in answers} == {True, False}


def test_rack_moves_skip_their_steps_only_with_every_candy_beyond_the_tools_reach(make_cell):
    """Down to the rack and up (a grasp) the steps are skipped once the candies rest: none
    lies within the tool's half length plus ``RACK_CLEAR_M`` and a candy's radius of the rack,
    horizontally (the closed-form disc around the rack centre)."""
    from twin.arms import RACK_CLEAR_M

    cell = make_cell(mode="arms")
    cell.reset(seed=4)
    rig = cell._rig
    reach = RACK_CLEAR_M + WS.tool_length_m / 2 + WS.particle_radius_m
    rack = rig.rack_pose["left"][:2]
    for gap, clear in ((reach - 1e-3, False), (reach + 1e-3, True)):
        for angle in (0.0, 1.0, 2.5):
            centre = np.r_[rack + gap * np.array([np.cos(angle), np.sin(angle)]), 0.006]
            far = np.array([[0.0, 0.0, 0.006], centre])
            assert rig._rack_clear("left", far) is clear
    above, down = rig._rack_legs("left")
    skipped = rig.skipped_steps
    cell.step(Grasp("left"))
    every = rig._settle_every
    assert rig.skipped_steps - skipped >= 2 * (len(down) - every)


def test_free_moves_clear_the_walls_only_near_them(make_cell):
    """The floor a free move's tool and links must clear to skip steps: 2 cm above the
    highest candy's top over the open table, 2 cm above the gate walls' tops where the
    tooltip comes within the tool's half length (plus 2 cm) of a wall."""
    from twin.arms import FREE_MARGIN_M

    cell = make_cell(mode="arms")
    cell.reset(seed=4)
    rig = cell._rig
    kin = rig.kin["left"]
    q_open = kin.solve(np.array([-0.15, 0.0, 0.05, 0.0]), rig.q["left"])
    wall_y = (WS.gate_opening_m / 2 + WS.table_y[1]) / 2
    q_wall = kin.solve(np.array([WS.gate_x - 0.06, wall_y, 0.05, 0.0]), q_open)
    floor = rig._floor("left", np.array([q_open, q_wall]))
    assert floor[0] == pytest.approx(rig._particle_top() + WS.particle_radius_m + FREE_MARGIN_M)
    assert floor[1] == pytest.approx(WS.wall_height_m + FREE_MARGIN_M)
