"""TCP pose conversion, checked against OpenCV's Rodrigues and plain geometry."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from clients.poses import (
    matrix_to_rotvec,
    rotvec_to_matrix,
    tcp_poses_to_tool_path,
    tool_down_matrix,
    tool_path_to_tcp_poses,
    unwrap_headings,
)

angles = st.floats(-np.pi, np.pi)


@settings(max_examples=60)
@given(
    axis=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)), angle=st.floats(0, np.pi)
)
def test_rotvec_matches_rodrigues(axis, angle):
    a = np.array(axis)
    if np.linalg.norm(a) < 1e-3:
        a = np.array([0.0, 0.0, 1.0])
    rv = a / np.linalg.norm(a) * angle
    R, _ = cv2.Rodrigues(rv)
    np.testing.assert_allclose(rotvec_to_matrix(rv), R, atol=1e-9)
    back, _ = cv2.Rodrigues(matrix_to_rotvec(R))
    np.testing.assert_allclose(back, R, atol=1e-7)


@settings(max_examples=40)
@given(h=angles)
def test_tool_down_axes(h):
    R = tool_down_matrix(h)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)  # pointing down
    np.testing.assert_allclose(R[:, 0], [np.cos(h), np.sin(h), 0], atol=1e-12)  # travel
    assert abs(R[:, 1] @ R[:, 0]) < 1e-12  # crossbar perpendicular to the motion
    assert abs(np.linalg.det(R) - 1) < 1e-12
    # every tool-down orientation is a half turn: the hard case for rotation vectors
    rv = matrix_to_rotvec(R)
    assert abs(np.linalg.norm(rv) - np.pi) < 1e-9
    back, _ = cv2.Rodrigues(rv)
    np.testing.assert_allclose(back, R, atol=1e-9)


def test_unwrap_keeps_wrist_turns_small():
    h = np.array([0.0, np.pi - 0.05, 0.1, -np.pi + 0.1, 2.0])
    u = unwrap_headings(h)
    assert np.all(np.abs(np.diff(u)) <= np.pi / 2 + 1e-12)
    np.testing.assert_allclose(np.mod(u - h, np.pi) % np.pi, 0, atol=1e-9)


@settings(max_examples=40)
@given(
    yaw=angles,
    tx=st.floats(-0.5, 0.5),
    ty=st.floats(-0.5, 0.5),
    xs=st.lists(
        st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), angles), min_size=2, max_size=8
    ),
)
def test_table_to_base_and_back(yaw, tx, ty, xs):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.array([[c, -s, 0, tx], [s, c, 0, ty], [0, 0, 1, 0.01], [0, 0, 0, 1.0]])
    states = np.array(xs)
    poses = tool_path_to_tcp_poses(states, T, 0.008)
    # positions: the same rigid map written out by hand
    expect = np.column_stack(
        [c * states[:, 0] - s * states[:, 1] + tx, s * states[:, 0] + c * states[:, 1] + ty]
    )
    np.testing.assert_allclose(poses[:, :2], expect, atol=1e-12)
    np.testing.assert_allclose(poses[:, 2], 0.018, atol=1e-12)
    xyz, headings = tcp_poses_to_tool_path(poses, T)
    np.testing.assert_allclose(xyz[:, :2], states[:, :2], atol=1e-9)
    # the heading survives up to a half turn (a symmetric crossbar)
    d = np.mod(headings - states[:, 2], np.pi)
    assert np.all((d < 1e-6) | (d > np.pi - 1e-6))
    for p in poses:  # tool z axis straight down in the base frame too
        R, _ = cv2.Rodrigues(p[3:])
        np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-9)
