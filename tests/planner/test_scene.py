"""Scenes and group outlines: the spec's group rule, shapely closings, image vs sim path."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.calibration import pixels_to_table, table_to_pixels
from planner.errors import DegenerateContour, InvalidInput, NoParticlesFound
from planner.geometry import signed_area
from planner.perception import SegmentationSettings
from planner.scene import Scene, scene_from_image, scene_from_particles, scene_to_dict
from planner.synthetic import make_scene_image, place_discs, render_discs, synthetic_homography

R = 0.0065  # particle radius, metres


def shapely_closing(centres: np.ndarray, radius: float):
    """The spec's closing by independent geometry: union of discs, buffer out, buffer in."""
    discs = shapely.union_all([shapely.Point(p).buffer(radius, 64) for p in centres])
    return discs.buffer(radius, 64).buffer(-radius, 64)


def pair(gap_in_diameters: float) -> np.ndarray:
    d = 2 * R + gap_in_diameters * 2 * R
    return np.array([[0.0, 0.0], [d, 0.0]])


@pytest.mark.parametrize(
    ("gap", "groups"), [(0.0, 1), (0.5, 1), (0.8, 1), (0.95, 1), (1.05, 2), (2.0, 2)]
)
def test_group_rule_gap_below_one_diameter(gap, groups):
    scene = scene_from_particles(pair(gap), R, min_particles=1)
    assert len(scene.groups) == groups
    assert scene.particle_count == 2


def test_linked_pair_beyond_closing_reach_gets_one_outline():
    # gap 0.85 d = 1.7 r: linked by the rule, but a radius-r closing alone leaves two blobs
    scene = scene_from_particles(pair(0.85), R, min_particles=1)
    (group,) = scene.groups
    outline = shapely.Polygon(group.contour)
    assert outline.is_valid
    assert all(outline.contains(shapely.Point(p)) for p in pair(0.85))


def test_two_touching_discs_closed_form_area():
    # closing of two touching discs: 2 pi r^2 plus two notches of (sqrt 3 - pi / 2) r^2;
    # the sim path rasterises at r / 8, so a few percent of digitisation error is expected
    expected = (2 * math.pi + 2 * (math.sqrt(3) - math.pi / 2)) * R * R
    for angle in np.linspace(0, math.pi, 7):
        rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        scene = scene_from_particles(pair(0.0) @ rot.T + 0.01, R, min_particles=1)
        assert abs(signed_area(scene.main_group.contour)) == pytest.approx(expected, rel=0.04)


def test_single_disc_outline_is_the_disc():
    scene = scene_from_particles([[0.1, -0.05]], R, min_particles=1)
    g = scene.main_group
    assert abs(signed_area(g.contour)) == pytest.approx(math.pi * R * R, rel=0.04)
    np.testing.assert_allclose(g.centroid, [0.1, -0.05], atol=R / 50)
    assert g.cohesion.regularity == pytest.approx(1.0, abs=0.01)


def test_groups_largest_first_with_counts():
    rng = np.random.default_rng(3)
    big = rng.uniform(-0.04, 0.04, (40, 2))
    big = big[np.argsort(big[:, 0])]
    small = np.array([[0.2, 0.2], [0.2 + 2 * R, 0.2], [0.2, 0.2 + 2 * R]])
    scene = scene_from_particles(np.vstack([small, big]), R)
    counts = [g.particle_count for g in scene.groups]
    assert counts == sorted(counts, reverse=True)
    assert scene.particle_count == 43
    assert scene.main_group.particle_count >= counts[-1]
    assert any(g.particle_count == 3 and np.allclose(g.particles, small) for g in scene.groups)


@settings(max_examples=12)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 60), spread=st.floats(0.02, 0.08))
def test_outline_matches_shapely_closing(seed, n, spread):
    rng = np.random.default_rng(seed)
    centres = place_discs(rng, n, R * 1000, size=(400, 400), layout="pile") * 1e-3
    centres = centres - centres.mean(axis=0)
    centres *= spread / max(np.ptp(centres, axis=0).max(), 1e-9)
    centres = _away_from_the_two_thresholds(_spread_apart(centres), R)
    scene = scene_from_particles(centres, R, min_particles=1)
    truth = shapely_closing(centres, R)
    parts = list(truth.geoms) if hasattr(truth, "geoms") else [truth]
    # Each group's outline follows the outer boundary of shapely's closing of its discs.
    # The closing jumps where a radius-r probe just fits a bay (tangent to three discs):
    # there the digital closing (raster r / 8) may fill a bay the exact one leaves open, a
    # patch of up to pi r^2. So: 85 % of the outline within r / 4 of shapely's, and the
    # areas within 3 % plus one such patch.
    for g in scene.groups:
        outline = shapely.Polygon(g.contour)
        assert signed_area(g.contour) > 0  # CCW in the table frame
        assert not np.allclose(g.contour[0], g.contour[-1])  # first point not repeated
        assert all(outline.buffer(1e-9).contains(shapely.Point(p)) for p in g.particles)
        piece = shapely.union_all(
            [p for p in parts if p.intersects(shapely.MultiPoint(g.particles))]
        )
        hull = shapely.Polygon(piece.exterior) if piece.geom_type == "Polygon" else None
        # Pairs with a gap in (1.46 r, 2 r) are joined by the outline's bridges (the group
        # rule) but not by the plain closing; a ring of such bridges encloses a bay the
        # closing leaves open, so shapes there are compared only by containment above.
        gaps = np.linalg.norm(g.particles[:, None] - g.particles[None, :], axis=2) / R - 2.0
        bridged = bool(np.any((gaps > 2 * (math.sqrt(3) - 1)) & (gaps < 2.0)))
        if (
            not bridged
            and hull is not None
            and len(g.particles) == len([p for p in centres if hull.contains(shapely.Point(p))])
        ):
            ring = outline.exterior.segmentize(R / 16)
            d = shapely.distance(hull.exterior, shapely.points(np.asarray(ring.coords)))
            assert np.mean(d < R / 4) >= 0.85
            assert abs(outline.area - hull.area) <= 0.03 * hull.area + math.pi * R * R


def _spread_apart(centres: np.ndarray) -> np.ndarray:
    """Push overlapping discs apart (a few relaxation steps) so no two overlap."""
    c = centres.copy()
    for _ in range(200):
        d = c[:, None, :] - c[None, :, :]
        dist = np.linalg.norm(d, axis=2) + np.eye(len(c))
        overlap = np.clip(2 * R * 1.001 - dist, 0, None)
        if not overlap.any():
            break
        c += 0.5 * np.sum(d / dist[..., None] * overlap[..., None], axis=1)
    return c


def _away_from_the_two_thresholds(centres: np.ndarray, r: float) -> np.ndarray:
    """Drop discs until no pair has a gap near the two places where the contour jumps.

    The outline is discontinuous in the positions at the group rule's gap (2 r: a bridge
    appears) and where the radius-r closing starts to bridge a pair (2 (sqrt 3 - 1) r =
    1.46 r: a neck fills); there a sub-pixel change flips the outline by about r, whichever
    way it is computed, so configurations within those bands cannot agree within a pixel.
    """
    c = centres
    while True:
        gap = np.linalg.norm(c[:, None] - c[None, :], axis=2) / r - 2.0
        bad = ((gap > 1.25) & (gap < 1.7)) | ((gap > 1.85) & (gap < 2.15))
        if not bad.any():
            return c
        c = np.delete(c, int(bad.sum(axis=1).argmax()), axis=0)


def _ring_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (pixels) from points every 0.2 px along each ring to the other ring."""
    ra, rb = shapely.LinearRing(a), shapely.LinearRing(b)
    pa = shapely.points(np.asarray(ra.segmentize(0.2).coords))
    pb = shapely.points(np.asarray(rb.segmentize(0.2).coords))
    return np.concatenate([shapely.distance(rb, pa), shapely.distance(ra, pb)])


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_image_path_matches_sim_path_within_a_pixel(seed):
    H = synthetic_homography((480, 640), metres_per_px=1e-3)  # r = 6.5 px
    rng = np.random.default_rng(seed)
    centres_px = place_discs(rng, 110, 6.5, layout="pile", touching_fraction=0.5)
    centres_px = _away_from_the_two_thresholds(centres_px, 6.5)
    n = len(centres_px)
    assert n > 60
    synthetic = render_discs(centres_px, 6.5, seed=5)
    image_scene = scene_from_image(
        synthetic.image, SegmentationSettings(particle_radius_px=6.5), H_table_pixel=H
    )
    sim_scene = scene_from_particles(pixels_to_table(H, centres_px), R)
    assert image_scene.frame == sim_scene.frame == "table"
    assert image_scene.particle_count == sim_scene.particle_count == n
    assert len(image_scene.groups) == len(sim_scene.groups)
    sim_groups = list(sim_scene.groups)
    for gi in image_scene.groups:  # pair groups by centroid (equal counts may swap order)
        gs = min(sim_groups, key=lambda g: float(np.linalg.norm(g.centroid - gi.centroid)))
        sim_groups.remove(gs)
        assert gi.particle_count == gs.particle_count
        d = _ring_distances(table_to_pixels(H, gi.contour), table_to_pixels(H, gs.contour))
        # within a pixel: on average and for 95 % of the outline; never more than 2 px
        assert d.mean() <= 0.5
        assert np.percentile(d, 95) <= 1.25
        assert d.max() <= 2.0
        assert signed_area(gi.contour) > 0 and signed_area(gs.contour) > 0
        # mask pixels vs n pi r^2: an anti-aliased edge pixel passes the saturation threshold
        # at 25-35 % coverage (by colour), widening each disc by 0.2-0.3 px: +6-10 % area
        assert gi.occupied_area == pytest.approx(gs.occupied_area, rel=0.12)


def test_pixel_frame_scene_without_homography():
    synthetic = make_scene_image(60, seed=2)
    scene = scene_from_image(synthetic.image)
    assert scene.frame == "pixel"
    assert 5.0 < scene.particle_radius < 8.0
    outline = shapely.Polygon(scene.main_group.contour)
    assert outline.area == pytest.approx(abs(signed_area(scene.main_group.contour)))


def test_scene_to_dict_has_the_spec_fields():
    scene = scene_from_particles(np.array([[0, 0], [2 * R, 0], [R, 2 * R], [0.2, 0.2]]), R)
    data = json.loads(json.dumps(scene_to_dict(scene), allow_nan=False))
    assert data["main_group"] == 0
    assert len(data["groups"]) == 2
    g = data["groups"][0]
    for key in (
        "particle_count",
        "contour",
        "fourier",
        "area",
        "occupied_area",
        "centroid",
        "cohesion",
    ):
        assert key in g
    assert g["particle_count"] == 3
    assert g["fourier"]["harmonics"] == 5
    assert len(g["fourier"]["coefficients"]) == 11
    assert all(len(c) == 2 for c in g["fourier"]["coefficients"])
    assert set(g["cohesion"]) == {"density", "regularity", "cohesiveness"}
    assert g["occupied_area"] == pytest.approx(3 * math.pi * R * R)
    assert len(g["centroid"]) == 2 and all(len(p) == 2 for p in g["contour"])


def test_scene_main_group_of_empty_scene():
    with pytest.raises(NoParticlesFound):
        _ = Scene(groups=(), particle_radius=R).main_group


@pytest.mark.parametrize("count", [0, 1, 2])
def test_too_few_particles(count):
    with pytest.raises(NoParticlesFound):
        scene_from_particles(np.arange(count * 2).reshape(count, 2) * 0.05, R)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"harmonics": 0},
        {"harmonics": 65},
        {"samples": 2},
        {"min_particles": 0},
        {"radius": float("inf")},
        {"centres": [[0, 0], [1, 1], [float("nan"), 0]]},
        {"centres": [[0, 0, 1]]},
    ],
)
def test_bad_scene_arguments(kwargs):
    args = {"centres": [[0, 0], [0.013, 0], [0, 0.013]], "radius": R} | kwargs
    with pytest.raises(InvalidInput):
        scene_from_particles(**args)


def test_bad_homography():
    synthetic = make_scene_image(10, seed=1)
    for H in (np.zeros((3, 3)), np.eye(2), [[1, 0, 0], [0, 1, 0], [0, 0, float("nan")]]):
        with pytest.raises(InvalidInput):
            scene_from_image(synthetic.image, H_table_pixel=H)


def test_group_falls_back_to_the_outline_when_the_fourier_curve_has_no_area(monkeypatch):
    import planner.scene as scene_module

    def no_area(*args, **kwargs):
        raise DegenerateContour("no area")

    monkeypatch.setattr(scene_module, "cohesion_from_fourier", no_area)
    centres = np.array([[0.0, 0.0], [2 * R, 0.0], [R, 2 * R]])
    g = scene_from_particles(centres, R).main_group
    assert g.area == pytest.approx(shapely.Polygon(g.contour).area)
    assert 0.0 < g.cohesion.cohesiveness <= 1.0
