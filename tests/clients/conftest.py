"""Shared fixtures: the example config as a dict, and a stateful fake of ur_rtde's interfaces.

The fake models what the executor relies on (ur_rtde 1.6.5 behaviour, NOTES.md): commands
return False while protective-stopped or e-stopped, async operations report progress >= 0
while running and toggle -1/-2 when one ends, the constructor can hang (as it waits up to
60 s for its script on a real controller).

Stops and connection losses are stateful, as on a controller: a protective stop or e-stop
also ends the RTDE control script, and clearing it on the pendant (:meth:`FakeRobot.clear`)
does not restart the script: only a new control interface does. A connection loss
(``inject("disconnect")``) leaves the interfaces that existed dead for good, even once the
network is back (:meth:`FakeRobot.restore_network`); while it is down, connecting raises
``RuntimeError`` as ur_rtde's constructors do.
"""

from __future__ import annotations

import copy
import threading
import time
import tomllib
from pathlib import Path

import pytest

from clients.config import CellConfig, parse_config

EXAMPLE = Path(__file__).resolve().parents[2] / "clients" / "cell.example.toml"

#: Commands that make an arm move (or change what it would do); never allowed after a fault.
MOTION_COMMANDS = {"moveL", "movePath", "moveJ", "servoL", "speedL", "setTcp"}
STOP_COMMANDS = {"stopL", "servoStop", "stopScript"}


@pytest.fixture
def example_dict() -> dict:
    return tomllib.loads(EXAMPLE.read_text())


#: The custom mount the example documents in a comment (a cell built differently: bases
#: standing upright on the table at (-0.08, +-0.38, 0)), for both arms.
CUSTOM_MOUNTS = {
    "left": {
        "custom_mount": True,
        "T_base_table": [
            [0.0, -1.0, 0.0, 0.38],
            [1.0, 0.0, 0.0, 0.08],
            [0, 0, 1.0, 0],
            [0, 0, 0, 1.0],
        ],
        "rack_pose": [0.10, -0.25, 0.05, 3.1416, 0.0, 0.0],
        "reach_max_m": 0.50,
    },
    "right": {
        "custom_mount": True,
        "T_base_table": [
            [0.0, 1.0, 0.0, 0.38],
            [-1.0, 0.0, 0.0, -0.08],
            [0, 0, 1.0, 0],
            [0, 0, 0, 1.0],
        ],
        "rack_pose": [0.10, 0.25, 0.05, 3.1416, 0.0, 0.0],
        "reach_max_m": 0.50,
    },
}


def with_custom_mounts(data: dict) -> dict:
    """The example config on the cell with custom (upright) mounts."""
    d = copy.deepcopy(data)
    for arm, keys in CUSTOM_MOUNTS.items():
        d["arms"][arm].update(copy.deepcopy(keys))
    return d


def tcp_path(cfg: CellConfig, states, arm: str = "left"):
    """TCP poses (n, 6) in ``arm``'s base frame for a table path (n, 3) ``[x, y, heading]``
    at working height, approved by the guard together with its lifted ends."""
    import numpy as np

    from clients.poses import tool_path_to_tcp_poses
    from clients.safety import SafetyGuard

    a, tool = cfg.arms[arm], cfg.tool
    poses = tool_path_to_tcp_poses(states, a.T_base_table, tool.height_m, tool.yaw_offset_rad)
    lifted = poses[[0, -1]].copy()
    lifted[:, :3] += a.T_base_table[:3, 2] * tool.lift_m
    SafetyGuard(cfg).check_poses(arm, np.concatenate([poses, lifted]))
    return poses


@pytest.fixture
def custom_dict(example_dict) -> dict:
    """The example config with ``CUSTOM_MOUNTS``: tests whose hand-built poses describe that
    cell."""
    return with_custom_mounts(example_dict)


def fast_config(data: dict) -> CellConfig:
    """The example config with short deadlines for tests."""
    d = copy.deepcopy(data)
    d["safety"].update(
        connect_timeout_s=0.3,
        call_timeout_s=0.3,
        motion_timeout_min_s=1.0,
        poll_period_s=0.002,
        watchdog_timeout_s=0.5,
    )
    return parse_config(d)


class FakeRobot:
    """State of one simulated controller (shared by its control and receive interfaces)."""

    def __init__(self, host: str, log: list) -> None:
        self.host = host
        self.log = log
        self.connected = True
        self.safety_mode = 1
        self.protective = False
        self.estop = False
        self.connect_hang: threading.Event | None = None
        self.refuse: set[str] = set()
        self.hang_calls: set[str] = set()
        self.fault_after_polls: tuple[int, str] | None = None  # (polls, "protective"|"estop"|...)
        self.polls = 0
        self.program_stopped = False
        self.stuck = False  # async operations never finish
        self.path: list = []
        self.tcp: list[float] | None = None  # the TCP pose the arm reports (set by a test)
        self.index = -1
        self.last_end = -1
        self.release = threading.Event()
        self.interfaces: list[FakeControl | FakeReceive] = []

    def record(self, name: str, *args: object) -> None:
        self.log.append((time.monotonic(), self.host, name, args))

    def stopped(self) -> bool:
        return self.protective or self.estop or self.safety_mode not in (1, 2)

    def inject(self, kind: str) -> None:
        if kind == "protective":
            self.protective, self.safety_mode = True, 3
            self.program_stopped = True  # the controller ends the running script
        elif kind == "estop":
            self.estop, self.safety_mode = True, 7
            self.program_stopped = True
        elif kind == "disconnect":
            self.connected = False
            for iface in self.interfaces:
                iface.dead = True
        elif kind == "program":
            self.program_stopped = True
        self.path, self.index = [], -1

    def clear(self) -> None:
        """The operator clears a protective stop or e-stop on the pendant (no script runs)."""
        self.record("pendant_clear")
        self.protective = self.estop = False
        self.safety_mode = 1

    def restore_network(self) -> None:
        """The network is back; interfaces from before the loss stay disconnected."""
        self.connected = True

    def open(self, iface: FakeControl | FakeReceive) -> None:
        """A new interface: refused while the network is down; a control interface uploads
        and starts the script unless the arm is stopped."""
        if not self.connected:
            raise RuntimeError(f"{self.host}: connection refused (network down)")
        if isinstance(iface, FakeControl) and not self.stopped():
            self.program_stopped = False
        self.interfaces.append(iface)


class FakeControl:
    def __init__(self, robot: FakeRobot) -> None:
        self.r = robot
        self.dead = False

    def _cmd(self, name: str, *args: object) -> bool:
        self.r.record(name, *args)
        if name in self.r.hang_calls:
            self.r.release.wait(30)
        return not (not self.isConnected() or self.r.stopped() or name in self.r.refuse)

    def setTcp(self, pose):
        return self._cmd("setTcp", list(pose))

    def setWatchdog(self, hz):
        return self._cmd("setWatchdog", hz)

    def kickWatchdog(self):
        return self._cmd("kickWatchdog")

    def moveL(self, path, asynchronous=False):
        ok = self._cmd("moveL", [list(p) for p in path], asynchronous)
        if ok:
            self.r.path, self.r.index = list(path), 0
            self.r.tcp = list(path[-1][:6])
        return ok

    def getAsyncOperationProgress(self):
        r = self.r
        r.polls += 1
        if r.fault_after_polls and r.polls >= r.fault_after_polls[0]:
            r.inject(r.fault_after_polls[1])
            r.fault_after_polls = None
        if r.index < 0 or not r.path:
            return r.last_end
        if r.stuck:
            return r.index
        if r.index >= len(r.path):
            r.path, r.index = [], -1
            r.last_end = -2 if r.last_end == -1 else -1
            return r.last_end
        out = r.index
        r.index += 1
        return out

    def servoL(self, pose, v, a, t, lookahead, gain):
        r = self.r
        r.polls += 1
        if r.fault_after_polls and r.polls >= r.fault_after_polls[0]:
            r.inject(r.fault_after_polls[1])
            r.fault_after_polls = None
        ok = self._cmd("servoL", list(pose), t, lookahead, gain)
        if ok:
            r.tcp = list(pose)
        return ok

    def servoStop(self, a=10.0):
        self.r.record("servoStop", a)
        return True

    def stopL(self, a=10.0, asynchronous=False):
        self.r.record("stopL", a)
        self.r.path, self.r.index = [], -1

    def initPeriod(self):
        return time.monotonic()

    def waitPeriod(self, t0):
        pass

    def isConnected(self):
        return self.r.connected and not self.dead

    def isProgramRunning(self):
        return self.isConnected() and not self.r.program_stopped

    def stopScript(self):
        self.r.record("stopScript")

    def disconnect(self):
        self.r.record("disconnect")


class FakeReceive:
    def __init__(self, robot: FakeRobot) -> None:
        self.r = robot
        self.dead = False

    def isConnected(self):
        return self.r.connected and not self.dead

    def getSafetyMode(self):
        return self.r.safety_mode

    def getActualTCPPose(self):
        if self.r.tcp is None:
            raise RuntimeError(f"{self.r.host}: the test put the arm nowhere (set FakeRobot.tcp)")
        return list(self.r.tcp)

    def isProtectiveStopped(self):
        return self.r.protective

    def isEmergencyStopped(self):
        return self.r.estop

    def disconnect(self):
        self.r.record("receive.disconnect")


class FakeCell:
    """Both controllers plus factories for UrRtdeBackend."""

    MOTION_COMMANDS = MOTION_COMMANDS

    def __init__(self, hosts: list[str]) -> None:
        self.log: list = []
        self.robots = {h: FakeRobot(h, self.log) for h in hosts}

    def control_factory(self, host: str, rate: float) -> FakeControl:
        r = self.robots[host]
        r.record("connect_control", rate)
        if r.connect_hang is not None:
            r.connect_hang.wait(30)
        iface = FakeControl(r)
        r.open(iface)
        return iface

    def receive_factory(self, host: str, rate: float) -> FakeReceive:
        r = self.robots[host]
        r.record("connect_receive", rate)
        iface = FakeReceive(r)
        r.open(iface)
        return iface

    def calls(self, host: str | None = None, names: set[str] | None = None) -> list:
        return [
            e
            for e in self.log
            if (host is None or e[1] == host) and (names is None or e[2] in names)
        ]

    def release_all(self) -> None:
        for r in self.robots.values():
            r.release.set()
            if r.connect_hang is not None:
                r.connect_hang.set()


@pytest.fixture
def fake_cell(example_dict):
    hosts = [a["host"] for a in example_dict["arms"].values()]
    cell = FakeCell(hosts)
    yield cell
    cell.release_all()


@pytest.fixture
def make_config():
    """``make_config(dict) -> CellConfig`` with short test deadlines."""
    return fast_config


@pytest.fixture
def example_path() -> Path:
    """Absolute path of ``clients/cell.example.toml``."""
    return EXAMPLE
