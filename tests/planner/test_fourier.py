"""Fourier contours: closed-form shapes, shapely geometry, invariances and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import DegenerateContour, InvalidInput, PlannerError
from planner.fourier import FourierContour, fit_fourier
from planner.geometry import signed_area


@pytest.mark.parametrize("r", [2.0, 4.0, 8.0])
def test_circle_coefficients(r, circle_points):
    fc = fit_fourier(circle_points(r, centre=(3.0, -1.0)))
    assert fc.coefficient(0) == pytest.approx(3.0 - 1.0j, abs=1e-9)
    assert abs(fc.coefficient(1)) == pytest.approx(r, rel=1e-4)
    others = [abs(fc.coefficient(n)) for n in fc.orders if n not in (0, 1)]
    assert max(others) < 1e-4 * r
    assert fc.area == pytest.approx(math.pi * r * r, rel=1e-3)
    np.testing.assert_allclose(fc.centroid, [3.0, -1.0], atol=1e-9)


def test_default_and_layout(circle_points):
    fc = fit_fourier(circle_points(1.0))
    assert fc.harmonics == 5
    assert fc.coefficients.shape == (11,)
    assert list(fc.orders) == list(range(-5, 6))
    assert len(fc.to_pairs()) == 11 and len(fc.to_pairs()[0]) == 2


def test_fixed_start_point_c1_real_positive(circle_points):
    fc = fit_fourier(circle_points(2.0))
    c1 = fc.coefficient(1)
    assert c1.real > 0 and abs(c1.imag) < 1e-9
    # the start point of a circle is on the +x ray from its centre
    np.testing.assert_allclose(fc.sample(8)[0], [2.0, 0.0], atol=1e-3)


@pytest.mark.parametrize("shift", [1, 7, 133, 500])
def test_start_point_does_not_depend_on_first_vertex(shift, star_polygon):
    pts = star_polygon(5) * 3.0 + [1.0, 2.0]
    dense = np.vstack(
        [np.linspace(pts[i], pts[(i + 1) % len(pts)], 60, endpoint=False) for i in range(len(pts))]
    )
    a = fit_fourier(dense, 8).coefficients
    b = fit_fourier(np.roll(dense, shift, axis=0), 8).coefficients
    np.testing.assert_allclose(a, b, atol=2e-3 * np.abs(a).max())


def test_coefficients_move_continuously(circle_points):
    circle = circle_points(1.0, 400)
    a = fit_fourier(circle * [1.5, 1.0]).coefficients
    b = fit_fourier(circle * [1.51, 1.0]).coefficients  # a 0.7 % stretch
    assert np.abs(a - b).max() < 0.02


def test_orientation_is_ccw_whatever_the_input(star_polygon):
    pts = star_polygon(5)
    cw = pts[::-1]
    for p in (pts, cw):
        fc = fit_fourier(p, 10)
        assert signed_area(fc.sample(128)) > 0
        assert fc.area > 0
    np.testing.assert_allclose(
        fit_fourier(pts, 6).coefficients, fit_fourier(cw, 6).coefficients, atol=5e-3
    )


@settings(max_examples=40)
@given(
    a=st.floats(0.5, 5.0),
    ratio=st.floats(1.0, 3.0),
    theta=st.floats(0, 2 * math.pi),
    dx=st.floats(-10, 10),
    dy=st.floats(-10, 10),
)
def test_ellipse_area_within_half_percent(a, ratio, theta, dx, dy, rotation):
    b = a / ratio
    t = np.linspace(0, 2 * math.pi, 500, endpoint=False)
    pts = np.column_stack([a * np.cos(t), b * np.sin(t)]) @ rotation(theta).T + [dx, dy]
    fc = fit_fourier(pts, 5)
    assert fc.area == pytest.approx(math.pi * a * b, rel=5e-3)
    np.testing.assert_allclose(fc.centroid, [dx, dy], atol=1e-6 * (1 + abs(dx) + abs(dy)))


def _hausdorff_to_polygon(samples: np.ndarray, polygon: np.ndarray) -> float:
    ring = shapely.LinearRing(polygon)
    curve = shapely.LinearRing(samples)
    return float(shapely.hausdorff_distance(ring, curve, densify=0.01))


def test_reconstruction_error_falls_with_harmonics_on_a_star(star_polygon):
    star = star_polygon(5, 1.0, 0.45)
    errors = [
        _hausdorff_to_polygon(fit_fourier(star, n).sample(1000), star) for n in (2, 5, 10, 20, 40)
    ]
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 0.03


@settings(max_examples=30)
@given(
    radii=st.lists(st.floats(0.4, 1.0), min_size=5, max_size=14),
    harmonics=st.integers(3, 20),
)
def test_area_and_centroid_match_shapely(radii, harmonics):
    t = np.arange(len(radii)) * (2 * math.pi / len(radii))
    poly = np.column_stack([np.array(radii) * np.cos(t), np.array(radii) * np.sin(t)]) + 0.3
    fc = fit_fourier(poly, harmonics)
    curve = shapely.Polygon(fc.sample(4000))
    assert fc.area == pytest.approx(curve.area, rel=1e-4)
    np.testing.assert_allclose(fc.centroid, [curve.centroid.x, curve.centroid.y], atol=1e-4)


@settings(max_examples=25)
@given(
    theta=st.floats(0, 2 * math.pi),
    dx=st.floats(-50, 50),
    dy=st.floats(-50, 50),
    scale=st.floats(0.1, 10),
)
def test_shape_is_invariant_under_similarity(theta, dx, dy, scale, star_polygon, rotation):
    star = star_polygon(4, 1.0, 0.6)
    moved = scale * star @ rotation(theta).T + [dx, dy]
    a, b = fit_fourier(star, 6), fit_fourier(moved, 6)
    assert b.area == pytest.approx(scale * scale * a.area, rel=1e-6)
    np.testing.assert_allclose(
        b.centroid,
        scale * rotation(theta) @ a.centroid + [dx, dy],
        atol=1e-6 * scale + 1e-9 * (abs(dx) + abs(dy)),
    )
    # same curve (start point may move along it): compare as point sets
    assert (
        shapely.hausdorff_distance(
            shapely.LinearRing(b.sample(400)),
            shapely.LinearRing(scale * a.sample(400) @ rotation(theta).T + [dx, dy]),
        )
        < 1e-3 * scale
    )


def test_sample_count_and_uniform_spacing(circle_points):
    fc = fit_fourier(circle_points(1.0) * [2.0, 1.0], 5)
    assert fc.sample(3).shape == (3, 2)
    assert fc.sample(1000).shape == (1000, 2)
    pts = fc.sample_uniform(64)
    steps = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    assert steps.std() / steps.mean() < 0.02


@pytest.mark.parametrize("h", [0, -1, 65, 1000, 2.5, True, "5", None])
def test_harmonics_out_of_range(h, circle_points):
    with pytest.raises(InvalidInput, match="harmonics"):
        fit_fourier(circle_points(1.0), h)


@pytest.mark.parametrize(
    "contour",
    [
        [[0, 0], [1, 1]],
        [],
        [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
        [[0, 0], [1, float("nan")], [0, 1]],
        [[0, 0], [float("inf"), 0], [0, 1]],
        "abc",
    ],
)
def test_bad_contours_raise_invalid_input(contour):
    with pytest.raises(InvalidInput):
        fit_fourier(contour)


@pytest.mark.parametrize(
    "contour",
    [[[0, 0], [1, 1], [2, 2], [3, 3]], [[1, 1], [1, 1], [1, 1]], [[0, 0], [1, 0], [1, 0], [0, 0]]],
)
def test_degenerate_contours(contour):
    with pytest.raises(DegenerateContour):
        fit_fourier(contour)


def test_bad_coefficients_and_samples(circle_points):
    with pytest.raises(InvalidInput):
        FourierContour(np.zeros(5, dtype=complex), 5)
    with pytest.raises(InvalidInput):
        FourierContour(np.array([0, 1, np.nan], dtype=complex), 1)
    fc = fit_fourier(circle_points(1.0))
    for n in (2, 0, 10**7, 3.5):
        with pytest.raises(InvalidInput):
            fc.sample(n)  # type: ignore[arg-type]
    assert issubclass(InvalidInput, PlannerError) and issubclass(PlannerError, ValueError)


def test_zero_area_fourier_contour_has_no_centroid():
    with pytest.raises(DegenerateContour):
        _ = FourierContour(np.array([0, 1, 0], dtype=complex) * 0, 1).centroid
