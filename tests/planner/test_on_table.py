"""Which detections are on the table (planner.on_table), above all at the gate's edge.

Synthetic masks at 1 mm per pixel: discs drawn at known table positions (the truth), the
delivered candies drawn only beyond the table's visible edge (the table hides the rest of
them), and detected centres placed where the failures put them (a straggler's peak pulled
past the gate by the blob it touches; a delivered candy's peak on its visible part).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planner.calibration import CameraCalibration
from planner.on_table import centres_on_table, edge_reach
from planner.workspace import Workspace

WS = Workspace()
R = WS.particle_radius_m
GX = WS.gate_x
MM = 0.001
# pixels -> table: x = 0.001 u - 0.3 (the gate, x = 0.2, at u = 500), y = 0.24 - 0.001 v
CAL = CameraCalibration(np.array([[MM, 0.0, -0.3], [0.0, -MM, 0.24], [0.0, 0.0, 1.0]]), np.eye(3))
EDGE = GX - 1.7 * MM  # where the table's edge is seen in the plane of the centres


def px(x, y):
    return CAL.to_image(np.array([[x, y]], float))[0]


def draw(mask, x, y, hidden_before=None):
    """A disc of radius R at (x, y); with ``hidden_before``, only its part beyond that x."""
    disc = np.zeros_like(mask)
    u, v = px(x, y)
    cv2.circle(disc, (int(round(u * 16)), int(round(v * 16))), int(round(R / MM * 16)), 255, -1,
               lineType=cv2.LINE_8, shift=4)  # fmt: skip
    if hidden_before is not None:
        disc[:, : int(np.ceil(px(hidden_before, 0.0)[0]))] = 0
    mask |= disc


def delivered_row(mask, ys):
    """Delivered candies just beyond the gate, seen only past the table's edge; returns the
    peaks a detector finds on their visible parts (half their width past the edge)."""
    x = EDGE + 0.8 * R
    for y in ys:
        draw(mask, x, y, hidden_before=EDGE)
    return [(EDGE + 0.45 * R, y) for y in ys]


def run(mask, detected, margin=0.0, radius_px=None):
    pixels = np.array([px(x, y) for x, y in detected])
    xy, found_px = centres_on_table(pixels, mask, CAL, WS, margin, radius_px)
    assert found_px.shape == xy.shape
    return xy


@pytest.mark.parametrize("inside_mm", [0.0, 0.5, 1.4, 3.0, 6.0])
@pytest.mark.parametrize("pull_mm", [0.0, 1.0, 2.2, 3.5])
@pytest.mark.parametrize("radius_px", [None, R / MM, 2.0 * R / MM])
def test_a_straggler_pulled_past_the_gate_by_delivered_candies_stays_on_the_table(
    inside_mm, pull_mm, radius_px
):
    # radius_px: the detection's radius; with one particle left it can hold the area of
    # whatever else the mask holds (seed 1008, realistic: 11 px for 5.4)
    mask = np.zeros((480, 640), np.uint8)
    x, y = GX - inside_mm * MM, -0.06
    draw(mask, x, y)
    box = delivered_row(mask, [-0.072, -0.06 + 2.1 * R, -0.035, 0.0, 0.03])
    xy = run(mask, [(x + pull_mm * MM, y), *box], radius_px=radius_px)
    assert xy.shape == (1, 2)  # the straggler, and none of the delivered candies
    assert xy[0] == pytest.approx([x, y], abs=1.0 * MM)


def test_delivered_candies_alone_are_not_on_the_table():
    mask = np.zeros((480, 640), np.uint8)
    ys = list(np.arange(-0.07, 0.071, 2 * R))
    box = delivered_row(mask, ys)
    # some detectors put a delivered candy's peak a little before the gate (blur)
    box += [(GX - 0.6 * MM, 0.02), (GX - 3.0 * MM, -0.04)]
    assert run(mask, box).shape == (0, 2)


def test_touching_stragglers_are_both_kept():
    mask = np.zeros((480, 640), np.uint8)
    a, b = (GX - 0.5 * MM - 2 * R, 0.01), (GX - 0.5 * MM, 0.01)  # touching along x
    draw(mask, *a)
    draw(mask, *b)
    box = delivered_row(mask, [-0.02, 0.04])
    xy = run(mask, [a, (b[0] + 2 * MM, b[1]), *box])
    assert xy.shape == (2, 2)
    got = xy[np.argsort(xy[:, 0])]
    np.testing.assert_allclose(got, [a, b], atol=1.0 * MM)


def test_a_particle_past_the_gate_is_not_on_the_table():
    mask = np.zeros((480, 640), np.uint8)
    x, y = GX + 0.5 * R, 0.0  # its centre beyond the edge: falling into the box
    draw(mask, x, y, hidden_before=EDGE)
    assert run(mask, [(x, y)]).shape == (0, 2)


def test_centres_away_from_the_gate_follow_the_table_and_the_box():
    mask = np.zeros((480, 640), np.uint8)
    pts = [(0.0, 0.0), (GX - 0.001, 0.2), (0.25, 0.0), (-0.359, 0.0), (GX + 0.001, 0.2)]
    for p in pts:
        draw(mask, *p)
    xy = run(mask, pts)  # beside the walls the rule is the table's edge
    np.testing.assert_allclose(xy, [pts[0], pts[1], pts[3]])
    np.testing.assert_allclose(run(mask, pts, margin=0.002), [pts[0]])  # the rest within 2 mm
    # 2 mm beyond the edges counts, but not in the box: (0.201, 0.2) is beside the box
    np.testing.assert_allclose(run(mask, pts, margin=-0.002), [pts[i] for i in (0, 1, 3, 4)])


def disc(mask, u, v, radius):
    cv2.circle(mask, (round(u * 16), round(v * 16)), round(radius * 16), 255, -1, shift=4)


def test_edge_reach_stops_at_the_mask_edge_and_at_a_neck():
    mask = np.zeros((60, 80), np.uint8)
    disc(mask, 40.0, 30.0, 7.5)
    dt = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_5)
    left = np.array([-1.0, 0.0])
    assert edge_reach(dt, np.array([40.0, 30.0]), left, 20.0, 1.0) == pytest.approx(7.5, abs=0.6)
    start = np.array([42.0, 30.0])  # off-centre (a pulled peak): the same edge
    assert edge_reach(dt, start, left, 20.0, 1.0) == pytest.approx(9.5, abs=0.6)
    disc(mask, 25.0, 30.0, 7.5)  # a touching disc on the left: the ray stops at the neck
    dt = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_5)
    assert edge_reach(dt, np.array([40.0, 30.0]), left, 20.0, 1.0) == pytest.approx(7.5, abs=1.0)
    assert edge_reach(dt, np.array([5.0, 5.0]), left, 20.0, 1.0) == 0.0  # off the mask
