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
from clients.executor import Executor
from clients.planning import PlanResult
from clients.safety import SafetyGuard, StopLatch
from clients.ur_rtde_backend import UrRtdeBackend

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


class LeftStrokes:
    """Always the same herd stroke, reached by the left arm (y = +0.15 m)."""

    def plan_image(self, image, H, start=None):
        xs = np.linspace(-0.25, -0.05, 10)
        states = np.column_stack([xs, np.full(10, 0.15), np.zeros(10)])
        return PlanResult("herd", 0.5, states, "optimal", 0.1, ())

    def plan_particles(self, centres, radius, start=None):
        return self.plan_image(None, None)


def after(fake, t0, names, host=None):
    return [e for e in fake.log if e[0] > t0 and e[2] in names and (host is None or e[1] == host)]


@pytest.fixture
def rig(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    latch, guard = StopLatch(), SafetyGuard(cfg)
    be = UrRtdeBackend(cfg, guard, latch, fake_cell.control_factory, fake_cell.receive_factory)
    cam = TimedCam()
    ex = Executor(cfg, be, cam, LeftStrokes(), guard, latch)
    be.connect()
    yield ex, be, latch, cam
    be.close()


def fault_on_second_move(robot, kind):
    """Inject ``kind`` while the left arm runs its second moveL (the stroke after the rack)."""
    orig, moves = robot.record, [0]

    def record(name, *args):
        orig(name, *args)
        if name == "moveL":
            moves[0] += 1
            if moves[0] == 2:
                robot.fault_after_polls = (robot.polls + 2, kind)

    robot.record = record
    return lambda: setattr(robot, "record", orig)


@pytest.mark.parametrize(
    ("kind", "said"), [("protective", "protective"), ("estop", "emergency"), ("disconnect", "disc")]
)
def test_resume_needs_the_operators_reset_then_reconnects_and_observes_first(
    rig, fake_cell, kind, said
):
    ex, be, latch, cam = rig
    left = fake_cell.robots[LEFT]
    undo = fault_on_second_move(left, kind)
    report = ex.run(3)
    undo()
    assert report.stopped and said in report.stopped and report.cycles == ()
    assert ex.holding == "left"
    assert not be.arms_clear()  # the stop shows on the arm, or it cannot be read at all
    if kind == "disconnect":
        left.restore_network()
    else:
        left.clear()  # on the pendant; the control script stays ended
    assert be.status("left").ok is False

    # cleared on the arm but not by the operator: nothing connects, nothing moves
    t_wait = time.monotonic()
    reads = len(cam.reads)
    again = ex.run(1)
    assert again.stopped == report.stopped and again.cycles == ()
    with pytest.raises(StoppedLatched):
        be.reconnect()
    assert after(fake_cell, t_wait, CONNECTS | fake_cell.MOTION_COMMANDS) == []
    assert len(cam.reads) == reads

    # the operator's reset, after reading the arms' stop state (a read-only probe at most)
    assert be.arms_clear()
    assert after(fake_cell, t_wait, {"connect_control"}) == []
    latch.reset("ada", acknowledge=True, arms_clear=be.arms_clear())
    t_reset = time.monotonic()
    resumed = ex.run(1)
    assert resumed.stopped is None and len(resumed.cycles) == 1
    reconnects = after(fake_cell, t_reset, {"connect_control"})
    assert [e[1] for e in reconnects] == [LEFT]  # only the arm that lost its script or link
    set_tcp = after(fake_cell, t_reset, {"setTcp"}, LEFT)
    strokes = after(fake_cell, t_reset, {"moveL"}, LEFT)
    # the tool was still on the left arm: no grasp, the stroke, then the tool back at the end
    assert len(strokes) == 2 and ex.holding is None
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


def test_the_one_loops_robot_executor_resumes_only_after_the_reset(
    example_dict, fake_cell, make_config
):
    """``RobotExecutor.watching()`` (what ``sheepdog robot`` runs the loop in) reconnects the
    stopped arm only after the operator's reset; its first observation is taken after that."""
    from clients.robot_executor import RobotExecutor

    cfg = make_config(example_dict)
    latch, guard = StopLatch(), SafetyGuard(cfg)
    be = UrRtdeBackend(cfg, guard, latch, fake_cell.control_factory, fake_cell.receive_factory)
    cam = TimedCam()
    left = fake_cell.robots[LEFT]
    with be:
        ex = RobotExecutor(cfg, be, cam, guard, latch)
        left.inject("protective")
        latch.trip("left arm protective-stopped")
        left.clear()
        t0 = time.monotonic()
        with pytest.raises(StoppedLatched), ex.watching():
            ex.observe()
        assert after(fake_cell, t0, CONNECTS) == [] and cam.reads == []
        latch.reset("ada", acknowledge=True, arms_clear=be.arms_clear())
        with ex.watching():
            ex.observe()
        (reconnect,) = after(fake_cell, t0, {"connect_control"})
        assert reconnect[1] == LEFT and cam.reads[0] > reconnect[0]
        assert be.status("left").ok and not latch.tripped
