"""The cell layout's reach, checked by forward kinematics independent of the IK that found
the joints, and the stroke feasibility check against failures seen in arms mode (issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.cell_layout import ArmMount, CellLayout, default_layout, rpy_matrix
from planner.errors import InvalidInput
from planner.feasibility import Box, best_arm, cell_boxes, check_stroke, clearance
from planner.kinematics import VELOCITY_LIMIT_RADPS, dh
from planner.reach import ArmModel, good_solutions, reach_map
from planner.workspace import default_workspace

WS = default_workspace()
LAYOUT = default_layout()
MODELS = {arm: ArmModel(LAYOUT.mount(arm), LAYOUT) for arm in LAYOUT.arms}
HEIGHTS = (0.002, 0.06, 0.10)  # working, hover and transit tooltip heights
DH = [  # UR3 (CB3) published table: (d, a, alpha)
    (0.1519, 0.0, np.pi / 2),
    (0.0, -0.24365, 0.0),
    (0.0, -0.21325, 0.0),
    (0.11235, 0.0, np.pi / 2),
    (0.08535, 0.0, -np.pi / 2),
    (0.0819, 0.0, 0.0),
]


def table_grid(step: float) -> np.ndarray:
    """The table top within 2 cm of its edges, and the gate entry (table frame)."""
    xs = np.arange(WS.table_x[0] + 0.02, WS.gate_x - 0.02 + 1e-9, step)
    ys = np.arange(WS.table_y[0] + 0.02, WS.table_y[1] - 0.02 + 1e-9, step)
    table = [(x, y) for x in xs for y in ys]
    gate = [(x, y) for x in (WS.gate_x, WS.gate_x + 0.02) for y in (-0.05, 0.0, 0.05)]
    return np.array(table + gate)


def fk_tip(mount: ArmMount, q: np.ndarray) -> np.ndarray:
    """Tooltip pose (4, 4) by an independent FK: the published DH table, the mount from its
    position and roll-pitch-yaw, the tool 0.185 m below the flange pointing away from it."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*mount.base_rpy)
    T[:3, 3] = mount.base_xyz
    for theta, (d, a, alpha) in zip(q, DH, strict=True):
        T = T @ dh(theta, d, a, alpha)
    tip = T.copy()
    tip[:3, 3] = T[:3, 3] + 0.185 * T[:3, 2]  # along the flange's z axis (down the handle)
    return tip


def test_rpy_matrix_follows_the_pybullet_convention():
    # Rz(yaw) Ry(pitch) Rx(roll): roll pi/2 turns z onto -y; yaw pi/2 turns x onto +y
    np.testing.assert_allclose(rpy_matrix(np.pi / 2, 0, 0) @ [0, 0, 1], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(rpy_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    R = rpy_matrix(0.3, -0.2, 1.1)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_every_table_point_is_reached_tool_down_by_an_arm_and_most_by_both():
    """Over the table (2 cm from its edges) and the gate entry, at working, hover and transit
    heights and 8 headings, every point has a joint solution clear of the singular regions on
    one IK branch of some arm; at least 95 % on both arms' branches. Each solution is verified
    by the independent FK."""
    pts = table_grid(0.04)
    maps = {arm: reach_map(m, pts, HEIGHTS) for arm, m in MODELS.items()}
    both = maps["left"].reached & maps["right"].reached
    either = maps["left"].reached | maps["right"].reached
    assert either.all()
    assert both.mean() >= 0.95  # 96.0 % on this 4 cm grid, 97.6 % on a 3 cm one
    for rmap in maps.values():
        assert np.nanmin(rmap.min_shoulder_m) >= 0.04
        assert np.nanmin(rmap.min_elbow) >= 0.2 and np.nanmin(rmap.min_wrist) >= 0.2
    rng = np.random.default_rng(0)
    for x, y in pts[rng.choice(len(pts), 25, replace=False)]:
        for model in MODELS.values():
            pose = np.array([x, y, HEIGHTS[0], rng.uniform(-np.pi, np.pi)])
            for q in good_solutions(model, pose):
                tip = fk_tip(model.mount, q)
                np.testing.assert_allclose(tip[:3, 3], pose[:3], atol=1e-6)
                assert tip[2, 2] == pytest.approx(-1.0, abs=1e-9)  # handle points down
                heading = np.arctan2(tip[1, 0], tip[0, 0])
                assert abs((heading - pose[3] + np.pi) % (2 * np.pi) - np.pi) < 1e-6


def test_far_corner_on_the_other_side_is_only_the_other_arms():
    corner = np.array([[0.17, -0.26]])
    assert not reach_map(MODELS["left"], corner, HEIGHTS).reached[0]
    assert reach_map(MODELS["right"], corner, HEIGHTS).reached[0]


def test_shoulders_and_parked_arms_stay_out_of_the_camera_view():
    """The shoulders never move; seen from the camera 0.75 m above the table centre, their
    capsules (radius 0.045 m) must not hide any part of the table or the box."""
    for model in MODELS.values():
        shoulder = model.frames(np.zeros(6))[1]
        s = 0.75 / (0.75 - shoulder[2])  # central projection onto the table plane
        x, y, r = shoulder[0] * s, shoulder[1] * s, 0.045 * s
        hidden = x + r > WS.table_x[0] and x - r < WS.box_x[1] and abs(y) - r < WS.table_y[1]
        assert not hidden


def line_poses(a, b, z: float, yaw: float, speed_mps: float = 0.05, dt: float = 1 / 240):
    """A straight tool path a -> b at height z, and its times at ``speed_mps``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (speed_mps * dt))) + 1)
    s = np.linspace(0, 1, n)[:, None]
    xy = a + s * (b - a)
    poses = np.column_stack([xy, np.full(n, z), np.full(n, yaw)])
    return poses, np.arange(n) * dt


def start_q(model: ArmModel, pose: np.ndarray) -> np.ndarray:
    sols = good_solutions(model, pose)
    return max(sols, key=lambda q: model.margins(q).wrist)


def test_unreachable_stroke_goes_to_the_other_arm():
    poses, times = line_poses([0.10, -0.20], [0.17, -0.26], 0.002, -0.7)
    checks = {}
    for arm, model in MODELS.items():
        q0 = model.nearest(poses[0], np.zeros(6))
        sols = good_solutions(model, poses[0])
        q0 = sols[0] if len(sols) else np.zeros(6)
        checks[arm] = check_stroke(model, poses, times, q0)
    assert not checks["left"].feasible and "cannot reach" in str(checks["left"].reason)
    assert checks["right"].feasible and checks["right"].score > 0
    assert best_arm(checks, prefer="left") == "right"


def test_joint_speed_limit_near_a_singularity_is_caught():
    """The old failure: a stroke whose joint 2 would need 3.70 rad/s. A path fast enough for
    the joints to exceed their limits is refused with the joint and the speed, and the speed
    reported matches finite differences of the returned joints."""
    model = MODELS["right"]
    poses, times = line_poses([-0.2, 0.0], [0.1, 0.0], 0.002, 0.0, speed_mps=2.0)
    check = check_stroke(model, poses, times, start_q(model, poses[0]))
    assert not check.feasible and "rad/s" in str(check.reason)
    assert check.q is not None
    v = np.max(np.abs(np.diff(check.q, axis=0)) / np.diff(times)[:, None], axis=0)
    assert check.peak_speed_fraction == pytest.approx(float(np.max(v / VELOCITY_LIMIT_RADPS)))
    slow, t_slow = line_poses([-0.2, 0.0], [0.1, 0.0], 0.002, 0.0, speed_mps=0.05)
    assert check_stroke(model, slow, t_slow, start_q(model, slow[0])).feasible


def test_stroke_into_a_vertical_bases_dead_zone_is_refused():
    """A hanging, vertical base (the old layout) has a dead zone of radius d4 = 0.112 m around
    its axis: a stroke through the point under the base has no joint solution there."""
    mount = ArmMount("left", (-0.08, 0.14, 0.55), (np.pi, 0.0, 0.0), (-0.22, 0.37), (-0.22, 0.37))
    model = ArmModel(mount, CellLayout(mounts=(mount,)))
    poses, times = line_poses([0.10, 0.14], [-0.08, 0.14], 0.002, np.pi)
    check = check_stroke(model, poses, times, start_q(model, poses[0]))
    assert not check.feasible
    assert "cannot reach" in str(check.reason) or "singularity" in str(check.reason)
    # the same stroke on the default layout's arms: both can
    for arm, m in MODELS.items():
        assert check_stroke(m, poses, times, start_q(m, poses[0])).feasible, arm


def test_clearance_matches_a_closed_form_box_distance():
    """A straight-down wrist over a box: the reported distance equals the gap between the
    lowest link surface and the box top, computed from the frames."""
    model = MODELS["left"]
    q = start_q(model, np.array([-0.1, 0.0, 0.10, 0.0]))
    low = Box("slab", (-1.0, -1.0, -1.0), (1.0, 1.0, 0.05))
    d, what = clearance(model, q, (low,))
    f = model.frames(q)
    segs, radii = model.capsules(q)
    expect = min(min(a[2], b[2]) - r for (a, b), r in zip(segs, radii, strict=True)) - 0.05
    assert what == "slab"
    assert d == pytest.approx(expect, abs=1e-9)
    assert f[6][2] > 0.05  # the flange is above the slab
    assert clearance(model, q, cell_boxes(WS, LAYOUT))[0] > 0.1  # links far above the cell


def test_check_stroke_rejects_bad_input():
    model = MODELS["left"]
    poses, times = line_poses([0.0, 0.0], [0.05, 0.0], 0.002, 0.0)
    with pytest.raises(InvalidInput, match="shape"):
        check_stroke(model, poses[:, :3], times, np.zeros(6))
    with pytest.raises(InvalidInput, match="increase"):
        check_stroke(model, poses, times[::-1], np.zeros(6))
    bad = poses.copy()
    bad[3, 0] = np.nan
    with pytest.raises(InvalidInput, match="finite"):
        check_stroke(model, bad, times, np.zeros(6))
    with pytest.raises(InvalidInput, match="arm must be one of"):
        LAYOUT.mount("middle")
    with pytest.raises(InvalidInput, match="unique"):
        CellLayout(mounts=(LAYOUT.mounts[0], LAYOUT.mounts[0]))


def test_batched_clearance_margins_and_manipulability_equal_the_per_solution_ones():
    """The batched forms ``check_stroke`` uses give the per-solution functions' values (and
    the clearance's obstacle names) for random joints, with and without the other arm."""
    from planner.feasibility import cell_boxes, clearance, clearance_many
    from planner.workspace import default_workspace

    layout = default_layout()
    model = ArmModel(layout.mount("left"), layout)
    other = ArmModel(layout.mount("right"), layout)
    boxes = cell_boxes(default_workspace(), layout)
    rng = np.random.default_rng(3)
    qs = rng.uniform(-np.pi, np.pi, (60, 6))
    for capsules in (None, other.capsules(rng.uniform(-np.pi, np.pi, 6))):
        dists, names = clearance_many(model, qs, boxes, capsules)
        for q, d, name in zip(qs, dists, names, strict=True):
            ref_d, ref_name = clearance(model, q, boxes, capsules)
            assert d == pytest.approx(ref_d, abs=1e-12) and name == ref_name
    np.testing.assert_allclose(
        model.manipulability_many(qs), [model.manipulability(q) for q in qs], atol=1e-12
    )
    margins = model.margins_many(qs)
    for q, m in zip(qs, margins, strict=True):
        ref = model.margins(q)
        np.testing.assert_allclose(m, [ref.shoulder_m, ref.elbow, ref.wrist], atol=1e-12)
        assert model.margins_ok(q[None])[0] == ref.ok()
    np.testing.assert_allclose(model.frames_many(qs)[7], model.frames(qs[7]), atol=1e-12)
    np.testing.assert_allclose(
        model.tooltips_z(qs[:5]), [model.tooltip(q)[2, 3] for q in qs[:5]], atol=1e-12
    )


def test_check_stroke_without_detail_and_with_shared_ik_gives_the_same_verdict():
    """The branch-ranking form of ``check_stroke`` (``detail=False``: no manipulability, no
    clearance once refused) and a memo of the path's IK shared between start joints give
    the same verdict, score, joints, speed and margins as the full check, for feasible and
    refused strokes alike (start joints on several IK branches)."""
    model = MODELS["left"]
    n = 400
    poses = np.column_stack(
        [np.linspace(-0.25, 0.10, n), np.linspace(-0.10, 0.12, n), np.full(n, 0.002),
         np.linspace(0.0, 1.5, n)]
    )  # fmt: skip
    times = np.arange(n) / 180.0
    boxes = cell_boxes(WS, LAYOUT)
    from twin.arm_kinematics import ArmKinematics

    right = LAYOUT.mount("right")
    parked = ArmKinematics("right").park_joints(
        np.r_[right.park_xy, LAYOUT.park_z_m, 0.0], np.r_[right.rack_xy, 0.0, 0.0]
    )
    other = MODELS["right"].capsules(parked)  # some branches pass it, some hit it
    solved: dict = {}
    seen = set()
    for q0 in good_solutions(model, poses[0]):
        for stride in (4, 25):
            full = check_stroke(model, poses, times, q0, boxes, other, stride)
            fast = check_stroke(model, poses, times, q0, boxes, other, stride, solved, False)
            seen.add(full.feasible)
            assert (fast.feasible, fast.reason, fast.score) == (
                full.feasible,
                full.reason,
                full.score,
            )
            assert fast.peak_speed_fraction == full.peak_speed_fraction
            assert fast.margins == full.margins
            assert (fast.q is None) == (full.q is None)
            if full.q is not None:
                assert fast.q.tobytes() == full.q.tobytes()
                assert np.isnan(fast.min_manipulability)
            if fast.feasible:
                assert fast.min_clearance_m == full.min_clearance_m
    assert set(solved) == {4, 25}
    assert seen == {True, False}
