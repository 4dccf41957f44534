"""The cohesiveness metric: the paper's Table I, closed forms, invariances and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cohesion import (
    Cohesion,
    cohesion_from_fourier,
    cohesion_from_particles,
    cohesion_from_polygon,
)
from planner.errors import DegenerateContour, InvalidInput, NoParticlesFound
from planner.fourier import fit_fourier

# Table I of the paper (density 0.5): regularity and cohesiveness of the regular shapes.
# The 8-point square gives sqrt(4/pi) / ((4 sqrt 2 + 4) / 8) = 0.9348 (printed 0.934),
# the 8x2 rectangle 0.6815 (printed 0.682); the spec fixes 0.935 and 0.681.


@pytest.mark.parametrize("side", [4.0, 8.0])
def test_table1_squares(side, eight_point_rectangle):
    square = eight_point_rectangle(side, side)
    c = cohesion_from_polygon(square, 0.5 * side * side)
    assert c.density == pytest.approx(0.5, abs=1e-9)
    assert c.regularity == pytest.approx(0.935, abs=0.001)
    assert c.cohesiveness == pytest.approx(0.467, abs=0.001)


def test_table1_rectangle(eight_point_rectangle):
    c = cohesion_from_polygon(eight_point_rectangle(8.0, 2.0), 0.5 * 16.0)
    assert c.density == pytest.approx(0.5, abs=1e-9)
    assert c.regularity == pytest.approx(0.681, abs=0.001)
    assert c.cohesiveness == pytest.approx(0.341, abs=0.001)


@pytest.mark.parametrize("r", [2.0, 4.0, 8.0])
def test_table1_circles(r, circle_points):
    fc = fit_fourier(circle_points(r, 360, centre=(r, -2 * r)))
    c = cohesion_from_fourier(fc, 0.5 * math.pi * r * r)
    assert c.regularity == pytest.approx(1.0, abs=0.002)
    assert c.density == pytest.approx(0.5, abs=0.002)
    assert c.cohesiveness == pytest.approx(0.5, abs=0.002)


def test_fourier_regularity_of_the_square_is_below_one(eight_point_rectangle):
    # the continuous square outline: sqrt(4/pi) / (integral_0^1 sqrt(1 + t^2) dt) = 0.9826
    side = np.linspace(-1, 1, 200, endpoint=False)
    outline = np.vstack(
        [
            np.column_stack([side, -np.ones_like(side)]),
            np.column_stack([np.ones_like(side), side]),
            np.column_stack([-side, np.ones_like(side)]),
            np.column_stack([-np.ones_like(side), -side]),
        ]
    )
    c = cohesion_from_fourier(fit_fourier(outline, 40), 2.0, samples=2000)
    assert c.regularity == pytest.approx(0.9826, abs=0.003)


def test_cohesiveness_is_density_times_regularity_and_clipped(eight_point_rectangle):
    square = eight_point_rectangle(2.0, 2.0)
    over = cohesion_from_polygon(square, 10.0)  # alpha > beta: density clipped to 1
    assert over.density == 1.0
    assert over.cohesiveness == pytest.approx(over.regularity)
    # vertices crowded on one side: the raw regularity exceeds 1 and is clipped
    crowded = np.vstack([[[0, 0], [1, 0]], np.linspace([1, 1e-3], [0, 1], 50), [[0, 0.5]]])
    c = cohesion_from_polygon(crowded, 0.1)
    assert 0.0 <= c.regularity <= 1.0
    assert c.cohesiveness == pytest.approx(c.density * c.regularity)
    assert Cohesion(0.5, 0.5, 0.25).to_dict() == {
        "density": 0.5,
        "regularity": 0.5,
        "cohesiveness": 0.25,
    }


def _random_polygon(radii):
    t = np.arange(len(radii)) * (2 * math.pi / len(radii))
    r = np.asarray(radii)
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


polygons = st.lists(st.floats(0.2, 1.0), min_size=5, max_size=16).map(_random_polygon)


@settings(max_examples=40)
@given(poly=polygons, fill=st.floats(0.0, 1.5), use_fourier=st.booleans())
def test_cohesion_is_a_fraction(poly, fill, use_fourier):
    area = 0.5 * abs(
        float(
            np.dot(poly[:, 0], np.roll(poly[:, 1], -1))
            - np.dot(poly[:, 1], np.roll(poly[:, 0], -1))
        )
    )
    if use_fourier:
        c = cohesion_from_fourier(fit_fourier(poly, 5), fill * area)
    else:
        c = cohesion_from_polygon(poly, fill * area)
    for v in (c.density, c.regularity, c.cohesiveness):
        assert 0.0 <= v <= 1.0
    assert c.cohesiveness == pytest.approx(c.density * c.regularity)


@settings(max_examples=30)
@given(
    poly=polygons,
    theta=st.floats(0, 2 * math.pi),
    dx=st.floats(-100, 100),
    dy=st.floats(-100, 100),
    scale=st.floats(0.01, 100),
)
def test_cohesion_invariant_under_similarity(poly, theta, dx, dy, scale, rotation):
    moved = scale * poly @ rotation(theta).T + [dx, dy]
    a = cohesion_from_polygon(poly, 0.3)
    b = cohesion_from_polygon(moved, 0.3 * scale * scale)
    assert b.density == pytest.approx(a.density, rel=1e-6)
    assert b.regularity == pytest.approx(a.regularity, rel=1e-6)
    fa = cohesion_from_fourier(fit_fourier(poly, 5), 0.3)
    fb = cohesion_from_fourier(fit_fourier(moved, 5), 0.3 * scale * scale)
    assert fb.cohesiveness == pytest.approx(fa.cohesiveness, rel=1e-3, abs=1e-6)


def _hex_disc(rings: int, radius: float) -> np.ndarray:
    """Centres of a hexagonally packed patch of touching discs (spacing 2 r)."""
    pts = []
    for q in range(-rings, rings + 1):
        for r in range(max(-rings, -q - rings), min(rings, -q + rings) + 1):
            pts.append([2 * radius * (q + r / 2), 2 * radius * r * math.sqrt(3) / 2])
    return np.array(pts)


def test_particles_hex_patch_is_cohesive():
    radius = 0.0065
    centres = _hex_disc(5, radius)  # 91 touching discs in a hexagon
    c = cohesion_from_particles(centres, radius)
    # independent geometry: the closing of the discs by shapely (buffer out, buffer in)
    discs = shapely.union_all([shapely.Point(p).buffer(radius, 64) for p in centres])
    closing = discs.buffer(radius, 64).buffer(-radius, 64)
    alpha = len(centres) * math.pi * radius**2
    # the 5-harmonic contour rounds the hexagon's corners a little: within 3 % of the closing
    assert c.density == pytest.approx(alpha / closing.area, rel=0.03)
    assert c.density > 0.8
    assert c.regularity > 0.95


def test_particles_line_is_less_regular_than_patch():
    radius = 0.0065
    line = np.column_stack([np.arange(30) * 2 * radius, np.zeros(30)])
    patch = _hex_disc(3, radius)
    assert (
        cohesion_from_particles(line, radius).regularity
        < 0.5 * cohesion_from_particles(patch, radius).regularity
    )


@pytest.mark.parametrize("count", [0, 1, 2])
def test_particles_too_few(count):
    with pytest.raises(NoParticlesFound, match="at least 3"):
        cohesion_from_particles(np.zeros((count, 2)) + np.arange(count)[:, None] * 0.02, 0.0065)


@pytest.mark.parametrize(
    ("centres", "radius"),
    [
        ([[0, 0], [0.01, 0], [np.nan, 0.0]], 0.0065),
        ([[0, 0], [0.01, 0], [np.inf, 0.0]], 0.0065),
        ([[0, 0, 0]] * 3, 0.0065),
        ([[0, 0], [0.01, 0], [0.02, 0]], 0.0),
        ([[0, 0], [0.01, 0], [0.02, 0]], -1.0),
        ([[0, 0], [0.01, 0], [0.02, 0]], float("nan")),
        ([[0, 0], [0.01, 0], [0.02, 0]], "big"),
    ],
)
def test_particles_bad_input(centres, radius):
    with pytest.raises(InvalidInput):
        cohesion_from_particles(centres, radius)


def test_particles_bad_harmonics_and_samples():
    centres = _hex_disc(1, 0.0065)
    with pytest.raises(InvalidInput, match="harmonics"):
        cohesion_from_particles(centres, 0.0065, harmonics=0)
    with pytest.raises(InvalidInput, match="samples"):
        cohesion_from_particles(centres, 0.0065, samples=2)


@pytest.mark.parametrize("alpha", [-1.0, float("nan"), float("inf"), "x", None, True])
def test_bad_occupied_area(alpha, eight_point_rectangle):
    with pytest.raises(InvalidInput, match="occupied_area"):
        cohesion_from_polygon(eight_point_rectangle(1, 1), alpha)


def test_bad_polygons():
    with pytest.raises(InvalidInput):
        cohesion_from_polygon([[0, 0], [1, 1]], 1.0)
    with pytest.raises(InvalidInput):
        cohesion_from_polygon([[0, 0], [1, float("nan")], [1, 1]], 1.0)
    with pytest.raises(DegenerateContour):
        cohesion_from_polygon([[0, 0], [1, 1], [2, 2]], 1.0)
    with pytest.raises(InvalidInput):
        cohesion_from_fourier("not a contour", 1.0)  # type: ignore[arg-type]
