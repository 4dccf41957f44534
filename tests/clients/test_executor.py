"""The executor loop with test doubles, and with UrRtdeBackend over the fake RTDE."""

from __future__ import annotations

import copy
import time

import numpy as np

from clients.backend import ArmStatus, RobotBackend
from clients.camera import Frame
from clients.errors import ServiceFault
from clients.executor import Executor
from clients.planning import PlanResult
from clients.safety import SafetyGuard, StopLatch
from clients.ur_rtde_backend import UrRtdeBackend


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

    def execute_path(self, arm, poses_base, speed_mps, accel_mps2):
        self.calls.append(("path", arm, np.array(poses_base)))

    def execute_stroke(self, arm, poses_base, times_s):
        self.calls.append(("stroke", arm, np.array(poses_base), np.array(times_s)))

    def move_rack(self, arm, grasp):
        self.calls.append(("grasp" if grasp else "release", arm))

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


def straight(y, x0=-0.25, x1=-0.05, n=10):
    xs = np.linspace(x0, x1, n)
    return np.column_stack([xs, np.full(n, y), np.zeros(n)])


class Plans:
    """Serves a fixed list of refined paths (or exceptions)."""

    def __init__(self, items, delay_s=0.0):
        self.items, self.delay_s, self.i = list(items), delay_s, 0

    def plan_image(self, image, H, start=None):
        time.sleep(self.delay_s)
        item = self.items[min(self.i, len(self.items) - 1)]
        self.i += 1
        if isinstance(item, Exception):
            raise item
        return PlanResult("herd", 0.5, item, "optimal", 0.1, ())

    def plan_particles(self, centres, radius, start=None):
        return self.plan_image(None, None)


def make(cfg, plans, cam=None):
    latch = StopLatch()
    be = RecordingBackend(latch)
    ex = Executor(cfg, be, cam or Cam(), plans, SafetyGuard(cfg), latch)
    return ex, be, latch


def test_protocol_is_satisfied(example_dict, make_config):
    latch = StopLatch()
    assert isinstance(RecordingBackend(latch), RobotBackend)
    cfg = make_config(example_dict)
    assert isinstance(UrRtdeBackend(cfg, SafetyGuard(cfg), latch), RobotBackend)


def test_arms_are_chosen_by_reach_and_the_tool_is_handed_over(custom_dict, make_config):
    example_dict = custom_dict
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg, Plans([straight(0.15), straight(0.12), straight(-0.15)]))
    report = ex.run(3)
    assert report.stopped is None and report.finished == "cycles"
    kinds = [c[:2] for c in be.calls if c[0] != "stop"]
    assert kinds == [
        ("grasp", "left"),
        ("path", "left"),
        ("path", "left"),  # still reachable by the arm holding the tool
        ("release", "left"),
        ("grasp", "right"),
        ("path", "right"),
        ("release", "right"),  # tool back on the rack at the end of a normal run
    ]
    assert [c.arm for c in report.cycles] == ["left", "left", "right"]


def test_service_fault_stops_and_sends_nothing_more(example_dict, make_config):
    cfg = make_config(example_dict)
    plans = Plans([straight(0.15), ServiceFault("answered 503")])  # the fault persists
    ex, be, latch = make(cfg, plans)
    report = ex.run(5)
    assert plans.i == 3  # the failed plan was retried once (service.retries = 1), then stop
    assert "ServiceFault" in report.stopped and latch.tripped
    paths = [c for c in be.calls if c[0] == "path"]
    assert len(paths) == 1 and len(report.cycles) == 1
    assert be.calls[-2][0] == "stop" or be.calls[-1][0] == "stop"
    assert not any(c[0] == "release" for c in be.calls)  # no motion at all after the fault


def test_a_transient_service_fault_is_retried(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg, Plans([straight(0.15), ServiceFault("timeout"), straight(0.12)]))
    report = ex.run(2)
    assert report.stopped is None and len(report.cycles) == 2


def test_camera_lost_stops(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg, Plans([straight(0.15)]), cam=Cam(fail_after=1))
    report = ex.run(3)
    assert "camera unplugged" in report.stopped
    assert len([c for c in be.calls if c[0] == "path"]) == 1


def test_unreachable_plan_is_refused_before_any_motion(example_dict, make_config):
    cfg = make_config(example_dict)
    outside = straight(0.0, x0=-0.3, x1=0.35)  # runs far past the gate into the box
    ex, be, latch = make(cfg, Plans([outside]))
    report = ex.run(1)
    assert "no arm can execute" in report.stopped
    assert not [c for c in be.calls if c[0] in ("path", "grasp")]


def test_arm_fault_seen_before_moving(example_dict, make_config):
    cfg = make_config(example_dict)
    ex, be, latch = make(cfg, Plans([straight(0.15)]))
    be.statuses["right"] = ArmStatus("right", True, 7, False, True)
    report = ex.run(1)
    assert "emergency" in report.stopped
    assert not [c for c in be.calls if c[0] in ("path", "grasp")]


def test_stalled_loop_trips_the_watchdog(example_dict, make_config):
    d = copy.deepcopy(example_dict)
    d["service"]["timeout_s"] = 0.1  # the planner below ignores it and blocks for longer
    cfg = make_config(d)
    ex, be, latch = make(cfg, Plans([straight(0.15)], delay_s=2.5))
    report = ex.run(1)
    assert "watchdog" in report.stopped
    assert not [c for c in be.calls if c[0] in ("path", "grasp")]


def test_whole_loop_over_fake_rtde_with_a_protective_stop(example_dict, fake_cell, make_config):
    cfg = make_config(example_dict)
    tripped_at = []
    latch = StopLatch(on_trip=[lambda reason: tripped_at.append(time.monotonic())])
    guard = SafetyGuard(cfg)
    be = UrRtdeBackend(cfg, guard, latch, fake_cell.control_factory, fake_cell.receive_factory)
    plans = Plans([straight(0.15), straight(0.12), straight(0.1)], delay_s=0.3)
    left = fake_cell.robots["192.0.2.11"]
    with be:
        ex = Executor(cfg, be, Cam(), plans, guard, latch)
        orig = left.record
        state = {"moves": 0}

        def record(name, *args):
            orig(name, *args)
            if name == "moveL":
                state["moves"] += 1
                if state["moves"] == 3:  # the second stroke (after the rack move)
                    left.fault_after_polls = (left.polls + 2, "protective")

        left.record = record
        report = ex.run(3)
    assert "protective" in report.stopped
    assert len(report.cycles) == 1
    assert len(fake_cell.calls(None, {"moveL"})) == 3  # rack, stroke 1, stroke 2: no more
    assert fake_cell.calls("192.0.2.12", {"stopL"})
    # the controller-side watchdog: armed once per arm by the loop, kicked while it runs,
    # and no longer kicked after the stop (so the controller ends the script by itself)
    for host in ("192.0.2.11", "192.0.2.12"):
        assert len(fake_cell.calls(host, {"setWatchdog"})) == 1
    kicks = fake_cell.calls("192.0.2.12", {"kickWatchdog"})
    assert kicks and all(e[0] < tripped_at[0] for e in kicks)
