"""Camera image -> table-frame ``Scene`` of the particles left on the table: the one route by
which the loop (``twin.rollout``: the twin's episodes and ``sheepdog robot``) and the service's
``/v1/plan`` reach a scene from an image.

Particles already in the box are visible to the camera too; they are dropped by their
table-frame position, so the planner only sees the pile it must herd. The calibration
(``planner.calibration.CameraCalibration``, or a bare homography for an ideal lens) tells where
the table top is in the image (its outline, a little inset, is the segmentation's region) and
undistorts the detected centres before the homography. The groups are outlined from the
centres (``planner.scene.scene_from_particles``) with the cell's known particle radius, or the
radius perception estimated from the image when the caller does not know it (the service).
(Moved here from ``twin/perceive.py``, which re-exports it, so that the service can use it.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.calibration import CameraCalibration, table_region
from planner.errors import NoParticlesFound
from planner.on_table import centres_on_table
from planner.perception import Detection, SegmentationSettings, detect_particles
from planner.scene import Scene, scene_from_particles
from planner.table_tracker import TableTracker
from planner.workspace import Workspace

TABLE_MARGIN_M = 0.002
LOOP_PIXELS_PER_RADIUS = 6.0
"""Raster resolution of the loop's group outlines: 6 pixels per radius, finer than the
camera's 5.4 (cohesiveness within 0.003 of the default 8 on ten twin piles, about 20 %
faster)."""


@dataclass(frozen=True)
class Perceived:
    """One perception result: the scene (None when nothing is on the table) and the centres
    (n, 2) of the particles seen on the table, table frame, metres."""

    scene: Scene | None
    centres: np.ndarray


@dataclass(frozen=True)
class TableDetection:
    """Particles seen on the table in one image: centres (n, 2), table frame, metres, and
    the particle radius perception used (metres; None when nothing was detected)."""

    centres: np.ndarray
    radius_m: float | None


_REGIONS: dict[tuple, np.ndarray] = {}


def _cached_region(
    calibration: CameraCalibration, workspace: Workspace, shape: tuple[int, int]
) -> np.ndarray:
    """``table_region`` remembered for the last few calibrations (the loop asks every frame)."""
    key = (calibration.H_table_pixel.tobytes(), calibration.K.tobytes(),
           calibration.distortion, workspace, tuple(shape))  # fmt: skip
    region = _REGIONS.get(key)
    if region is None:
        if len(_REGIONS) >= 8:
            _REGIONS.clear()
        region = _REGIONS[key] = table_region(calibration, workspace, shape)
        region.setflags(write=False)
    return region


def _calibration(calibration: CameraCalibration | np.ndarray) -> CameraCalibration:
    if isinstance(calibration, CameraCalibration):
        return calibration
    return CameraCalibration(np.asarray(calibration, float), np.eye(3))


def detect_on_table(
    image: np.ndarray,
    calibration: CameraCalibration | np.ndarray,
    workspace: Workspace,
    settings: SegmentationSettings | None = None,
    background: np.ndarray | None = None,
    tracker: TableTracker | None = None,
) -> TableDetection:
    """The particles seen on the table in a top-down image (``calibration`` may be a bare
    ``H_table_pixel``, an ideal lens); the radius is perception's, in metres at the pile.
    ``tracker`` keeps the table's colour model between the frames of one episode
    (``planner.table_tracker``). Which detections are on the table: ``planner.on_table``."""
    calibration = _calibration(calibration)
    found = _detect(image, calibration, workspace, settings, background, tracker)
    if found is None:
        return TableDetection(np.zeros((0, 2)), None)
    xy, det = found
    c = det.centres_px.mean(axis=0)
    r = det.radius_px
    ends = calibration.to_table(np.array([c - (r, 0), c + (r, 0), c - (0, r), c + (0, r)]))
    radius = float(np.linalg.norm(ends[1] - ends[0]) + np.linalg.norm(ends[3] - ends[2])) / 4
    return TableDetection(xy, radius)


def _detect(
    image: np.ndarray,
    calibration: CameraCalibration,
    workspace: Workspace,
    settings: SegmentationSettings | None,
    background: np.ndarray | None,
    tracker: TableTracker | None,
) -> tuple[np.ndarray, Detection] | None:
    """``(xy, detection)``: the centres on the table (n, 2), metres, and the image's
    detection; None when nothing was detected."""
    region = _cached_region(calibration, workspace, image.shape[:2])
    try:
        det = detect_particles(
            image, settings or SegmentationSettings(), region, background, tracker
        )
    except NoParticlesFound:
        return None
    if det.centres_px.shape[0] == 0:
        return None
    xy, _ = centres_on_table(
        det.centres_px, det.mask, calibration, workspace, -TABLE_MARGIN_M, det.radius_px
    )
    return xy, det


def centres_from_image(
    image: np.ndarray,
    calibration: CameraCalibration | np.ndarray,
    workspace: Workspace,
    settings: SegmentationSettings | None = None,
    background: np.ndarray | None = None,
    tracker: TableTracker | None = None,
) -> np.ndarray:
    """Particle centres (n, 2) seen on the table in a top-down image, table frame, metres.

    ``calibration`` may be a bare ``H_table_pixel`` (an ideal lens); ``tracker``: as in
    ``detect_on_table``. (``detect_on_table``'s centres, without its radius: the loop
    groups with the cell's own.)
    """
    found = _detect(image, _calibration(calibration), workspace, settings, background, tracker)
    return np.zeros((0, 2)) if found is None else found[0]


def perceive(
    centres: np.ndarray,
    workspace: Workspace,
    harmonics: int,
    samples: int = 64,
    radius_m: float | None = None,
) -> Perceived:
    """Group the centres on the table into a scene (None when there are none); particles of
    ``radius_m`` (default: the workspace's)."""
    if centres.shape[0] == 0:
        return Perceived(None, centres)
    try:
        scene = scene_from_particles(
            centres,
            workspace.particle_radius_m if radius_m is None else radius_m,
            harmonics=harmonics,
            samples=samples,
            min_particles=1,
            pixels_per_radius=LOOP_PIXELS_PER_RADIUS,
        )
    except NoParticlesFound:
        return Perceived(None, centres)
    return Perceived(scene, centres)


def perceive_image(
    image: np.ndarray,
    calibration: CameraCalibration | np.ndarray,
    workspace: Workspace,
    harmonics: int = 5,
    samples: int = 64,
    settings: SegmentationSettings | None = None,
    background: np.ndarray | None = None,
    known_radius: bool = True,
    tracker: TableTracker | None = None,
) -> Perceived:
    """The scene of the particles on the table in a top-down RGB image (uint8 (H, W, 3)).

    Args:
        image: the camera frame.
        calibration: the camera (or a bare ``H_table_pixel``: pixels -> table, metres).
        workspace: the cell (its table region, gate and box; its particle radius when
            ``known_radius``).
        harmonics, samples: the groups' Fourier harmonics and contour samples.
        settings: segmentation settings (default: the spec's any-colour rule).
        background: an optional frame of the empty table (same size).
        known_radius: group with the workspace's particle radius (the loop: the cell's
            candies); False: with the radius perception estimated from the image.
        tracker: the episode's table colour model (``planner.table_tracker``), or None.

    Raises:
        planner.errors.InvalidInput: a bad image, background, calibration or options.
    """
    seen = detect_on_table(image, calibration, workspace, settings, background, tracker)
    radius = None if known_radius else seen.radius_m
    return perceive(seen.centres, workspace, harmonics, samples, radius)


__all__ = [
    "LOOP_PIXELS_PER_RADIUS",
    "TABLE_MARGIN_M",
    "Perceived",
    "TableDetection",
    "centres_from_image",
    "detect_on_table",
    "perceive",
    "perceive_image",
]
