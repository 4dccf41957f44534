"""Reconnect after a stop or a lost link: only on the operator's reset, from a fresh frame.

Runs the executor over ``UrRtdeBackend`` and the stateful fake of ``conftest.py``: a stop also
ends the control script, the pendant clears the stop but not the script, and interfaces from
before a connection loss stay dead once the network is back.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from clients.camera import Frame
from clients.errors import RobotFault, StoppedLatched
from clients.robot_executor import RobotExecutor
from clients.safety import SafetyGuard, StopLatch
from clients.ur_rtde_backend import UrRtdeBackend
from planner.loop.protocol import ExecutorStopped
from planner.stroke.plan import assemble_stroke
from planner.stroke.value import StrokeSettings
from planner.tasks.actions import Grasp, Release

LEFT, RIGHT = "192.0.2.11", "192.0.2.12"
CONNECTS = {"connect_control", "connect_receive"}


class TimedCam:
    """Frames, with the monotonic time of each read."""

    def __init__(self) -> None:
        self.reads: list[float] = []

    def read(self) -> Frame:
        self.reads.append(time.monotonic())
        return Frame(np.zeros((32, 32, 3), np.uint8), np.eye(3))

    def close(self) -> None:
        pass


def left_stroke():
    """A planned push by the left arm along +x at y = 0.10 m (approach, lower, slide, lift)."""
    path = np.column_stack([np.linspace(-0.25, -0.05, 10), np.full(10, 0.10)])
    return assemble_stroke("left", "push", path, np.zeros(10), StrokeSettings())


def after(fake, t0, names, host=None):
    return [e for e in fake.log if e[0] > t0 and e[2] in names and (host is None or e[1] == host)]


@pytest.fixture
def rig(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    latch, guard = StopLatch(), SafetyGuard(cfg)
    be = UrRtdeBackend(cfg, guard, latch, fake_cell.control_factory, fake_cell.receive_factory)
    cam = TimedCam()
    ex = RobotExecutor(cfg, be, cam, guard, latch)
    be.connect()
    yield ex, be, latch, cam
    be.close()


def fault_mid_stroke(robot, kind):
    """Inject ``kind`` while the left arm streams its stroke (at the fifth servoL)."""
    orig, servos = robot.record, [0]

    def record(name, *args):
        orig(name, *args)
        if name == "servoL":
            servos[0] += 1
            if servos[0] == 5:
                robot.fault_after_polls = (robot.polls + 2, kind)

    robot.record = record
    return lambda: setattr(robot, "record", orig)


@pytest.mark.parametrize("kind", ["protective", "estop", "disconnect"])
def test_resume_needs_the_operators_reset_then_reconnects_and_observes_first(rig, fake_cell, kind):
    ex, be, latch, cam = rig
    left = fake_cell.robots[LEFT]
    with ex.watching():
        ex.execute(Grasp("left"))
        undo = fault_mid_stroke(left, kind)
        with pytest.raises(ExecutorStopped):
            ex.execute(left_stroke())
        undo()
    assert latch.tripped and ex.holding["left"]
    assert not be.arms_clear()  # the stop shows on the arm, or it cannot be read at all
    if kind == "disconnect":
        left.restore_network()
    else:
        left.clear()  # on the pendant; the control script stays ended
    assert be.status("left").ok is False

    # cleared on the arm but not by the operator: nothing connects, nothing moves
    t_wait = time.monotonic()
    reads = len(cam.reads)
    with pytest.raises(StoppedLatched), ex.watching():
        ex.observe()
    with pytest.raises(StoppedLatched):
        be.reconnect()
    assert after(fake_cell, t_wait, CONNECTS | fake_cell.MOTION_COMMANDS) == []
    assert len(cam.reads) == reads

    # the operator's reset, after reading the arms' stop state (a read-only probe at most)
    assert be.arms_clear()
    assert after(fake_cell, t_wait, {"connect_control"}) == []
    latch.reset("ada", acknowledge=True, arms_clear=be.arms_clear())
    t_reset = time.monotonic()
    with ex.watching():  # what `sheepdog robot` runs the loop in
        ex.observe()
        ex.execute(left_stroke())  # the tool is still on the left arm: no grasp
        ex.execute(Release("left"))
    assert not latch.tripped and not ex.holding["left"]
    reconnects = after(fake_cell, t_reset, {"connect_control"})
    assert [e[1] for e in reconnects] == [LEFT]  # only the arm that lost its script or link
    set_tcp = after(fake_cell, t_reset, {"setTcp"}, LEFT)
    strokes = after(fake_cell, t_reset, {"servoL"}, LEFT)
    moves = after(fake_cell, t_reset, {"moveL"}, LEFT)
    # the push ends lifted: its tool is parked out of the view, then the release's rack move
    assert strokes and len(moves) == 2 and moves[0][0] > strokes[-1][0]
    # a fresh observation, taken after the reconnect and before the stroke
    fresh = [t for t in cam.reads if t > t_reset]
    assert fresh and set_tcp[0][0] < fresh[0] < strokes[0][0]


def test_reconnect_refused_while_the_arm_is_still_stopped(rig, fake_cell):
    ex, be, latch, cam = rig
    fake_cell.robots[RIGHT].inject("protective")
    assert not be.arms_clear()
    with pytest.raises(StoppedLatched, match="pendant"):
        latch.reset("ada", acknowledge=True, arms_clear=be.arms_clear())
    fake_cell.robots[RIGHT].clear()
    latch.reset("ada", acknowledge=True, arms_clear=be.arms_clear())
    t0 = time.monotonic()
    be.reconnect()
    assert [e[1] for e in after(fake_cell, t0, {"connect_control"})] == [RIGHT]
    assert be.status("right").ok and be.status("left").ok


def test_a_refused_connection_is_a_fault_that_latches(rig, fake_cell):
    ex, be, latch, cam = rig
    left = fake_cell.robots[LEFT]
    left.inject("disconnect")
    with pytest.raises(RobotFault, match="connection refused"):
        be.reconnect()
    assert latch.tripped and "connect failed" in latch.record.reason


def test_wait_cleared_returns_on_the_reset_here_or_in_another_process(tmp_path):
    latch = StopLatch()
    assert latch.wait_cleared(timeout_s=0)
    latch.trip("protective stop")
    assert latch.wait_cleared(timeout_s=0.05) is False
    threading.Timer(0.1, lambda: latch.reset("ada", True, True)).start()
    assert latch.wait_cleared(timeout_s=5, poll_s=0.01) and not latch.tripped

    path = tmp_path / "stop.json"
    here = StopLatch(path=path)
    here.trip("e-stop")
    other = StopLatch(path=path)  # e.g. `sheepdog robot --reset-stop ada`
    assert other.tripped
    other.reset("ada", True, True)
    assert here.wait_cleared(timeout_s=5, poll_s=0.01) and not here.tripped


def test_a_stop_whose_file_was_never_written_waits_for_a_reset_here(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    latch = StopLatch(path=blocker / "stop.json")  # the parent is a file: writing fails
    latch.trip("protective stop")
    assert latch.tripped
    assert latch.wait_cleared(timeout_s=0.1, poll_s=0.01) is False
