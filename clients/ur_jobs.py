"""Motion jobs that run on one arm's RTDE worker thread (see ``clients.ur_rtde_backend``).

A job owns the arm's interfaces while it runs: it sends the motion, polls the arm's safety
state and progress, kicks the controller-side RTDE watchdog, honours the abort flag and its
deadline, and raises RobotFault / DeadlineExceeded on any fault. Interfaces follow ur_rtde
1.6.5: ``moveL(path, asynchronous)``, ``getAsyncOperationProgress()`` (>= 0 while running,
toggling -1/-2 at each end), ``servoL(pose, v, a, t, lookahead, gain)`` with
``initPeriod()``/``waitPeriod()``, and ``servoStop`` before any later move command.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from clients.backend import SAFETY_MODES_OK
from clients.deadline import CallWorker
from clients.errors import DeadlineExceeded, RobotFault

Kick = Callable[[Any], None]


class ArmLink:
    """One arm's connection state: its worker, interfaces and flags (shared with its jobs)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.worker = CallWorker(name)
        self.control: Any = None
        self.receive: Any = None
        self.abort = threading.Event()
        self.servoing = False
        self.ready = False  # connected and TCP set
        self.watchdog_armed = False
        self.watchdog_error = ""
        self.busy = False  # a motion job is queued or running (it kicks the watchdog itself)


def check_link(name: str, r: Any, c: Any) -> None:
    """Raise RobotFault unless the arm is connected, running our script and not stopped."""
    if not (r.isConnected() and c.isConnected()):
        raise RobotFault(f"{name} arm disconnected")
    # a stop also ends the script: name the stop, the cause, before the stopped script
    if r.isEmergencyStopped():
        raise RobotFault(f"{name} arm emergency-stopped")
    if r.isProtectiveStopped():
        raise RobotFault(f"{name} arm protective-stopped")
    mode = int(r.getSafetyMode())
    if mode not in SAFETY_MODES_OK:
        raise RobotFault(f"{name} arm in safety mode {mode}")
    if not c.isProgramRunning():
        raise RobotFault(f"{name} arm: the RTDE control script is not running (stopped?)")


def make_kicker(hz: float) -> Kick:
    """A function kicking the RTDE watchdog from inside a job, at most at 4x its rate."""
    last = [0.0]

    def kick(c: Any) -> None:
        now = time.monotonic()
        if hz > 0 and now - last[0] > 0.25 / hz:
            last[0] = now
            c.kickWatchdog()

    return kick


def movel_job(
    a: ArmLink,
    path: list[list[float]],
    deadline_s: float,
    poll_s: float,
    decel_mps2: float,
    kick: Kick,
) -> None:
    """Send ``path`` as one asynchronous blended moveL and supervise it to its end."""
    c, r, name = a.control, a.receive, a.name
    start = time.monotonic()
    try:
        before = c.getAsyncOperationProgress()
        if not c.moveL(path, True):
            raise RobotFault(f"{name} arm refused moveL path (returned False)")
        started = False
        while True:
            check_link(name, r, c)
            if a.abort.is_set():
                raise RobotFault(f"{name} arm: motion aborted")
            progress = c.getAsyncOperationProgress()
            if progress >= 0:
                started = True
            elif started or progress != before:
                break  # an async operation ended (ur_rtde toggles -1/-2 at each end)
            if time.monotonic() - start > deadline_s:
                c.stopL(decel_mps2, False)
                raise DeadlineExceeded(f"{name} arm: path overran {deadline_s:.2f} s")
            kick(c)
            time.sleep(poll_s)
        check_link(name, r, c)
    finally:
        a.busy = False


def servo_job(
    a: ArmLink,
    samples: np.ndarray,
    dt_s: float,
    lookahead_gain: tuple[float, float],
    deadline_s: float,
    decel_mps2: float,
    kick: Kick,
) -> None:
    """Stream ``samples`` (m, 6) with servoL, one per controller period, then servoStop."""
    c, r, name = a.control, a.receive, a.name
    lookahead_s, gain = lookahead_gain
    start = time.monotonic()
    a.servoing = True
    try:
        for pose in samples:
            t0 = c.initPeriod()
            if a.abort.is_set():
                raise RobotFault(f"{name} arm: motion aborted")
            if not c.servoL(list(map(float, pose)), 0.0, 0.0, dt_s, lookahead_s, gain):
                raise RobotFault(f"{name} arm refused servoL (returned False)")
            check_link(name, r, c)
            if time.monotonic() - start > deadline_s:
                raise DeadlineExceeded(f"{name} arm: servo path overran {deadline_s:.2f} s")
            kick(c)
            c.waitPeriod(t0)
    finally:
        c.servoStop(decel_mps2)  # required before any later move command
        a.servoing = False
        a.busy = False
