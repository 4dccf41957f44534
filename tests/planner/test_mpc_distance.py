"""The MPC's independent clearance check and its cold guess, against outside numbers.

Distances are recomputed with shapely (points and LineStrings, nothing shared with
``planner.mpc.distance``); the guess is checked against the unicycle model stepped here and
against the speed limits measured from its states.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from planner.mpc import MPCSettings
from planner.mpc.distance import clearance_tracks, min_clearance, points_to_walls, segments_to_walls
from planner.mpc.reference import cold_guess, dynamics_residual, initial_guess
from planner.workspace import default_workspace

WALLS = default_workspace().walls
coord = st.floats(-0.3, 0.3, allow_nan=False)
angle = st.floats(-4.0, 4.0, allow_nan=False)


def shapely_tracks(states: np.ndarray, walls: np.ndarray, length: float):
    """Per-state (tip point, crossbar segment) and per-piece (three chords) wall distances."""
    th = states[:, 2]
    normal = np.column_stack([-np.sin(th), np.cos(th)]) * length / 2
    tip, left, right = states[:, :2], states[:, :2] + normal, states[:, :2] - normal
    lines = [LineString(w) for w in walls]
    per_state = [
        min(
            min(Point(tip[k]).distance(w), LineString([left[k], right[k]]).distance(w))
            for w in lines
        )
        for k in range(len(states))
    ]
    per_piece = [
        min(LineString([t[k], t[k + 1]]).distance(w) for t in (tip, left, right) for w in lines)
        for k in range(len(states) - 1)
    ]
    return np.array(per_state), np.array(per_piece)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(coord, coord, angle), min_size=1, max_size=8),
    st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=4),
)
def test_tracks_equal_shapely(poses, segs):
    states = np.array(poses)
    walls = np.array(segs).reshape(-1, 2, 2)
    walls = walls[np.linalg.norm(walls[:, 1] - walls[:, 0], axis=1) > 1e-6]
    if walls.shape[0] == 0:
        return
    per_state, per_piece = clearance_tracks(states, walls, 0.1)
    ref_state, ref_piece = shapely_tracks(states, walls, 0.1)
    assert np.allclose(per_state, ref_state, atol=1e-12)
    assert np.allclose(per_piece, ref_piece, atol=1e-12)
    assert min_clearance(states, walls, 0.1) == min(per_state.min(), per_piece.min(initial=np.inf))


def test_crossing_segments_are_at_zero_and_no_walls_at_inf():
    walls = np.array([[[0.0, -1.0], [0.0, 1.0]]])
    d = segments_to_walls(
        np.array([[-1.0, 0.0], [0.5, 0.5]]), np.array([[1.0, 0.0], [2.0, 0.5]]), walls
    )
    assert d[0] == 0.0 and math.isclose(d[1], 0.5)
    assert np.all(
        np.isinf(segments_to_walls(np.zeros((2, 2)), np.ones((2, 2)), np.zeros((0, 2, 2))))
    )
    assert np.allclose(
        points_to_walls(np.array([[3.0, 0.5], [0.0, 2.0], [3.0, 5.0]]), walls), [3.0, 1.0, 5.0]
    )


@settings(max_examples=40, deadline=None)
@given(coord, coord, angle, coord, coord, st.sampled_from([0, 4, 8]))
def test_initial_guess_meets_the_model_and_the_limits(x, y, th, gx, gy, lead):
    """The guess is the model stepped forward: its states follow from its controls (numpy
    model in ``dynamics_residual``), the speeds measured from the states keep the limits."""
    s = MPCSettings()
    if math.hypot(gx - x, gy - y) < 1e-3:
        return
    path = np.array([[x, y], [gx, gy]])
    states, controls = initial_guess(
        np.array([x, y, th]), path, s.horizon, s.dt_s, 0.1, (s.v_min_mps, s.v_max_mps),
        s.omega_max_rps, straight_steps=lead,
    )  # fmt: skip
    assert states.shape == (s.horizon + 1, 3) and controls.shape == (s.horizon, 2)
    assert np.allclose(states[0], [x, y, th])
    assert dynamics_residual(states, controls, s.dt_s) < 1e-12
    speed = np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1) / s.dt_s
    turn = np.abs(np.diff(states[:, 2])) / s.dt_s
    assert speed.max() <= s.v_max_mps + 1e-12 and turn.max() <= s.omega_max_rps + 1e-12


def test_cold_guess_holds_before_the_walls():
    """A guess driving at the lower gate wall stops before its tool comes within the radius
    (shapely distance) and stands still from there."""
    s = MPCSettings()
    start = np.array([0.1, -0.15, 0.0])
    path = np.array([start[:2], [0.3, -0.15]])  # straight through the wall at x = 0.2
    states, controls = cold_guess(start, path, s, 0.1, WALLS, 0.012)
    per_state, _ = shapely_tracks(states, WALLS, s.tool_length_m)
    assert np.all(per_state >= 0.012 - 1e-12)
    stopped = np.flatnonzero(np.all(controls == 0.0, axis=1))
    assert stopped.size and np.all(controls[stopped[0] :] == 0.0)
    assert dynamics_residual(states, controls, s.dt_s) < 1e-12
