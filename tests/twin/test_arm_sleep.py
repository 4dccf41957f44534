"""The UR3 multibodies sleep in Bullet (``twin.arms.ARM_ASLEEP``): they never move between
two joint resets, and a reset still places every link exactly where the DH forward
kinematics put it, with its bounding box and closest points (what the touch count and the
dormancy read) there too."""

from __future__ import annotations

import numpy as np
import pytest

from planner.kinematics import fk_batch
from twin.arms import FLANGE_LINK, JOINTS

ARMS = ("left", "right")


@pytest.fixture(scope="module")
def arms_cell():
    from twin.cell import CellConfig, HerdingCell

    cell = HerdingCell(CellConfig(mode="arms", particles=74))
    cell.reset(seed=2)
    yield cell
    cell.close()


def _joint_q(cell, arm: str) -> np.ndarray:
    rid = cell._rig.robots[arm]
    return np.array([s[0] for s in cell.client.getJointStates(rid, JOINTS)])


@pytest.mark.parametrize("arm", ARMS)
def test_a_parked_arm_does_not_move_over_physics_steps(arms_cell, arm):
    """Gravity acts on the links, yet 240 steps (1 s) leave the joints exactly where they
    are, at rest (the joint motors hold them only through the first step, before the arm's
    links are marked asleep: within 1e-4 rad of the parked joints)."""
    cell = arms_cell
    before = _joint_q(cell, arm)
    np.testing.assert_allclose(before, cell._rig.q[arm], atol=1e-4)
    for _ in range(240):
        cell.client.stepSimulation()
    np.testing.assert_array_equal(_joint_q(cell, arm), before)
    rid = cell._rig.robots[arm]
    velocities = [s[1] for s in cell.client.getJointStates(rid, JOINTS)]
    assert velocities == [0.0] * 6


@pytest.mark.parametrize("arm", ARMS)
def test_a_reset_places_the_sleeping_arm_at_the_dh_pose(arms_cell, arm):
    """After ``_set_q`` and a step, the flange link's frame is the mount pose times the DH
    forward kinematics of the joints (to 1e-7 m and rad: the mount quaternion goes through
    PyBullet), and each link's bounding box is centred on its cylinder's centre (the link's
    centre of mass in ur3.urdf) where the reset put it."""
    cell, rng = arms_cell, np.random.default_rng(7)
    rig, c = cell._rig, cell.client
    rid, model = rig.robots[arm], rig.kin[arm].model
    parked = rig.q[arm].copy()
    try:
        for _ in range(5):
            q = parked + rng.uniform(-0.6, 0.6, 6)
            rig._set_q(arm, q)
            c.stepSimulation()
            T = model.T_table_base @ fk_batch(model.kin, q[None])[0]
            pos, orn = c.getLinkState(rid, FLANGE_LINK, computeForwardKinematics=True)[4:6]
            R = np.array(c.getMatrixFromQuaternion(orn)).reshape(3, 3)
            np.testing.assert_allclose(pos, T[:3, 3], atol=1e-7)
            np.testing.assert_allclose(R, T[:3, :3], atol=1e-7)
            for link in range(1, FLANGE_LINK):
                lo, hi = c.getAABB(rid, link)
                centre = c.getLinkState(rid, link)[0]
                np.testing.assert_allclose((np.add(lo, hi)) / 2, centre, atol=1e-7)
    finally:
        rig._set_q(arm, parked)


def test_a_candy_inside_a_link_of_the_sleeping_arm_is_touched(arms_cell):
    """A particle put at the forearm cylinder's centre (its centre of mass in ur3.urdf) of
    an arm moved by joint resets only is found by the link's closest points and counted
    once."""
    cell = arms_cell
    rig, c = cell._rig, cell.client
    body = int(cell._world.particles[0])
    rid = rig.robots["left"]
    q = rig.q["left"] + np.array([0.3, 0.2, -0.2, 0.0, 0.0, 0.0])
    rig._set_q("left", q)
    centre = c.getLinkState(rid, 3)[0]
    c.resetBasePositionAndOrientation(body, centre, [0, 0, 0, 1])
    assert c.getClosestPoints(rid, body, 0.0, linkIndexA=3)
    before = len(rig.link_touches["left"])
    rig._play("left", np.array([q]))
    assert body in rig.link_touches["left"]
    assert len(rig.link_touches["left"]) == before + 1
