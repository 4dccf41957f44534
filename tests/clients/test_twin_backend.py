"""TwinBackend: the same guard as the real arms, twin refusals and arm faults as RobotFault."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clients.backend import ArmStatus
from clients.config import parse_config
from clients.errors import RobotFault, SafetyViolation, StoppedLatched
from clients.safety import SafetyGuard, StopLatch
from clients.twin_backend import TwinBackend


def poses(cfg, arm, table_xy, z=0.008):
    T = cfg.arms[arm].T_base_table
    rv, _ = cv2.Rodrigues(T[:3, :3] @ np.diag([1.0, -1.0, -1.0]))
    out = [np.concatenate([T[:3, :3] @ [x, y, z] + T[:3, 3], rv.ravel()]) for x, y in table_xy]
    return np.array(out)


TIMES = np.array([0.0, 3.0])  # seconds: well under the speed limit


@pytest.fixture
def twin(example_dict):
    cfg = parse_config(example_dict)
    latch = StopLatch()
    with TwinBackend(cfg, SafetyGuard(cfg), latch) as be:
        yield cfg, be, latch


def test_twin_refusal_is_a_fault_and_latches(twin):
    cfg, be, latch = twin
    be.move_rack("left", grasp=True)
    # inside our envelope (y up to 0.29) but off the twin's table (y up to 0.28)
    with pytest.raises(RobotFault, match="twin refused"):
        be.execute_stroke("left", poses(cfg, "left", [(-0.25, 0.2), (-0.25, 0.285)]), TIMES)
    assert latch.tripped and be.stops
    with pytest.raises(StoppedLatched):
        be.move_rack("left", grasp=False)


def test_guard_applies_to_the_twin_too(twin):
    cfg, be, latch = twin
    be.move_rack("left", grasp=True)
    with pytest.raises(SafetyViolation):
        be.execute_stroke("left", poses(cfg, "left", [(-0.1, 0.1), (-0.1, 0.1)], z=0.2), TIMES)


def test_injected_arm_fault(twin):
    cfg, be, latch = twin
    be.inject_fault("right", ArmStatus("right", True, 3, True, False))
    with pytest.raises(RobotFault, match="right arm protective-stopped"):
        be.move_rack("left", grasp=True)
    assert latch.tripped
