"""The snowplough model of a herd stroke and the candidate choice built on it."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cohesion_predict import ROW_FACTOR, predicted_cohesiveness, sweep_particles
from planner.errors import InvalidInput
from planner.scene import scene_from_particles
from planner.strategies.cohesive_pick import herd_path, pick_by_cohesion
from planner.workspace import default_workspace

R = 0.0065
BAR = 0.10
SEG = np.array([[0.0, 0.0], [0.05, 0.0]])  # 5 cm along +x


def test_particle_in_the_swath_ends_against_the_bar():
    out = sweep_particles([[0.02, 0.01]], SEG, BAR, R)
    np.testing.assert_allclose(out, [[0.05 + R, 0.01]])


def test_particle_ahead_of_the_bar_end_is_not_moved():
    out = sweep_particles([[0.09, 0.0]], SEG, BAR, R)
    np.testing.assert_allclose(out, [[0.09, 0.0]])


@pytest.mark.parametrize("p", [[0.02, 0.051], [0.02, -0.06], [-2 * R, 0.0]])
def test_particles_outside_the_swath_stay(p):
    np.testing.assert_allclose(sweep_particles([p], SEG, BAR, R), [p])


def test_a_lane_queues_one_row_apart_and_pushes_a_touching_chain():
    pts = [[0.01, 0.0], [0.03, 0.0], [0.05 + R + 0.5 * R, 0.0]]
    out = sweep_particles(pts, SEG, BAR, R)
    row = ROW_FACTOR * R
    np.testing.assert_allclose(out[:, 0], [0.05 + R, 0.05 + R + row, 0.05 + R + 2 * row])
    np.testing.assert_allclose(out[:, 1], 0.0)


def test_lanes_are_independent():
    pts = [[0.01, 0.0], [0.01, 0.03]]  # 3 cm apart across the bar: different lanes
    out = sweep_particles(pts, SEG, BAR, R)
    np.testing.assert_allclose(out[:, 0], [0.05 + R, 0.05 + R])


@settings(max_examples=40, deadline=None)
@given(
    angle=st.floats(-math.pi, math.pi),
    shift=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)),
    seed=st.integers(0, 10_000),
)
def test_rigid_motion_invariance(angle, shift, seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.08, 0.12, size=(30, 2))
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    off = np.array(shift)
    moved = sweep_particles(pts, SEG, BAR, R) @ rot.T + off
    np.testing.assert_allclose(
        sweep_particles(pts @ rot.T + off, SEG @ rot.T + off, BAR, R), moved, atol=1e-9
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_particles_only_move_forward_and_nothing_stays_behind_the_bar(seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.05, 0.15, size=(40, 2))
    out = sweep_particles(pts, SEG, BAR, R)
    ds = out[:, 0] - pts[:, 0]
    assert np.all(ds >= -1e-12)
    np.testing.assert_allclose(out[:, 1], pts[:, 1])
    swath = (np.abs(pts[:, 1]) <= BAR / 2) & (pts[:, 0] >= -R)
    assert np.all(out[swath, 0] >= 0.05 + R - 1e-12)


@pytest.mark.parametrize("seg", [[[0, 0], [0, 0]], [[0, 0], [1, 0], [2, 0]], [[0, 0], [np.nan, 1]]])
def test_bad_segments_raise(seg):
    with pytest.raises(InvalidInput):
        sweep_particles([[0.0, 0.0]], seg, BAR, R)


def test_bad_lengths_raise():
    with pytest.raises(InvalidInput):
        sweep_particles([[0.0, 0.0]], SEG, 0.0, R)
    with pytest.raises(InvalidInput):
        sweep_particles([[0.0, 0.0]], SEG, BAR, -R)


def _disc(radius_m):
    """A hexagonally packed disc of particles centred at the origin."""
    pts = [
        [i * 2 * R + (j % 2) * R, j * ROW_FACTOR * R]
        for i in range(-12, 13)
        for j in range(-12, 13)
    ]
    pts = np.array(pts)
    return pts[np.linalg.norm(pts, axis=1) < radius_m]


def test_a_stroke_clear_of_the_pile_predicts_its_present_cohesion():
    pts = _disc(0.06)
    now = scene_from_particles(pts, R, pixels_per_radius=4.0).main_group.cohesion.cohesiveness
    far = np.array([[0.3, 0.3], [0.35, 0.3]])
    assert predicted_cohesiveness(pts, far, BAR, R) == pytest.approx(now)


def test_flattening_a_round_pile_lowers_its_predicted_cohesion():
    pts = _disc(0.06)
    now = scene_from_particles(pts, R, pixels_per_radius=4.0).main_group.cohesion.cohesiveness
    through = np.array([[-0.08, 0.0], [-0.02, 0.0]])  # cuts a flat face into the pile
    assert predicted_cohesiveness(pts, through, BAR, R) < now - 0.03


def test_pick_keeps_the_rule_unless_another_predicts_better():
    ws = default_workspace()
    pts = _disc(0.06)
    flat = np.array([[-0.08, 0.0], [-0.02, 0.0]])  # cuts a flat face into the round pile
    clear = np.array([[0.3, 0.3], [0.35, 0.3]])  # touches nothing: the pile stays round
    choice, scores = pick_by_cohesion([flat, clear], 0, pts, ws, path_rule=None)
    assert scores[1] > scores[0]
    assert choice == 1
    # within the margin the rule's candidate stays
    keep, _ = pick_by_cohesion(
        [flat, clear], 0, pts, ws, margin=scores[1] - scores[0] + 1e-6, path_rule=None
    )
    assert keep == 0
    # the path rule is applied before the prediction: moved onto the pile, "clear" flattens
    onto = lambda p: p - np.array([0.38, 0.3])  # noqa: E731
    tie, both = pick_by_cohesion([flat, clear], 0, pts, ws, path_rule=onto)
    assert both[1] < scores[1]


def test_pick_rejects_bad_arguments():
    ws = default_workspace()
    with pytest.raises(InvalidInput):
        pick_by_cohesion([], 0, _disc(0.03), ws)
    with pytest.raises(InvalidInput):
        pick_by_cohesion([SEG], 1, _disc(0.03), ws)
    with pytest.raises(InvalidInput):
        pick_by_cohesion([SEG], 0, _disc(0.03), ws, margin=-0.1)


def test_herd_path_stands_off_behind_the_first_point():
    path = herd_path(np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]), 0.01, None)
    np.testing.assert_allclose(path, [[-0.01, 0.0], [0.1, 0.0]])
