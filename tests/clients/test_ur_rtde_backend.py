"""UrRtdeBackend against the stateful fake of rtde_control/rtde_receive (conftest.py).

Poses are built here independently of clients.poses: table points mapped by the example
config's matrices, orientations from cv2.Rodrigues.
"""

from __future__ import annotations

import contextlib
import copy

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clients.errors import DeadlineExceeded, RobotFault, SafetyViolation, StoppedLatched
from clients.safety import SafetyGuard, StopLatch
from clients.ur_rtde_backend import UrRtdeBackend

LEFT, RIGHT = "192.0.2.11", "192.0.2.12"


@pytest.fixture
def example_dict(custom_dict):
    """The hand-built poses here describe the example's custom (upright) mounts."""
    return custom_dict


def base_poses(cfg, arm: str, table_xyz: np.ndarray, heading: float = 0.0) -> np.ndarray:
    T = cfg.arms[arm].T_base_table
    out = []
    for p in np.atleast_2d(table_xyz):
        pos = T[:3, :3] @ p + T[:3, 3]
        c, s = np.cos(heading), np.sin(heading)
        R_table_tool = np.array([[c, s, 0], [s, -c, 0], [0, 0, -1.0]])  # Rz(h) Rx(pi)
        rv, _ = cv2.Rodrigues(T[:3, :3] @ R_table_tool)
        out.append(np.concatenate([pos, rv.ravel()]))
    return np.array(out)


def line(cfg, arm="left", n=5, y=0.1):
    xs = np.linspace(-0.2, 0.0, n)
    pts = np.column_stack([xs, np.full(n, y), np.full(n, cfg.tool.height_m)])
    return base_poses(cfg, arm, pts)


def timed(poses, speed_mps):
    """Times (k,) s for base-frame poses (k, 6) followed at ``speed_mps``."""
    d = np.linalg.norm(np.diff(np.asarray(poses)[:, :3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d) / speed_mps])


def stroke(be, arm, poses, speed_mps=0.05):
    """Stream ``poses`` with the arm standing at their start (no transit)."""
    receive = be._arms[arm].receive  # the fake's interface (None before connecting)
    if receive is not None:
        receive.r.tcp = list(poses[0])
    be.execute_stroke(arm, poses, timed(poses, speed_mps))


def make(cfg, fake):
    latch = StopLatch()
    be = UrRtdeBackend(cfg, SafetyGuard(cfg), latch, fake.control_factory, fake.receive_factory)
    return be, latch


def moves_after(fake, t0):
    return [e for e in fake.log if e[0] > t0 and e[2] in fake.MOTION_COMMANDS]


def test_a_stroke_streams_servol_at_its_own_times_then_servostop(
    example_dict, fake_cell, make_config
):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    poses = line(cfg, n=3)
    times = timed(poses, 0.2)  # 0.2 m at 0.2 m/s: 1 s
    fake_cell.robots[LEFT].tcp = list(poses[0])  # the arm stands at the stroke's start
    with be:
        be.execute_stroke("left", poses, times)
    servo = fake_cell.calls(LEFT, {"servoL"})
    assert len(servo) == int(np.ceil(1.0 * 125)) + 1  # one per controller period, both ends
    assert all(abs(e[3][1] - 1 / 125) < 1e-12 for e in servo)  # time = one controller period
    sent = np.array([e[3][0] for e in servo])
    np.testing.assert_allclose(sent[0], poses[0], atol=1e-12)
    np.testing.assert_allclose(sent[-1], poses[-1], atol=1e-12)
    # positions linear in time along the straight line: sample i at i / 125 s
    u = np.minimum(np.arange(len(sent)) / 125, 1.0)[:, None]
    np.testing.assert_allclose(
        sent[:, :3], poses[0, :3] + u * (poses[-1, :3] - poses[0, :3]), atol=1e-9
    )
    stop_idx = [i for i, e in enumerate(fake_cell.log) if e[2] == "servoStop" and e[1] == LEFT]
    last_servo = max(i for i, e in enumerate(fake_cell.log) if e[2] == "servoL")
    assert stop_idx and stop_idx[0] > last_servo
    assert fake_cell.calls(LEFT, {"setTcp"})[0][3][0] == list(cfg.tool.tcp)
    assert not latch.tripped


def test_connect_hang_hits_our_deadline(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    fake_cell.robots[RIGHT].connect_hang = __import__("threading").Event()
    be, latch = make(cfg, fake_cell)
    with pytest.raises(DeadlineExceeded, match="right arm: connect control"):
        be.connect()
    assert latch.tripped
    assert fake_cell.calls(LEFT, {"stopL"}), "the connected arm must be stopped"
    with pytest.raises(StoppedLatched):
        stroke(be, "left", line(cfg))
    assert not fake_cell.calls(None, {"moveL", "servoL"})
    be.close()


@pytest.mark.parametrize("kind", ["protective", "estop", "disconnect", "program"])
@pytest.mark.parametrize("where", [LEFT, RIGHT])
def test_fault_mid_path_stops_both_and_sends_nothing_more(
    example_dict, fake_cell, make_config, kind, where
):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    be.connect()
    if where == LEFT:
        fake_cell.robots[LEFT].fault_after_polls = (3, kind)
    else:
        fake_cell.robots[LEFT].hang_calls = set()
        # the idle right arm faults while the left one moves
        fake_cell.robots[LEFT].fault_after_polls = None
        orig = fake_cell.robots[LEFT].record

        def record(name, *args, _orig=orig):
            _orig(name, *args)
            if name == "servoL":
                fake_cell.robots[RIGHT].inject(kind)

        fake_cell.robots[LEFT].record = record
    with pytest.raises(RobotFault):
        stroke(be, "left", line(cfg, n=8))
    assert latch.tripped
    t_fault = latch.record.at_s
    for host in (LEFT, RIGHT):
        if fake_cell.robots[host].connected:
            assert fake_cell.calls(host, {"stopL", "servoStop"}), f"{host} not stopped"
    t0 = fake_cell.log[-1][0]
    with pytest.raises(StoppedLatched):
        stroke(be, "left", line(cfg))
    with pytest.raises(StoppedLatched):
        be.move_rack("right", grasp=True)
    be.close()
    assert not moves_after(fake_cell, t0)
    assert not fake_cell.calls(None, {"moveL"})
    assert t_fault > 0


def test_refused_command_is_a_fault(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    fake_cell.robots[LEFT].refuse = {"servoL"}
    be, latch = make(cfg, fake_cell)
    with be, pytest.raises(RobotFault, match="refused servoL"):
        stroke(be, "left", line(cfg))
    assert latch.tripped
    assert fake_cell.calls(RIGHT, {"stopL"})


def test_refused_settcp_fails_connect(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    fake_cell.robots[RIGHT].refuse = {"setTcp"}
    be, latch = make(cfg, fake_cell)
    with pytest.raises(RobotFault, match="right arm refused setTcp"):
        be.connect()
    assert latch.tripped
    be.close()


def test_hung_call_wedges_the_arm(example_dict, fake_cell, make_config):
    d = copy.deepcopy(example_dict)
    d["safety"]["motion_timeout_factor"] = 1.0
    cfg = make_config(d)
    be, latch = make(cfg, fake_cell)
    be.connect()
    fake_cell.robots[LEFT].hang_calls = {"servoL"}
    with pytest.raises(DeadlineExceeded):
        stroke(be, "left", line(cfg), 0.25)
    with pytest.raises(StoppedLatched):
        stroke(be, "left", line(cfg), 0.25)
    assert latch.tripped
    assert fake_cell.calls(RIGHT, {"stopL"})
    fake_cell.robots[LEFT].release.set()
    be.close()


def test_protective_stop_on_connect_is_not_unlocked(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    fake_cell.robots[LEFT].inject("protective")
    be, latch = make(cfg, fake_cell)
    with pytest.raises(RobotFault, match="protective"):
        be.connect()
    names = {e[2] for e in fake_cell.log}
    assert not any("unlock" in n.lower() for n in names)
    # the arm is cleared on the pendant; still nothing moves until an operator resets
    fake_cell.robots[LEFT].protective, fake_cell.robots[LEFT].safety_mode = False, 1
    with pytest.raises(StoppedLatched):
        stroke(be, "left", line(cfg))
    with pytest.raises(StoppedLatched, match="acknowledgement"):
        latch.reset("ada", acknowledge=False, arms_clear=True)
    assert not be.status("left").ok  # the stop ended the script: only a reconnect restarts it
    latch.reset("ada", acknowledge=True, arms_clear=be.arms_clear())
    be.connect()
    stroke(be, "left", line(cfg))
    assert fake_cell.calls(LEFT, {"servoL"}) and not latch.tripped
    be.close()


def test_servol_protective_stop_mid_stream(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    be.connect()
    fake_cell.robots[LEFT].fault_after_polls = (10, "protective")
    with pytest.raises(RobotFault):
        stroke(be, "left", line(cfg, n=3), 0.2)
    assert latch.tripped
    n_servo = len(fake_cell.calls(LEFT, {"servoL"}))
    assert n_servo == 10  # the refused one is the last ever sent
    assert fake_cell.calls(LEFT, {"servoStop"}) and fake_cell.calls(RIGHT, {"stopL"})
    be.close()


def test_unsafe_speed_and_pose_are_refused_before_sending(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    be.connect()
    with pytest.raises(SafetyViolation, match="max_speed_mps"):
        stroke(be, "left", line(cfg), 1.0)
    high = line(cfg)
    high[2, 2] += 0.5
    with pytest.raises(SafetyViolation, match="envelope"):
        stroke(be, "left", high)
    assert not fake_cell.calls(None, {"moveL", "servoL"})
    be.close()


table_pt = st.tuples(
    st.floats(-0.6, 0.5), st.floats(-0.5, 0.5), st.floats(-0.05, 0.2), st.floats(-3.2, 3.2)
)


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pts=st.lists(table_pt, min_size=2, max_size=6), arm=st.sampled_from(["left", "right"]))
def test_no_pose_outside_the_envelope_is_ever_sent(example_dict, fake_cell, make_config, pts, arm):
    cfg = make_config(example_dict)
    fake_cell.log.clear()
    be, latch = make(cfg, fake_cell)
    be.connect()
    poses = np.vstack([base_poses(cfg, arm, np.array(p[:3]), p[3]) for p in pts])
    with contextlib.suppress(SafetyViolation, RobotFault):
        stroke(be, arm, poses)
    be.close()
    env = example_dict["envelope"]
    T = np.array(example_dict["arms"][arm]["T_base_table"])
    T_inv = np.linalg.inv(T)
    for e in fake_cell.calls(None, {"moveL", "servoL"}):
        sent = np.array(e[3][0])[:, :6] if e[2] == "moveL" else np.array([e[3][0]])
        host_arm = "left" if e[1] == LEFT else "right"
        T_inv = np.linalg.inv(np.array(example_dict["arms"][host_arm]["T_base_table"]))
        xyz = sent[:, :3] @ T_inv[:3, :3].T + T_inv[:3, 3]
        assert np.all((xyz[:, 0] >= env["x"][0]) & (xyz[:, 0] <= env["x"][1]))
        assert np.all((xyz[:, 1] >= env["y"][0]) & (xyz[:, 1] <= env["y"][1]))
        assert np.all((xyz[:, 2] >= env["z"][0]) & (xyz[:, 2] <= env["z"][1]))
        radial = np.hypot(sent[:, 0], sent[:, 1])
        a = example_dict["arms"][host_arm]
        assert np.all((radial >= a["reach_min_m"]) & (radial <= a["reach_max_m"]))


def test_a_motion_that_never_ends_hits_our_deadline(example_dict, fake_cell, make_config):
    d = copy.deepcopy(example_dict)
    d["safety"]["motion_timeout_factor"] = 1.0
    cfg = make_config(d)
    be, latch = make(cfg, fake_cell)
    be.connect()
    fake_cell.robots[LEFT].stuck = True
    with pytest.raises(DeadlineExceeded, match="overran"):
        be.move_rack("left", grasp=True)
    assert latch.tripped
    assert fake_cell.calls(LEFT, {"stopL"}) and fake_cell.calls(RIGHT, {"stopL"})
    be.close()


def table_xyz(cfg, arm, poses):
    """Table-frame positions (n, 3) of base-frame TCP poses (n, 6), by the inverse matrix."""
    T = np.linalg.inv(cfg.arms[arm].T_base_table)
    return np.atleast_2d(poses)[:, :3] @ T[:3, :3].T + T[:3, 3]


def table_z(cfg, arm, poses):
    return table_xyz(cfg, arm, poses)[:, 2]


def test_a_stroke_from_the_park_pose_goes_over_at_transit_height_first(
    example_dict, fake_cell, make_config
):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    poses = line(cfg, n=3)
    park = SafetyGuard(cfg).rack_poses("left")[0]
    fake_cell.robots[LEFT].tcp = list(park)  # where a grasp or a park leaves the tool
    with be:
        be.execute_stroke("left", poses, timed(poses, 0.2))
    (move,) = fake_cell.calls(LEFT, {"moveL"})
    path = np.array(move[3][0])[:, :6]
    # above the stroke's start at the tool's transit height, then down onto it
    z = cfg.tool.height_m + cfg.tool.lift_m
    np.testing.assert_allclose(table_z(cfg, "left", path), [z, cfg.tool.height_m], atol=1e-9)
    np.testing.assert_allclose(path[-1], poses[0], atol=1e-12)
    np.testing.assert_allclose(path[0, 3:], poses[0, 3:], atol=1e-12)
    servo = fake_cell.calls(LEFT, {"servoL"})
    assert servo and servo[0][0] > move[0]
    np.testing.assert_allclose(servo[0][3][0], poses[0], atol=1e-12)
    assert not latch.tripped


def test_a_stroke_from_elsewhere_lifts_first_and_one_at_its_start_goes_at_once(
    example_dict, fake_cell, make_config
):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    poses = line(cfg, n=3)
    mid = base_poses(cfg, "left", [(-0.10, 0.0, cfg.tool.height_m)])[0]  # a stop mid-stroke
    fake_cell.robots[LEFT].tcp = list(mid)
    with be:
        be.execute_stroke("left", poses, timed(poses, 0.2))
        (move,) = fake_cell.calls(LEFT, {"moveL"})
        path = np.array(move[3][0])[:, :6]
        z = cfg.tool.height_m + cfg.tool.lift_m
        np.testing.assert_allclose(table_z(cfg, "left", path), [z, z, cfg.tool.height_m], atol=1e-9)
        # straight up from where it stopped, over to above the start
        up, mid_t = table_xyz(cfg, "left", path[0]), table_xyz(cfg, "left", mid)
        np.testing.assert_allclose(up[0, :2], mid_t[0, :2], atol=1e-9)
        np.testing.assert_allclose(
            table_xyz(cfg, "left", path[1])[0, :2],
            table_xyz(cfg, "left", poses[0])[0, :2],
            atol=1e-9,
        )
        fake_cell.robots[LEFT].tcp = list(poses[0] + [0.002, 0, 0, 0, 0, 0])  # within 5 mm
        t0 = fake_cell.log[-1][0]
        be.execute_stroke("left", poses, timed(poses, 0.2))
        assert [e[2] for e in moves_after(fake_cell, t0)][0] == "servoL"
    assert not latch.tripped


def test_a_transit_out_of_the_envelope_is_refused_before_anything_moves(
    example_dict, fake_cell, make_config
):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    poses = line(cfg, n=3)
    far = base_poses(cfg, "left", [(0.60, 0.0, 0.05)])[0]  # beyond the table, not the park
    fake_cell.robots[LEFT].tcp = list(far)
    with be, pytest.raises(SafetyViolation, match="envelope"):
        be.execute_stroke("left", poses, timed(poses, 0.2))
    assert not fake_cell.calls(LEFT, {"moveL", "servoL"})


@pytest.mark.parametrize("reported", [[float("nan")] * 6, [0.1, 0.2, 0.3], []])
def test_a_tcp_pose_that_makes_no_sense_refuses_the_stroke_before_anything_moves(
    example_dict, fake_cell, make_config, reported
):
    cfg = make_config(example_dict)
    be, latch = make(cfg, fake_cell)
    poses = line(cfg, n=3)
    fake_cell.robots[LEFT].tcp = reported  # a broken or half-read RTDE answer
    with be, pytest.raises(RobotFault, match="reported TCP pose"):
        be.execute_stroke("left", poses, timed(poses, 0.2))
    assert not fake_cell.calls(LEFT, {"moveL", "servoL"})
