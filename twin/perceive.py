"""The loop's eyes: camera image (or the true state) -> table-frame ``Scene`` of the particles
left on the table. Particles already in the box are visible to the camera too; they are
dropped by their table-frame position, so the planner only sees the pile it must herd.

The calibration (``planner.calibration.CameraCalibration``) tells where the table top is in
the image (its outline, a little inset, is the segmentation's region) and
undistorts the detected centres before the homography."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from planner.calibration import CameraCalibration
from planner.errors import NoParticlesFound
from planner.perception import SegmentationSettings, detect_particles
from planner.scene import Scene, scene_from_particles
from planner.workspace import Workspace

TABLE_MARGIN_M = 0.002
REGION_INSET_M = 0.003


@dataclass(frozen=True)
class Perceived:
    """One perception result: the scene (None when nothing is on the table) and the centres."""

    scene: Scene | None
    centres: np.ndarray  # (n, 2) table frame, metres, particles seen on the table


def table_region(
    calibration: CameraCalibration, workspace: Workspace, shape: tuple[int, int]
) -> np.ndarray:
    """uint8 (H, W) mask of the table top in the image, shrunk by ``REGION_INSET_M`` (the
    calibration maps the plane of particle centres, where the table's edge appears a few
    pixels farther out than on the table's surface; the floor must stay outside)."""
    m = -REGION_INSET_M
    (x0, x1), (y0, y1) = workspace.table_x, workspace.table_y
    t = np.linspace(0.0, 1.0, 17)[:-1, None]
    a = np.array([x0 - m, y0 - m])
    b = np.array([x1 + m, y0 - m])
    c = np.array([x1 + m, y1 + m])
    d = np.array([x0 - m, y1 + m])
    ring = np.vstack([p + t * (q - p) for p, q in ((a, b), (b, c), (c, d), (d, a))])
    pixels = calibration.to_image(ring)
    region = np.zeros(shape, np.uint8)
    cv2.fillPoly(region, [np.rint(pixels).astype(np.int32)], 255)
    return region


def centres_from_image(
    image: np.ndarray,
    calibration: CameraCalibration | np.ndarray,
    workspace: Workspace,
    settings: SegmentationSettings | None = None,
    background: np.ndarray | None = None,
) -> np.ndarray:
    """Particle centres (n, 2) seen on the table in a top-down image, table frame, metres.

    ``calibration`` may be a bare ``H_table_pixel`` (an ideal lens).
    """
    if not isinstance(calibration, CameraCalibration):
        calibration = CameraCalibration(np.asarray(calibration, float), np.eye(3))
    region = table_region(calibration, workspace, image.shape[:2])
    try:
        det = detect_particles(image, settings or SegmentationSettings(), region, background)
    except NoParticlesFound:
        return np.zeros((0, 2))
    if det.centres_px.shape[0] == 0:
        return np.zeros((0, 2))
    xy = calibration.to_table(det.centres_px)
    return xy[workspace.on_table(xy, margin_m=-TABLE_MARGIN_M) & ~workspace.in_box(xy)]


def perceive(
    centres: np.ndarray, workspace: Workspace, harmonics: int, samples: int = 64
) -> Perceived:
    """Group the centres on the table into a scene (None when there are none)."""
    if centres.shape[0] == 0:
        return Perceived(None, centres)
    try:
        scene = scene_from_particles(
            centres,
            workspace.particle_radius_m,
            harmonics=harmonics,
            samples=samples,
            min_particles=1,
        )
    except NoParticlesFound:
        return Perceived(None, centres)
    return Perceived(scene, centres)
