"""Opt-in: UrRtdeBackend against URSim (``universalrobots/ursim_cb3``, ``ROBOT_MODEL=UR3``).

Skipped unless Docker is installed and ``SHEEPDOG_URSIM_HOST`` names a running URSim (for
example ``docker compose -f docker/compose.yaml up ursim`` and ``SHEEPDOG_URSIM_HOST=127.0.0.1``).
The fixture powers the simulated arm on and releases its brakes through the dashboard
server; the product code never does that, nor unlocks a protective stop.
Protective stops and e-stops are covered against the fake (URSim cannot be e-stopped from a
test without the pendant).
"""

from __future__ import annotations

import copy
import os
import shutil
import time

import numpy as np
import pytest

from clients.safety import SafetyGuard, StopLatch
from tests.clients.conftest import tcp_path

HOST = os.environ.get("SHEEPDOG_URSIM_HOST", "")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not HOST or shutil.which("docker") is None,
        reason="URSim suite: set SHEEPDOG_URSIM_HOST and have Docker with the URSim image",
    ),
]


@pytest.fixture(scope="module")
def ursim_ready():
    import dashboard_client

    dash = dashboard_client.DashboardClient(HOST)
    dash.connect()
    dash.closeSafetyPopup()
    dash.powerOn()
    time.sleep(2.0)
    dash.brakeRelease()
    time.sleep(3.0)
    yield dash
    dash.disconnect()


@pytest.fixture
def one_arm_config(custom_dict):
    """One arm of the example's custom (upright) mount: the ready pose below is for it."""
    from clients.config import parse_config

    d = copy.deepcopy(custom_dict)
    d["arms"] = {"left": dict(d["arms"]["left"], host=HOST)}
    d["safety"].update(connect_timeout_s=30.0, motion_timeout_min_s=20.0)
    return parse_config(d)


def _ready_pose(cfg, backend):
    """Move (test set-up, not product code) above the stroke start with moveJ_IK."""
    from rtde_control import RTDEControlInterface

    c = RTDEControlInterface(HOST)
    c.setTcp(list(cfg.tool.tcp))
    c.moveJ_IK([0.26, -0.12, 0.10, 2.2214, 2.2214, 0.0], 0.5, 0.5)
    c.stopScript()
    c.disconnect()


def _stroke(cfg):
    """A straight 0.15 m stroke's TCP poses at working height, lowered onto from the ready
    pose (base (0.26, -0.12, 0.10), straight above its start) so the stream starts there."""
    states = np.column_stack([np.linspace(-0.20, -0.05, 5), np.full(5, 0.12), np.zeros(5)])
    poses = tcp_path(cfg, states)
    lead = poses[:1].copy()
    lead[0, 2] = 0.10
    return np.vstack([lead, poses])


def _times(poses, speed_mps):
    d = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d) / speed_mps])


def test_stroke_reaches_its_target(ursim_ready, one_arm_config):
    import rtde_receive

    from clients.ur_rtde_backend import UrRtdeBackend

    cfg = one_arm_config
    _ready_pose(cfg, None)
    latch = StopLatch()
    stroke = _stroke(cfg)
    with UrRtdeBackend(cfg, SafetyGuard(cfg), latch) as be:
        be.execute_stroke("left", stroke, _times(stroke, 0.05))
    assert not latch.tripped
    r = rtde_receive.RTDEReceiveInterface(HOST)
    tcp = np.array(r.getActualTCPPose())
    r.disconnect()
    expect = stroke[-1, :3]
    np.testing.assert_allclose(tcp[:3], expect, atol=0.002)


def test_program_stopped_mid_path_is_seen_and_latched(ursim_ready, one_arm_config):
    import threading

    from clients.errors import RobotFault, StoppedLatched
    from clients.ur_rtde_backend import UrRtdeBackend

    cfg = one_arm_config
    _ready_pose(cfg, None)
    latch = StopLatch()
    with UrRtdeBackend(cfg, SafetyGuard(cfg), latch) as be:

        def stop_from_the_dashboard():
            time.sleep(1.0)
            ursim_ready.stop()  # like pressing stop on the pendant

        threading.Thread(target=stop_from_the_dashboard, daemon=True).start()
        with pytest.raises(RobotFault):
            be.execute_stroke("left", _stroke(cfg), _times(_stroke(cfg), 0.02))
        assert latch.tripped
        with pytest.raises(StoppedLatched):
            be.execute_stroke("left", _stroke(cfg), _times(_stroke(cfg), 0.02))
