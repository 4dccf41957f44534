"""UR3 kinematics: the URDF's FK equals the DH model; the closed-form IK inverts it."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pybullet_utils import bullet_client

from planner.kinematics import UR3Kinematics
from twin.assets import urdf_path

KIN = UR3Kinematics()
angles = st.lists(st.floats(-np.pi, np.pi), min_size=6, max_size=6).map(np.array)


def test_zero_pose_matches_published_geometry():
    # At q = 0 the UR arm lies stretched along -x: flange at (a2 + a3, -(d4 + d6), d1 - d5).
    T = KIN.fk(np.zeros(6))
    expected = [-0.24365 - 0.21325, -(0.11235 + 0.0819), 0.1519 - 0.08535]
    np.testing.assert_allclose(T[:3, 3], expected, atol=1e-12)


def test_urdf_fk_matches_dh_at_random_configurations():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        robot = c.loadURDF(str(urdf_path("ur3")), useFixedBase=True)
        rng = np.random.default_rng(7)
        for _ in range(200):
            q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
            for j in range(6):
                c.resetJointState(robot, j, q[j])
            state = c.getLinkState(robot, 6, computeForwardKinematics=True)
            T = KIN.fk(q)
            assert np.linalg.norm(np.array(state[4]) - T[:3, 3]) < 1e-6
            R = np.array(c.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            np.testing.assert_allclose(R, T[:3, :3], atol=1e-6)
    finally:
        c.disconnect()


def test_urdf_joint_limits_follow_the_ur3_spec():
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        robot = c.loadURDF(str(urdf_path("ur3")), useFixedBase=True)
        limits = [c.getJointInfo(robot, j)[8:12] for j in range(6)]
    finally:
        c.disconnect()
    for j, (lo, hi, _effort, vel) in enumerate(limits):
        assert lo == pytest.approx(-2 * np.pi) and hi == pytest.approx(2 * np.pi)
        assert vel == pytest.approx(np.radians(180 if j < 3 else 360))


@settings(max_examples=60)
@given(angles)
def test_ik_returns_the_configuration_it_came_from(q):
    assume(abs(np.sin(q[2])) > 1e-3)  # not stretched straight (elbow singularity)
    T = KIN.fk(q)
    sols = KIN.ik(T)
    assert len(sols) >= 1
    for s in sols:  # every solution reaches the pose
        np.testing.assert_allclose(KIN.fk(s), T, atol=1e-6)
    wrapped = (sols - q + np.pi) % (2 * np.pi) - np.pi
    if abs(np.sin(q[4])) > 1e-3:  # away from the wrist singularity q is among them
        assert np.min(np.linalg.norm(wrapped, axis=1)) < 1e-6


def test_ik_nearest_stays_close_and_within_limits():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        got = KIN.ik_nearest(KIN.fk(q), q + rng.normal(0, 0.01, 6))
        assert got is not None
        assert np.all(np.abs(got) <= 2 * np.pi)
        if abs(np.sin(q[4])) > 1e-2:
            np.testing.assert_allclose(got, q, atol=1e-6)


def test_out_of_reach_pose_has_no_solution():
    T = np.eye(4)
    T[:3, 3] = [0.8, 0.0, 0.1]  # beyond |a2| + |a3| + offsets
    assert KIN.ik(T).shape == (0, 6)
    assert KIN.ik_nearest(T, np.zeros(6)) is None


@settings(max_examples=40, deadline=None)
@given(st.lists(angles, min_size=1, max_size=12))
def test_batched_ik_gives_ik_solutions_in_ik_order(qs):
    """``ik_batch`` on many targets returns, per target, exactly the solutions of the scalar
    ``ik`` in the same order; each one's FK reproduces the target (independent check)."""
    from planner.kinematics import fk_batch, ik_batch

    T = np.array([KIN.fk(q) for q in qs])
    sols, valid = ik_batch(KIN, T)
    for i, target in enumerate(T):
        ref = KIN.ik(target)
        got = sols[i][valid[i]]
        assert got.shape == ref.shape
        np.testing.assert_allclose(got, ref, atol=1e-6)  # arccos near 1: ~1e-8 apart
        if len(got):
            np.testing.assert_allclose(
                fk_batch(KIN, got), np.broadcast_to(target, (len(got), 4, 4)), atol=1e-6
            )
        assert np.all(np.isnan(sols[i][~valid[i]]))


def test_batched_nearest_path_equals_pose_by_pose_ik_nearest():
    """Along a stroke-like tool path the chained batch IK picks the same joints as calling
    ``ArmModel.nearest`` pose by pose from the previous solution; a pose out of reach is
    reported by its index."""
    from planner.cell_layout import default_layout
    from planner.reach import ArmModel

    layout = default_layout()
    model = ArmModel(layout.mount("left"), layout)
    n = 300
    poses = np.column_stack(
        [np.linspace(-0.25, 0.15, n), np.linspace(-0.05, 0.12, n), np.full(n, 0.002),
         np.linspace(-1.0, 2.5, n)]
    )  # fmt: skip
    q = model.nearest(poses[0], np.zeros(6))
    expected = []
    for p in poses:
        q = model.nearest(p, q)
        expected.append(q)
    q0 = expected[0]
    got, bad = model.nearest_path(poses, q0)
    assert bad == -1
    np.testing.assert_allclose(got, np.array(expected), atol=1e-9)
    far = poses.copy()
    far[200:, 0] = 1.5  # out of reach from pose 200 on
    none, bad = model.nearest_path(far, q0)
    assert none is None and bad == 200


def _chain_one_by_one(sols, valid, q0, limit):
    """The chain as ``ik_nearest`` builds it, set after set (the reference)."""
    w = np.array([3, 3, 2, 1, 1, 1.0])
    out, q_ref = [], np.asarray(q0, dtype=float)
    for i in range(sols.shape[0]):
        cand = sols[i][valid[i]]
        if cand.shape[0] == 0:
            return None, i
        shifted = q_ref + (cand - q_ref + np.pi) % (2 * np.pi) - np.pi
        over = np.abs(shifted) > 2 * np.pi
        shifted = np.where(over, shifted - np.sign(shifted) * 2 * np.pi, shifted)
        q = shifted[int(np.argmin(np.sum((shifted - q_ref) ** 2 * w, axis=1)))]
        if np.any(np.abs(q) > limit):
            return None, i
        out.append(q)
        q_ref = q
    return np.array(out).reshape(-1, 6), -1


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 60),
    st.integers(1, 8),
    st.floats(0.0, 0.6),
    st.floats(-8.0, 8.0),
    st.integers(0, 2**31 - 1),
    st.sampled_from([2 * np.pi, 3.5]),
)
def test_nearest_chain_equals_the_set_by_set_chain_to_the_bit(n, k, drop, spin, seed, limit):
    """Solution sets along a winding path (joint 6 turning up to +-8 rad, so the chain
    unwraps past +-pi and meets the +-2 pi shift; other branches jumping about; some sets
    missing solutions or empty): the batched chain gives the set-by-set chain's joints to
    the bit, or the same index of the first set without a solution within the limit."""
    from planner.kinematics import nearest_chain

    rng = np.random.default_rng(seed)
    base = np.linspace(0, 1, n)[:, None] * np.r_[0.4, -0.3, 0.2, 0.5, 0.1, spin] + rng.normal(
        0, 0.05, 6
    )
    sols = (rng.uniform(-np.pi, np.pi, (n, k, 6)) + np.pi) % (2 * np.pi) - np.pi
    sols[:, 0] = (base + rng.normal(0, 0.01, (n, 6)) + np.pi) % (2 * np.pi) - np.pi
    sols = sols[:, rng.permutation(k)]
    valid = rng.random((n, k)) >= drop
    if rng.random() < 0.3:
        valid[int(rng.integers(0, n))] = False
    order = np.argsort(~valid, axis=1, kind="stable")  # valid first, as ik_batch gives them
    sols = np.take_along_axis(sols, order[:, :, None], axis=1)
    valid = np.take_along_axis(valid, order, axis=1)
    sols[~valid] = np.nan
    q0 = base[0] + rng.choice([0.0, 2 * np.pi, -2 * np.pi], 6)
    got, bad = nearest_chain(sols, valid, q0, limit)
    ref, ref_bad = _chain_one_by_one(sols, valid, q0, limit)
    assert bad == ref_bad
    assert (got is None) == (ref is None)
    if ref is not None:
        assert got is not None and got.tobytes() == ref.tobytes()
