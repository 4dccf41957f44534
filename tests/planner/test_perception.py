"""Particle detection on synthetic images with known centres, and hostile images."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import shapely

from planner.errors import InvalidInput, NoParticlesFound
from planner.perception import HueRange, SegmentationSettings, detect_particles
from planner.scene import scene_from_image
from planner.synthetic import PALETTE_HSV, make_scene_image, render_discs


@pytest.mark.parametrize("n", [74, 95, 128, 140, 500])
def test_count_within_two_percent(n, pile_images):
    synthetic = pile_images[n]
    truth = synthetic.centres_px
    gaps = np.linalg.norm(truth[:, None] - truth[None, :], axis=2) + np.eye(n) * 1e9
    touching = int(np.sum(gaps.min(axis=1) < 2 * synthetic.radius_px + 0.5))
    assert touching >= 0.2 * n  # the images do hold touching discs
    detection = detect_particles(synthetic.image)
    assert abs(detection.centres_px.shape[0] - n) <= 0.02 * n
    # each true centre has a detection within 1.5 px (98 % of them at least)
    d = np.linalg.norm(truth[:, None] - detection.centres_px[None, :], axis=2).min(axis=1)
    assert np.mean(d < 1.5) >= 0.98
    assert detection.radius_px == pytest.approx(synthetic.radius_px, rel=0.1)


@pytest.mark.parametrize("n", [74, 140, 500])
def test_contours_enclose_every_particle_centre(n, pile_images):
    synthetic = pile_images[n]
    scene = scene_from_image(synthetic.image)
    outlines = [shapely.Polygon(g.contour) for g in scene.groups]
    for centre in synthetic.centres_px:
        p = shapely.Point(centre)
        assert any(o.contains(p) for o in outlines), centre
    assert abs(scene.particle_count - n) <= 0.02 * n
    counts = [g.particle_count for g in scene.groups]
    assert counts == sorted(counts, reverse=True)


def test_configured_radius_and_occupied_area():
    synthetic = make_scene_image(40, seed=4, layout="scatter", touching_fraction=0.0)
    detection = detect_particles(synthetic.image, SegmentationSettings(particle_radius_px=6.0))
    assert detection.radius_px == 6.0
    assert detection.centres_px.shape[0] == 40
    per_disc = detection.occupied_area_px / 40
    assert np.pi * 6.0**2 * 0.95 < per_disc < np.pi * 6.6**2
    assert detection.mask.shape == synthetic.image.shape[:2]
    assert detection.mask.dtype == np.uint8


def test_several_hue_ranges_select_colours():
    centres = np.array([[40.0 + 45 * k, 60.0] for k in range(7)])
    synthetic = render_discs(centres, 8.0, size=(120, 360), seed=0, colours_hsv=PALETTE_HSV)
    red_and_pink = HueRange(320.0, 15.0)  # wraps through 0: red (0) and pink (330)
    blue = HueRange(190.0, 230.0)
    only = detect_particles(synthetic.image, SegmentationSettings(colours=(red_and_pink, blue)))
    found = sorted(round(u) for u in only.centres_px[:, 0])
    hues = [h for h, _, _ in PALETTE_HSV]
    expected = sorted(round(centres[k, 0]) for k, h in enumerate(hues) if h in (0.0, 210.0, 330.0))
    assert found == expected
    assert detect_particles(synthetic.image).centres_px.shape[0] == 7
    # a saturation threshold above every palette colour finds nothing
    with pytest.raises(NoParticlesFound):
        detect_particles(
            synthetic.image, SegmentationSettings(colours=(HueRange(saturation_min=0.99),))
        )


def test_any_hue_range_has_one_interval_and_wrap_has_two():
    assert len(HueRange().bounds()) == 1
    assert len(HueRange(340.0, 20.0).bounds()) == 2
    lo, hi = HueRange(100.0, 140.0, 0.5, 0.2).bounds()[0]
    assert (lo[0], hi[0], lo[1], lo[2]) == (50, 70, 128, 51)


def test_empty_and_black_images():
    grey = np.full((120, 160, 3), 128, np.uint8)
    for image in (grey, np.zeros((120, 160, 3), np.uint8), np.full((120, 160, 3), 255, np.uint8)):
        with pytest.raises(NoParticlesFound):
            detect_particles(image)
        with pytest.raises(NoParticlesFound):
            scene_from_image(image)


@pytest.mark.parametrize("count", [1, 2])
def test_one_or_two_particles_are_too_few_for_a_scene(count):
    synthetic = render_discs(np.array([[50.0, 60.0], [120.0, 60.0]])[:count], 7.0)
    assert detect_particles(synthetic.image).centres_px.shape[0] == count
    with pytest.raises(NoParticlesFound, match="at least 3"):
        scene_from_image(synthetic.image)
    scene = scene_from_image(synthetic.image, min_particles=1)
    assert scene.particle_count == count


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((120, 160, 3), np.float32),
        np.zeros((120, 160, 3), np.uint16),
        np.zeros((120, 160), np.uint8),
        np.zeros((120, 160, 4), np.uint8),
        np.zeros((120, 160, 1), np.uint8),
        np.zeros((4, 4, 3), np.uint8),
        np.zeros((0, 0, 3), np.uint8),
        [[[0, 0, 0]]],
        "image.png",
        None,
    ],
)
def test_wrong_image_types(image):
    with pytest.raises(InvalidInput, match="image"):
        detect_particles(image)  # type: ignore[arg-type]


def test_tiny_specks_are_not_particles():
    image = np.full((100, 100, 3), 128, np.uint8)
    image[50, 50] = (255, 0, 0)  # one saturated pixel
    with pytest.raises(NoParticlesFound):
        detect_particles(image)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"colours": ()},
        {"colours": ("red",)},
        {"particle_radius_px": 0.5},
        {"particle_radius_px": float("nan")},
        {"min_area_fraction": 1.5},
        {"min_radius_px": 0.0},
        {"split_fraction": 0.4},
        {"split_fraction": 0.99},
        {"split_fraction": float("nan")},
    ],
)
def test_bad_settings(kwargs):
    with pytest.raises(InvalidInput):
        SegmentationSettings(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [{"hue_min_deg": -1.0}, {"hue_max_deg": 400.0}, {"saturation_min": 2.0}, {"value_min": -0.1}],
)
def test_bad_hue_ranges(kwargs):
    with pytest.raises(InvalidInput):
        HueRange(**kwargs)


def test_detection_does_not_modify_the_image():
    synthetic = make_scene_image(30, seed=9)
    before = synthetic.image.copy()
    detect_particles(synthetic.image)
    np.testing.assert_array_equal(before, synthetic.image)


def test_particles_cut_by_the_image_border():
    centres = np.array([[3.0, 40.0], [15.0, 40.0], [27.5, 40.0], [80.0, 117.0], [92.0, 117.0]])
    synthetic = render_discs(centres, 6.0, size=(120, 160), seed=3)
    scene = scene_from_image(synthetic.image)
    assert scene.particle_count == 5
    assert [g.particle_count for g in scene.groups] == [3, 2]
    for g in scene.groups:
        outline = shapely.Polygon(g.contour)
        assert outline.is_valid
        assert g.contour[:, 0].min() >= -1.0 and g.contour[:, 1].max() <= 120.0


def test_settings_of_the_wrong_type():
    synthetic = make_scene_image(10, seed=1)
    with pytest.raises(InvalidInput, match="SegmentationSettings"):
        detect_particles(synthetic.image, {"colours": []})  # type: ignore[arg-type]


@pytest.mark.parametrize("layout", ["pile", "scatter", "clusters"])
@pytest.mark.parametrize("radius", [2.5, 3.0, 6.0])
def test_every_centre_rounds_to_a_mask_pixel(layout, radius):
    # the reason detect_particles filters centres by the mask only when blobs were dropped
    # or the peak floor is low: a peak above 1.4 has no background pixel in its 3x3
    for seed in range(3):
        image = make_scene_image(60, seed=seed, radius_px=radius, layout=layout).image
        for settings in (SegmentationSettings(), SegmentationSettings(particle_radius_px=radius)):
            d = detect_particles(image, settings)
            u, v = np.rint(d.centres_px).astype(int).T
            assert np.all(d.mask[v, u] > 0)


def test_blurred_touching_dark_discs_each_keep_a_peak(monkeypatch):
    """Dark discs packed hexagonally (every neighbour touching, centres 2 r apart) on a light
    table, defocused: blur fills each interstice with their rims' darkness, and the split
    (``split_fraction``) still finds every disc at its centre; without it some are lost,
    unless the thick peaks they leave are split at their ridges (``planner.thick_peaks``),
    which finds each disc within a pixel too."""
    r = 5.5
    centres = np.array(
        [
            (200 + 2 * r * i + r * (j % 2), 150 + math.sqrt(3) * r * j)
            for j in range(6)
            for i in range(7)
        ]
    )
    synthetic = render_discs(centres, r, colours_hsv=[(20, 0.5, 0.18)] * 42, table_grey=150, seed=1)
    image = cv2.GaussianBlur(synthetic.image, (0, 0), 0.8)
    found = detect_particles(image).centres_px
    assert found.shape[0] == 42
    d = np.linalg.norm(centres[:, None] - found[None, :], axis=2).min(axis=1)
    assert d.max() < 1.0
    unsplit = detect_particles(image, SegmentationSettings(split_fraction=0.5)).centres_px
    assert unsplit.shape[0] == 42
    d = np.linalg.norm(centres[:, None] - unsplit[None, :], axis=2).min(axis=1)
    assert d.max() < 1.0
    import planner.perception

    monkeypatch.setattr(planner.perception, "split_thick", lambda c, v, dt, core: (c, v))
    neither = detect_particles(image, SegmentationSettings(split_fraction=0.5)).centres_px
    assert neither.shape[0] < 42


def test_weight_over_a_rectangle_is_the_full_frames_slice():
    """The boxed weight read over any rectangle equals the slice of the full-frame weight it
    stands for (zeros outside its box), views and padded copies alike."""
    from planner.box_dt import weight_over

    rng = np.random.default_rng(3)
    full = np.zeros((40, 50), np.float32)
    box = rng.random((12, 17)).astype(np.float32) + 0.5
    full[9:21, 14:31] = box
    for _ in range(200):
        x0, x1 = sorted(rng.integers(0, 51, 2))
        y0, y1 = sorted(rng.integers(0, 41, 2))
        if x0 == x1 or y0 == y1:
            continue
        got = weight_over(box, (14, 9), (int(x0), int(y0), int(x1), int(y1)))
        np.testing.assert_array_equal(got, full[y0:y1, x0:x1])


def test_particle_mask_weight_is_zero_outside_the_examined_boxes():
    """The default rule's full-frame weight (rebuilt from its box) lies in [0, 1], is set
    on the mask, and is 0 outside the boxes the table difference examines."""
    from planner.background import cells, estimate_model
    from planner.perception import particle_mask
    from planner.table_difference import pixel_boxes

    img = make_scene_image(60, seed=5, layout="pile").image
    mask, weight = particle_mask(img, SegmentationSettings())
    assert weight.shape == mask.shape and weight.dtype == np.float32
    assert weight.min() >= 0.0 and weight.max() <= 1.0
    assert np.count_nonzero(weight[mask > 0]) > 0.5 * np.count_nonzero(mask)
    outside = np.ones(mask.shape, bool)
    model = estimate_model(img, None, SegmentationSettings().table_tolerance, cells(img))
    for x0, y0, x1, y1 in pixel_boxes(model):
        outside[y0:y1, x0:x1] = False
    assert outside.any() and not np.any(weight[outside])
