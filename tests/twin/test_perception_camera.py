"""Perception through the ``realistic`` camera: synthetic piles (centres known) of candy,
pale and dark particles, degraded by the twin's camera effects, over a fixed seed set.

The truth is independent of the detector: the discs' drawn centres, moved by the lens
distortion with OpenCV's own ``projectPoints`` (the Brown-Conrady model), and compared with
the detections undistorted back. The pixel scale of the twin's camera (1.2 mm per pixel at
the table) turns pixel errors into millimetres.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planner.calibration import LensDistortion, undistort_pixels
from planner.errors import InvalidInput, NoParticlesFound
from planner.perception import detect_particles
from planner.synthetic import place_discs, render_discs
from twin.camera import CameraSpec
from twin.camera_effects import CameraEffects, apply_effects, draw_effects

K = CameraSpec().K
MM_PER_PX = 1.2
KINDS = {  # table grey level, particle colours (hue deg, saturation, value)
    "candy": (140, [(0.0, 0.85, 0.9), (55.0, 0.9, 0.9), (120.0, 0.8, 0.75), (210.0, 0.85, 0.85)]),
    "pale": (45, [(45.0, 0.08, 0.95), (40.0, 0.15, 0.9), (30.0, 0.1, 0.85)]),
    "dark": (200, [(20.0, 0.6, 0.25), (0.0, 0.1, 0.12), (25.0, 0.65, 0.3)]),
}
FRAMES = 120  # 40 per kind


def projected(centres_px: np.ndarray, distortion: LensDistortion) -> np.ndarray:
    """Where a lens with ``distortion`` shows ideal pixels (OpenCV's projectPoints)."""
    rays = np.column_stack([(centres_px - K[:2, 2]) / np.diag(K)[:2], np.ones(len(centres_px))])
    pts, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, distortion.coefficients)
    return pts.reshape(-1, 2)


def frame(index: int) -> tuple[str, np.ndarray, np.ndarray, CameraEffects]:
    """(kind, realistic image, true ideal centres, the camera) of frame ``index``."""
    rng = np.random.default_rng([index, 5])
    kind = tuple(KINDS)[index % 3]
    table, palette = KINDS[kind]
    n = int(rng.integers(74, 501))
    radius = float(rng.uniform(5.0, 7.0))
    layout = ("pile", "scatter", "clusters")[int(rng.integers(3))]
    centres = place_discs(rng, n, radius, layout=layout, touching_fraction=0.4)
    colours = [palette[int(k)] for k in rng.integers(len(palette), size=n)]
    ideal = render_discs(centres, radius, seed=index, table_grey=table, colours_hsv=colours)
    effects = draw_effects("realistic", rng)
    return kind, apply_effects(ideal.image, effects, K, rng), centres, effects


@pytest.fixture(scope="module")
def results() -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {k: [] for k in KINDS}
    for index in range(FRAMES):
        kind, image, truth, effects = frame(index)
        found = detect_particles(image).centres_px
        undistorted = undistort_pixels(K, effects.distortion, found)
        d = np.linalg.norm(truth[:, None] - undistorted[None], axis=2).min(axis=1)
        out[kind].append((abs(len(found) - len(truth)) / len(truth), MM_PER_PX * np.median(d)))
    return out


@pytest.mark.parametrize("kind", list(KINDS))
def test_counts_within_two_percent_on_realistic_frames(results, kind):
    counts = [c for c, _ in results[kind]]
    assert len(counts) == FRAMES // 3
    assert sum(c <= 0.02 for c in counts) >= 0.95 * len(counts), sorted(counts)[-5:]
    assert max(counts) <= 0.05


@pytest.mark.parametrize("kind", list(KINDS))
def test_median_centre_error_below_a_millimetre(results, kind):
    errors = [e for _, e in results[kind]]
    assert float(np.median(errors)) <= 1.0
    assert max(errors) <= 1.5


def test_distortion_model_is_opencvs():
    d = LensDistortion(-0.1, 0.03, 0.001, -0.002)
    pts = np.array([[0.0, 0.0], [639.0, 479.0], [100.0, 400.0], [319.5, 239.5]])
    from planner.calibration import distort_pixels

    np.testing.assert_allclose(distort_pixels(K, d, pts), projected(pts, d), atol=1e-9)
    np.testing.assert_allclose(undistort_pixels(K, d, projected(pts, d)), pts, atol=1e-6)


def test_ideal_effects_leave_the_frame_alone():
    image = render_discs(np.array([[50.0, 50.0]]), 6.0).image
    assert apply_effects(image, CameraEffects(), K, np.random.default_rng(0)) is image
    assert draw_effects("ideal", np.random.default_rng(0)).is_ideal


def test_realistic_draws_depend_on_the_seed_only():
    a = draw_effects("realistic", np.random.default_rng([3, 17]))
    b = draw_effects("realistic", np.random.default_rng([3, 17]))
    c = draw_effects("realistic", np.random.default_rng([4, 17]))
    assert a == b and a != c and not a.is_ideal


def test_exposure_and_noise_statistics():
    flat = np.full((200, 200, 3), 100, np.uint8)
    out = apply_effects(flat, CameraEffects(exposure=1.5, read_noise=4.0), K,
                        np.random.default_rng(1)).astype(float)  # fmt: skip
    assert out.mean() == pytest.approx(150.0, abs=0.2)
    assert out.std() == pytest.approx(4.0, rel=0.05)
    shot = apply_effects(flat, CameraEffects(shot_gain=0.5), K, np.random.default_rng(2))
    assert shot.astype(float).std() == pytest.approx(np.sqrt(0.5 * 100), rel=0.05)


def test_bad_frames_keep_clear_errors():
    black = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(NoParticlesFound, match="black"):
        detect_particles(black)
    white = np.full((480, 640, 3), 255, np.uint8)
    with pytest.raises(NoParticlesFound, match="saturated"):
        detect_particles(white)
    empty = render_discs(np.zeros((0, 2)), 6.0).image
    with pytest.raises(NoParticlesFound, match="no particle"):
        detect_particles(empty)
    kind, image, _, _ = frame(0)
    with pytest.raises(InvalidInput, match="background frame"):
        detect_particles(image, background=image[:240])


def test_reference_frame_of_the_empty_table_is_used():
    rng = np.random.default_rng(7)
    centres = place_discs(rng, 120, 6.0)
    pale = [(40.0, 0.1, 0.9)] * 120
    shadow = CameraEffects(shadow=0.5, shadow_width=0.05, shadow_angle_deg=0.0)
    full = render_discs(centres, 6.0, table_grey=60, colours_hsv=pale, noise=0.0).image
    bare = render_discs(np.zeros((0, 2)), 6.0, table_grey=60, noise=0.0).image
    with_shadow = apply_effects(full, shadow, K, rng)
    empty = apply_effects(bare, shadow, K, rng)
    found = detect_particles(with_shadow, background=empty).centres_px
    assert abs(len(found) - 120) <= 2
