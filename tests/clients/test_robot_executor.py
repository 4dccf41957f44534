"""The one loop's UR3 executor (``clients.robot_executor.RobotExecutor``) over a recording
backend and over the stateful fake of ur_rtde: what it sends, what it refuses before anything
moves, and how a fault stops the cell (moved here from the old service-planned executor's
tests when that executor was deleted)."""

from __future__ import annotations

import copy
import time

import numpy as np
import pytest

from clients.backend import ArmStatus, RobotBackend
from clients.camera import Frame
from clients.poses import invert_transform, rotvec_to_matrix, transform_points
from clients.robot_executor import RobotExecutor
from clients.safety import SafetyGuard, StopLatch
from clients.ur_rtde_backend import UrRtdeBackend
from planner.loop.protocol import ExecutionRefused, ExecutorStopped
from planner.stroke.plan import assemble_stroke
from planner.stroke.value import StrokeSettings
from planner.tasks.actions import Check, Grasp, Release

LEFT = "192.0.2.11"


class RecordingBackend:
    live = False
    heartbeat = None

    def __init__(self, latch):
        self.calls = []
        self.statuses = {}
        latch.add_callback(self.stop_all)

    def connect(self):
        pass

    def close(self):
        self.stop_all("close")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def status(self, arm):
        return self.statuses.get(arm, ArmStatus(arm, True, 1, False, False))

    def execute_stroke(self, arm, poses_base, times_s):
        self.calls.append(("stroke", arm, np.array(poses_base), np.array(times_s)))

    def move_rack(self, arm, grasp):
        self.calls.append(("grasp" if grasp else "release", arm))

    def park(self, arm, pose_base):
        self.calls.append(("park", arm, np.array(pose_base)))

    def stop_all(self, reason=""):
        self.calls.append(("stop", reason))

    def keepalive(self):
        pass


class Cam:
    def __init__(self, fail_after=None):
        self.n, self.fail_after = 0, fail_after

    def read(self):
        self.n += 1
        if self.fail_after is not None and self.n > self.fail_after:
            from clients.errors import CameraFault

            raise CameraFault("camera unplugged")
        return Frame(np.zeros((32, 32, 3), np.uint8), np.eye(3))

    def close(self):
        pass


def stroke(arm="left", y=0.10, x0=-0.20, x1=-0.05, n=6):
    """A planned push along +x at height y (approach, lower, slide, lift)."""
    path = np.column_stack([np.linspace(x0, x1, n), np.full(n, y)])
    return assemble_stroke(arm, "push", path, np.zeros(n), StrokeSettings())


def make(cfg, cam=None):
    latch = StopLatch()
    be = RecordingBackend(latch)
    ex = RobotExecutor(cfg, be, cam or Cam(), SafetyGuard(cfg), latch)
    return ex, be, latch


def moving(be):
    return [c for c in be.calls if c[0] in ("stroke", "grasp", "release")]


def test_protocol_is_satisfied(example_dict, make_config):
    latch = StopLatch()
    assert isinstance(RecordingBackend(latch), RobotBackend)
    cfg = make_config(example_dict)
    assert isinstance(UrRtdeBackend(cfg, SafetyGuard(cfg), latch), RobotBackend)


def test_a_stroke_reaches_the_backend_as_base_frame_poses_at_its_own_times(
    example_dict, make_config
):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    s = stroke()
    assert ex.refusal(s) is None
    ex.execute(Grasp("left"))
    ex.execute(s)
    ex.execute(Check())  # observes only
    ex.execute(Release("left"))
    assert [c[:2] for c in moving(be)] == [
        ("grasp", "left"),
        ("stroke", "left"),
        ("release", "left"),
    ]
    _, _, poses, times = moving(be)[1]
    np.testing.assert_array_equal(times, s.times)
    # back to the table frame by the inverse transform: the TCP is tool.height_m above the
    # table with the tooltip at work height, rising with it; the tool z axis points down
    T_tb = invert_transform(cfg.arms["left"].T_base_table)
    xyz = transform_points(T_tb, poses[:, :3])
    p = np.asarray(s.poses)
    np.testing.assert_allclose(xyz[:, :2], p[:, :2], atol=1e-12)
    np.testing.assert_allclose(
        xyz[:, 2], cfg.tool.height_m + p[:, 2] - ex.settings.work_z_m, atol=1e-12
    )
    for rv in poses[:, 3:]:
        np.testing.assert_allclose(
            (T_tb[:3, :3] @ rotvec_to_matrix(rv))[:, 2], [0, 0, -1], atol=1e-9
        )
    assert ex.holding == {"left": False, "right": False}


def test_a_stroke_outside_the_envelope_is_refused_before_anything_moves(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    ex.execute(Grasp("left"))
    far = stroke(x0=-0.1, x1=0.35)  # runs far past the gate into the box
    why = ex.refusal(far)
    assert why is not None and "envelope" in why
    with pytest.raises(ExecutionRefused, match="envelope"):
        ex.execute(far)
    assert [c[0] for c in moving(be)] == ["grasp"] and not latch.tripped


def test_a_stroke_for_an_arm_without_its_tool_is_refused(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    with pytest.raises(ExecutionRefused, match="holds no tool"):
        ex.execute(stroke())
    assert moving(be) == [] and not latch.tripped


def test_an_arm_fault_is_seen_before_moving_and_stops_both_arms(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    be.statuses["right"] = ArmStatus("right", True, 7, False, True)
    with pytest.raises(ExecutorStopped, match="emergency"):
        ex.execute(Grasp("left"))
    assert moving(be) == [] and latch.tripped
    assert any(c[0] == "stop" for c in be.calls)


def test_a_lost_camera_stops_the_cell(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg, cam=Cam(fail_after=1))
    ex.observe()
    with pytest.raises(ExecutorStopped, match="camera unplugged"):
        ex.observe()
    assert latch.tripped and "CameraFault" in latch.record.reason
    with pytest.raises(ExecutorStopped):  # nothing more is executed after the stop
        ex.execute(Grasp("left"))
    assert moving(be) == []


def test_a_stalled_loop_trips_the_watchdog(example_dict, make_config):
    d = copy.deepcopy(example_dict)
    d["planning"]["timeout_s"] = 0.1  # the loop's planning allowance after an observation
    d["task_planner"]["step_deadline_s"] = 0.1
    cfg = make_config(d)  # watchdog_timeout_s 0.5
    ex, be, latch = make(cfg)
    with ex.watching():
        ex.observe()
        time.sleep(1.5)  # the loop plans for longer than its allowance
        with pytest.raises(ExecutorStopped, match="watchdog"):
            ex.execute(Grasp("left"))
    assert moving(be) == [] and "watchdog" in latch.record.reason


def test_a_protective_stop_mid_stroke_over_fake_rtde_stops_the_cell(
    example_dict, fake_cell, make_config
):
    cfg = make_config(example_dict)
    latch, guard = StopLatch(), SafetyGuard(cfg)
    be = UrRtdeBackend(cfg, guard, latch, fake_cell.control_factory, fake_cell.receive_factory)
    left = fake_cell.robots[LEFT]
    with be:
        ex = RobotExecutor(cfg, be, Cam(), guard, latch)
        ex.execute(Grasp("left"))
        orig, servos = left.record, [0]

        def record(name, *args):
            orig(name, *args)
            if name == "servoL":
                servos[0] += 1
                if servos[0] == 5:
                    left.fault_after_polls = (left.polls + 2, "protective")

        left.record = record
        # the stopped controller refuses the next servoL (or the poll sees the stop first)
        with pytest.raises(ExecutorStopped, match="protective|refused servoL"):
            ex.execute(stroke())
        left.record = orig
        assert latch.tripped and be.status("left").protective_stop
        with pytest.raises(ExecutorStopped):
            ex.execute(Release("left"))
    assert [e[2] for e in fake_cell.log if e[2] in ("stopL", "servoStop", "stopScript")]


def test_a_tool_is_parked_before_every_image_and_rack_move(example_dict, make_config):
    """As the twin does: every image (a check's too) sees the whole table, and a grasp of the
    other tool does not leave this one where it stopped."""
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg)
    ex.execute(Grasp("left"))
    path = np.column_stack([np.linspace(-0.20, -0.05, 6), np.full(6, 0.10)])
    herd = assemble_stroke("left", "herd", path, np.zeros(6), StrokeSettings(run_on_m=0.05))
    assert herd.ends_down
    ex.execute(herd)
    ex.execute(Check())
    ex.execute(Check())  # parked once
    parks = [c for c in be.calls if c[0] == "park"]
    assert len(parks) == 1
    np.testing.assert_array_equal(parks[0][2], moving(be)[-1][2][-1])  # from the stroke's end
    ex.execute(herd)
    ex.execute(Grasp("right"))
    assert [c[0] for c in be.calls if c[0] in ("park", "grasp")][-2:] == ["park", "grasp"]
    ex.execute(stroke())  # a push ends lifted: parked at once, out of the camera's view
    assert [c[0] for c in be.calls][-2:] == ["stroke", "park"]
    ex.execute(Check())
    assert len([c for c in be.calls if c[0] == "park"]) == 3
    ex.execute(herd)  # ends down: parked before the next image, as the twin parks an arm
    ex.observe()  # that hides the table before it renders one
    assert [c[0] for c in be.calls][-2:] == ["stroke", "park"]


def test_park_over_fake_rtde_lifts_then_goes_above_the_rack(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    latch, guard = StopLatch(), SafetyGuard(cfg)
    be = UrRtdeBackend(cfg, guard, latch, fake_cell.control_factory, fake_cell.receive_factory)
    with be:
        ex = RobotExecutor(cfg, be, Cam(), guard, latch)
        ex.execute(Grasp("left"))
        path = np.column_stack([np.linspace(-0.20, -0.05, 6), np.full(6, 0.10)])
        ex.execute(
            assemble_stroke("left", "herd", path, np.zeros(6), StrokeSettings(run_on_m=0.05))
        )
        end = ex.down["left"].copy()
        t0 = time.monotonic()
        ex.execute(Check())
    (call,) = [e for e in fake_cell.log if e[0] > t0 and e[1] == LEFT and e[2] == "moveL"]
    sent = np.array(call[3][0])[:, :6]
    T_tb = invert_transform(cfg.arms["left"].T_base_table)
    lifted, above = transform_points(T_tb, sent[:, :3])
    np.testing.assert_allclose(
        lifted - transform_points(T_tb, end[None, :3])[0], [0, 0, cfg.tool.lift_m], atol=1e-9
    )
    np.testing.assert_allclose(sent[1], guard.rack_poses("left")[0], atol=1e-12)
    # above the layout's rack point, behind the table's back edge (out of the camera's view)
    from planner.cell_layout import default_layout

    rack = default_layout().mount("left").rack_xy
    np.testing.assert_allclose(above, [*rack, cfg.tool.height_m + 0.05], atol=1e-9)
    assert not latch.tripped and ex.down == {}
