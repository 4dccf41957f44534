"""Calibration: homography from synthetic ArUco images, rigid fits from touched points."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clients.calibration import (
    detect_markers,
    fit_rigid_transform,
    homography_from_markers,
    main,
)
from clients.errors import CalibrationError

# a known camera: table (x, y) metres -> pixels, x toward the image top, y toward the left
PX_PER_M = 800.0
CENTRE = np.array([320.0, 240.0])


def table_to_px(xy):
    xy = np.atleast_2d(xy)
    return np.column_stack([CENTRE[0] - PX_PER_M * xy[:, 1], CENTRE[1] - PX_PER_M * xy[:, 0]])


def marker_image(layout: dict[int, tuple[float, float]], side_px: int = 60) -> np.ndarray:
    img = np.full((480, 640), 255, np.uint8)
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    for mid, xy in layout.items():
        m = cv2.aruco.generateImageMarker(d, mid, side_px)
        cu, cv = table_to_px(xy)[0]
        u0, v0 = int(round(cu - side_px / 2)), int(round(cv - side_px / 2))
        img[v0 : v0 + side_px, u0 : u0 + side_px] = m
    return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)


LAYOUT = {3: (0.2, 0.3), 7: (0.2, -0.3), 11: (-0.2, -0.3), 12: (-0.2, 0.3), 20: (0.0, 0.1)}


def test_homography_from_markers_recovers_the_camera():
    fit = homography_from_markers(marker_image(LAYOUT), LAYOUT)
    assert fit.ids == tuple(sorted(LAYOUT))
    assert fit.rms_m < 1e-3
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.25, 0.25, (20, 2))
    px = table_to_px(pts)
    hom = np.column_stack([px, np.ones(len(px))]) @ fit.H_table_pixel.T
    np.testing.assert_allclose(hom[:, :2] / hom[:, 2:], pts, atol=2e-3)


def test_too_few_or_unknown_markers():
    img = marker_image({3: LAYOUT[3], 7: LAYOUT[7], 11: LAYOUT[11]})
    with pytest.raises(CalibrationError, match="at least 4"):
        homography_from_markers(img, LAYOUT)
    assert detect_markers(np.full((100, 100, 3), 255, np.uint8)) == {}
    with pytest.raises(CalibrationError):
        detect_markers(np.zeros((10, 10, 3)))


def _rotation(q):
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


quat = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.2)


@settings(max_examples=40)
@given(q=quat, t=st.tuples(*[st.floats(-1, 1)] * 3), seed=st.integers(0, 1000))
def test_rigid_fit_recovers_transform(q, t, seed):
    rng = np.random.default_rng(seed)
    R = _rotation(q)
    src = rng.uniform(-0.3, 0.3, (6, 3))
    dst = src @ R.T + np.array(t)
    T, rms = fit_rigid_transform(src, dst)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-8)
    np.testing.assert_allclose(T[:3, 3], t, atol=1e-8)
    assert rms < 1e-9


def test_rigid_fit_with_noise_and_a_planar_touch_set():
    rng = np.random.default_rng(1)
    R = _rotation([0.9, 0.0, 0.0, 0.3])  # a yaw, as for an arm on the table
    table = np.array([[0.1, 0.1, 0], [-0.2, 0.1, 0], [-0.2, -0.2, 0], [0.15, -0.2, 0], [0, 0, 0]])
    base = table @ R.T + [0.38, 0.08, 0.0] + rng.normal(0, 0.0005, table.shape)
    T, rms = fit_rigid_transform(table, base)
    assert abs(np.linalg.det(T[:3, :3]) - 1) < 1e-9  # proper rotation, never a reflection
    np.testing.assert_allclose(T[:3, :3], R, atol=0.01)
    assert rms < 0.001


def test_rigid_fit_rejects_degenerate_input():
    with pytest.raises(CalibrationError, match="at least 3"):
        fit_rigid_transform(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    with pytest.raises(CalibrationError, match="collinear"):
        fit_rigid_transform(line, line)
    with pytest.raises(CalibrationError, match="NaN"):
        fit_rigid_transform(np.full((3, 3), np.nan), np.zeros((3, 3)))
    with pytest.raises(CalibrationError, match="shape|\\(n, 3\\)"):
        fit_rigid_transform(np.zeros((3, 2)), np.zeros((3, 2)))


def test_cli_prints_config_snippets(tmp_path, capsys):
    pts = tmp_path / "touch.csv"
    R = _rotation([0.7, 0, 0, 0.7])
    rows = []
    for p in [[0.1, 0.1, 0], [-0.2, 0.1, 0], [-0.2, -0.2, 0], [0.15, -0.2, 0.01]]:
        b = R @ p + [0.38, 0.08, 0]
        rows.append(",".join(f"{v}" for v in [*p, *b]))
    pts.write_text("x_t,y_t,z_t,x_b,y_b,z_b\n" + "\n".join(rows) + "\n")
    assert main(["rigid", str(pts)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("T_base_table = [") and "rms residual" in out
    img = tmp_path / "markers.png"
    cv2.imwrite(str(img), marker_image(LAYOUT))
    markers = tmp_path / "markers.csv"
    markers.write_text("\n".join(f"{i},{x},{y}" for i, (x, y) in LAYOUT.items()))
    assert main(["homography", str(img), str(markers)]) == 0
    assert "H_table_pixel = [" in capsys.readouterr().out
    assert main(["homography", str(tmp_path / "none.png"), str(markers)]) == 2
