"""Safety guard, stop latch (in memory and across processes) and the watchdog thread."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from clients.config import parse_config
from clients.errors import SafetyViolation, StoppedLatched
from clients.safety import SafetyGuard, StopLatch
from clients.watchdog import Watchdog


@pytest.fixture
def example_dict(custom_dict):
    """The guard's hand-built poses here describe the example's custom (upright) mounts."""
    return custom_dict


def pose_at(cfg, arm, x, y, z, tilt=0.0):
    T = cfg.arms[arm].T_base_table
    R_table_tool = np.diag([1.0, -1.0, -1.0])  # tool down, heading +x
    tip = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    rv, _ = cv2.Rodrigues(T[:3, :3] @ R_table_tool @ tip)
    return np.concatenate([T[:3, :3] @ [x, y, z] + T[:3, 3], rv.ravel()])[None, :]


def test_guard_accepts_inside_and_names_what_is_outside(example_dict):
    cfg = parse_config(example_dict)
    g = SafetyGuard(cfg)
    g.check_poses("left", pose_at(cfg, "left", -0.1, 0.1, 0.008))
    with pytest.raises(SafetyViolation, match="table z"):
        g.check_poses("left", pose_at(cfg, "left", -0.1, 0.1, 0.3))
    with pytest.raises(SafetyViolation, match="table z"):
        g.check_poses("left", pose_at(cfg, "left", -0.1, 0.1, -0.01))  # into the table
    with pytest.raises(SafetyViolation, match="table x"):
        g.check_poses("left", pose_at(cfg, "left", 0.3, 0.0, 0.008))
    with pytest.raises(SafetyViolation, match="reach"):
        g.check_poses("left", pose_at(cfg, "left", 0.15, -0.25, 0.008))  # far from the left base
    with pytest.raises(SafetyViolation, match="tilted"):
        g.check_poses("left", pose_at(cfg, "left", -0.1, 0.1, 0.008, tilt=0.2))
    with pytest.raises(SafetyViolation, match="NaN"):
        g.check_poses("left", np.full((1, 6), np.nan))
    with pytest.raises(SafetyViolation, match="shape"):
        g.check_poses("left", np.zeros((2, 5)))
    with pytest.raises(SafetyViolation, match="unknown arm"):
        g.check_poses("middle", pose_at(cfg, "left", -0.1, 0.1, 0.008))
    with pytest.raises(SafetyViolation, match="max_speed"):
        g.check_speed(0.3, 0.5)
    with pytest.raises(SafetyViolation, match="max_accel"):
        g.check_speed(0.1, float("nan"))


def test_rack_moves_only_to_taught_poses(example_dict):
    cfg = parse_config(example_dict)
    g = SafetyGuard(cfg)
    rack = g.rack_poses("right")
    np.testing.assert_allclose(rack[1], example_dict["arms"]["right"]["rack_pose"])
    assert rack[0][2] == pytest.approx(
        rack[1][2] + example_dict["arms"]["right"]["rack_approach_m"]
    )
    g.check_rack("right", rack)
    moved = rack.copy()
    moved[1, 0] += 0.01
    with pytest.raises(SafetyViolation, match="not a taught pose"):
        g.check_rack("right", moved)


def test_latch_needs_operator_ack_and_clear_arms():
    stopped = []
    latch = StopLatch(on_trip=[stopped.append])
    latch.check()
    latch.trip("protective stop")
    latch.trip("second reason")
    assert stopped == ["protective stop"] and latch.record.reason == "protective stop"
    with pytest.raises(StoppedLatched):
        latch.check()
    with pytest.raises(StoppedLatched, match="name"):
        latch.reset("  ", acknowledge=True, arms_clear=True)
    with pytest.raises(StoppedLatched, match="acknowledgement"):
        latch.reset("ada", acknowledge="yes", arms_clear=True)  # type: ignore[arg-type]
    with pytest.raises(StoppedLatched, match="pendant"):
        latch.reset("ada", acknowledge=True, arms_clear=False)
    latch.reset("ada", acknowledge=True, arms_clear=True)
    latch.check()


def test_latch_survives_a_restart(tmp_path):
    f = tmp_path / "stop.json"
    StopLatch(path=f).trip("e-stop seen")
    again = StopLatch(path=f)
    assert again.tripped and "e-stop" in again.record.reason
    again.reset("ada", acknowledge=True, arms_clear=True)
    assert not f.exists() and not StopLatch(path=f).tripped
    f.write_text("{not json")
    assert StopLatch(path=f).tripped  # a damaged stop file still means stopped


def test_a_failing_stop_callback_does_not_hide_the_stop():
    def boom(reason):
        raise RuntimeError("stop failed")

    latch = StopLatch(on_trip=[boom])
    latch.trip("x")
    assert latch.tripped


def test_watchdog_expires_when_not_kicked():
    fired = threading.Event()
    reasons = []
    with Watchdog(0.1, on_expire=lambda r: (reasons.append(r), fired.set())):
        assert fired.wait(2.0)
    assert "stalled" in reasons[0] and len(reasons) == 1


def test_watchdog_stays_quiet_while_kicked_and_calls_on_alive():
    fired, alive = [], []
    with Watchdog(0.2, on_expire=fired.append, on_alive=lambda: alive.append(1)) as wd:
        end = time.monotonic() + 0.6
        while time.monotonic() < end:
            wd.kick()
            time.sleep(0.01)
    assert not fired and alive


def test_watchdog_allow_is_bounded():
    fired = threading.Event()
    with Watchdog(0.1, on_expire=lambda r: fired.set()) as wd, wd.allow(0.3):
        assert not fired.wait(0.25)  # within the allowance
        assert fired.wait(2.0)  # overran it: stalled


def test_crossbar_must_clear_the_gate_walls(example_dict):
    cfg = parse_config(example_dict)
    g = SafetyGuard(cfg)
    # the gate walls stand at x = 0.20 for |y| >= 0.075; the crossbar is 0.10 long across
    # the heading (+x here), so it spans y +- 0.05 around the TCP
    through = np.vstack([pose_at(cfg, "right", x, 0.0, 0.008) for x in (0.15, 0.22)])
    g.check_poses("right", through)  # centred in the opening: 0.025 m each side
    off = np.vstack([pose_at(cfg, "right", x, -0.04, 0.008) for x in (0.15, 0.22)])
    with pytest.raises(SafetyViolation, match="touches the wall"):
        g.check_poses("right", off)  # the bar's end reaches y = -0.09, into the lower wall
    over = np.vstack([pose_at(cfg, "right", x, -0.04, 0.06) for x in (0.15, 0.22)])
    g.check_poses("right", over)  # above the 0.04 m wall tops


def test_layout_rack_approach_is_straight_up_the_table(example_path):
    """With the layout's sideways bases the approach pose lies ``rack_approach_m`` above the
    rack along the table's z (the base z axis is horizontal there)."""
    import tomllib

    d = tomllib.loads(example_path.read_text())
    cfg = parse_config(d)
    g = SafetyGuard(cfg)
    for arm in ("left", "right"):
        T_tb = np.linalg.inv(cfg.arms[arm].T_base_table)
        above, rack = (T_tb[:3, :3] @ p[:3] + T_tb[:3, 3] for p in g.rack_poses(arm))
        np.testing.assert_allclose(
            above - rack, [0, 0, d["arms"][arm]["rack_approach_m"]], atol=1e-12
        )


def test_poses_beyond_the_arm_are_refused_by_ik(example_dict):
    import copy

    d = copy.deepcopy(example_dict)
    d["arms"]["left"]["reach_max_m"] = 1.0  # only the IK check stands in the way now
    d["envelope"].update(x=[-2.0, 2.0], y=[-2.0, 2.0])
    cfg = parse_config(d)
    g = SafetyGuard(cfg)
    T = cfg.arms["left"].T_base_table
    T_tb = np.linalg.inv(T)

    def base_pose(r):  # tool down, r metres along the base x axis, TCP 8 mm above the table
        rv, _ = cv2.Rodrigues(T[:3, :3] @ np.diag([1.0, -1.0, -1.0]))
        p = np.array([r, 0.0, 0.008])
        assert abs((T_tb[:3, :3] @ p + T_tb[:3, 3])[2] - 0.008) < 1e-12
        return np.concatenate([p, rv.ravel()])[None, :]

    g.check_poses("left", base_pose(0.35))
    # UR3: |a2| + |a3| = 0.457 m of arm, plus the wrist offsets; 0.15 m tool pointing down
    with pytest.raises(SafetyViolation, match="no UR3 joint solution"):
        g.check_poses("left", base_pose(0.7))
