"""The top-down camera: D415 intrinsics, exact homographies, detections within 1.5 mm."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from planner.calibration import pixels_to_table, table_region
from planner.perception import detect_particles
from twin.camera import CameraSpec, TopDownCamera
from twin.errors import InvalidConfig


def test_intrinsics_follow_the_d415_colour_fov():
    # D415 RGB FOV 69.4 x 42.5 deg at 1920x1080; 640x480 is the 4:3 centre scaled by 4/9.
    spec = CameraSpec()
    assert (spec.width, spec.height) == (640, 480)
    assert spec.fx == pytest.approx(4 / 9 * 960 / math.tan(math.radians(69.4 / 2)), abs=0.5)
    assert spec.fy == pytest.approx(4 / 9 * 540 / math.tan(math.radians(42.5 / 2)), abs=0.5)
    assert (spec.cx, spec.cy) == (319.5, 239.5)


@pytest.mark.parametrize("z", [0.0, 0.0065, 0.02])
def test_homography_inverts_the_pinhole_projection(z):
    cam = TopDownCamera()
    rng = np.random.default_rng(0)
    xy = rng.uniform([-0.36, -0.28], [0.20, 0.28], size=(50, 2))
    uv = cam.project(np.column_stack([xy, np.full(50, z)]))
    # independent pinhole: camera at height h looking down, u along +x, v along -y
    h = cam.spec.height_m - z
    u = cam.spec.fx * xy[:, 0] / h + cam.spec.cx
    v = -cam.spec.fy * xy[:, 1] / h + cam.spec.cy
    np.testing.assert_allclose(uv, np.column_stack([u, v]), atol=1e-9)
    np.testing.assert_allclose(pixels_to_table(cam.homography_at(z), uv), xy, atol=1e-9)


def test_named_homographies():
    cam = TopDownCamera(particle_centre_z_m=0.0065)
    np.testing.assert_allclose(cam.H_table_pixel, cam.homography_at(0.0065))
    np.testing.assert_allclose(cam.H_surface_pixel, cam.homography_at(0.0))


def test_bad_camera_spec_is_rejected():
    with pytest.raises(InvalidConfig, match="fx"):
        CameraSpec(fx=-1.0)
    with pytest.raises(InvalidConfig, match="width"):
        CameraSpec(width=0)
    with pytest.raises(InvalidConfig, match="height_m"):
        CameraSpec(height_m=5.0)


def test_render_is_rgb_saturated_particles_on_grey_table(make_cell):
    cell = make_cell(particles=74, layout="random")
    obs, _ = cell.reset(seed=2)
    img = cell.render()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img, cell.render())  # deterministic
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    uv = np.round(cell.camera.project(obs.particles)).astype(int)
    sat_at_particles = hsv[uv[:, 1], uv[:, 0], 1]
    assert np.all(sat_at_particles > 255 / 3)
    corner = hsv[10:30, 10:30, 1]  # bare table near x = -0.36..-0.34, y = 0.26..0.28
    assert np.all(corner < 255 / 6)


@pytest.mark.parametrize("layout", ["random", "blob"])
def test_detected_particles_land_within_1p5_mm(make_cell, layout):
    cell = make_cell(particles=140, layout=layout)
    obs, _ = cell.reset(seed=3)
    # the table's region from the calibration, as the loop segments (without it the gate's
    # and the box's walls, unlike the table in colour, add a few false particles)
    region = table_region(cell.calibration, cell.workspace, (480, 640))
    det = detect_particles(cell.render(), region=region)
    assert len(det.centres_px) == 140
    found = pixels_to_table(cell.camera.H_table_pixel, det.centres_px)
    d = np.linalg.norm(obs.particles[:, None, :2] - found[None], axis=-1)
    assert np.all(d.min(axis=1) < 0.0015)
    assert len(set(d.argmin(axis=1).tolist())) == 140  # one detection per particle
