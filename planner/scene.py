"""Scenes: the particle groups of one observation, each with its contour, Fourier contour and
cohesion; built from a sim state (centres + radius) or from an image. Largest group first.

Choices (documented once here):
  * ``Group.contour`` is the spec's expanded outline (outer boundary of the closing of the
    group's discs with a disc of one particle radius), a polygon CCW in the scene's frame;
    ``Group.fourier`` is its fit with ``harmonics`` harmonics, ``Group.area`` (beta) and
    ``Group.centroid`` come analytically from the Fourier coefficients, and the cohesion uses
    the Fourier contour sampled at ``samples`` points.
  * Occupied area alpha: from a sim state, (particles in the group) * pi r^2, exact for
    non-overlapping discs; from an image, the group's particle pixels in the segmentation
    mask (what the camera actually sees), mapped to m^2 with the homography's local area
    scale at the group's centroid when a homography is given.
  * Orientation: in the table frame "CCW" is the usual positive orientation. In the pixel
    frame (u right, v down) contours have positive shoelace area in (u, v), which looks
    clockwise on screen; mapping them with a homography to the table frame and re-orienting
    gives CCW there (``ensure_ccw`` after the mapping handles mirror-image calibrations).
  * "Largest" means most particles, ties broken by occupied area.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from planner.calibration import area_scale, check_homography, pixels_to_table
from planner.cohesion import Cohesion, cohesion_from_fourier, cohesion_from_polygon
from planner.errors import DegenerateContour, InvalidInput, NoParticlesFound
from planner.fourier import (
    FourierContour,
    check_harmonics,
    check_samples,
    clean_contour,
    fit_points,
    shoelace_area,
)
from planner.geometry import polygon_centroid, signed_area
from planner.outline import check_centres, check_radius, outline_groups, outlines_from_particles
from planner.perception import Detection, SegmentationSettings, detect_particles

Frame = Literal["table", "pixel"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Group:
    """One connected group of particles.

    Attributes:
        particles: (n, 2) particle centres (metres in the table frame, or pixels).
        particle_radius: particle radius, same units.
        contour: (m, 2) expanded outline, CCW in the scene's frame, first point not repeated.
        fourier: the outline's Fourier contour.
        area: beta, the Fourier contour's enclosed area (units^2).
        occupied_area: alpha, the area the group's particles cover (units^2).
        centroid: (2,) area centroid of the Fourier contour.
        cohesion: density, regularity and cohesiveness of the group.
        samples: number of Fourier contour points the cohesion was computed on.
    """

    particles: np.ndarray
    particle_radius: float
    contour: np.ndarray
    fourier: FourierContour
    area: float
    occupied_area: float
    centroid: np.ndarray
    cohesion: Cohesion
    samples: int = 64

    @property
    def particle_count(self) -> int:
        """Number of particles in the group."""
        return int(self.particles.shape[0])


@dataclass(frozen=True, eq=False)
class Scene:
    """All groups of one observation, largest first.

    Attributes:
        groups: the groups, ``groups[0]`` the main group.
        particle_radius: particle radius in the scene's units.
        frame: "table" (metres) or "pixel".
    """

    groups: tuple[Group, ...]
    particle_radius: float
    frame: Frame = "table"

    @property
    def main_group(self) -> Group:
        """The largest group (most particles).

        Raises:
            NoParticlesFound: the scene has no group.
        """
        if not self.groups:
            raise NoParticlesFound("the scene has no particle group")
        return self.groups[0]

    @property
    def particle_count(self) -> int:
        """Particles over all groups."""
        return sum(g.particle_count for g in self.groups)


def make_group(
    particles: np.ndarray,
    radius: float,
    contour: np.ndarray,
    occupied_area: float,
    harmonics: int,
    samples: int,
) -> Group:
    """Fit and measure one group (trusted inputs; contour in any orientation).

    Should the N-harmonic curve of a very thin outline enclose no area, the group's area,
    centroid and cohesion come from the outline polygon instead (logged as a warning), so
    one odd group never fails a whole scene.
    """
    outline = contour if shoelace_area(contour) > 0 else contour[::-1].copy()
    fc = fit_points(clean_contour(np.asarray(outline, dtype=float)), harmonics)
    try:
        area, centroid = fc.area, fc.centroid
        cohesion = cohesion_from_fourier(fc, occupied_area, samples)
    except DegenerateContour:
        log.warning("Fourier contour of a %d-particle group has no area", len(particles))
        area, centroid = abs(signed_area(outline)), polygon_centroid(outline)
        cohesion = cohesion_from_polygon(outline, occupied_area)
    return Group(
        particles=particles,
        particle_radius=radius,
        contour=outline,
        fourier=fc,
        area=area,
        occupied_area=occupied_area,
        centroid=centroid,
        cohesion=cohesion,
        samples=samples,
    )


def _check_min(min_particles: object) -> int:
    if isinstance(min_particles, bool) or not isinstance(min_particles, int) or min_particles < 1:
        raise InvalidInput(f"min_particles must be an integer >= 1, got {min_particles!r}")
    return min_particles


def scene_from_particles(
    centres: object,
    radius: object,
    harmonics: int = 5,
    samples: int = 64,
    min_particles: int = 3,
    pixels_per_radius: float = 8.0,
) -> Scene:
    """Scene from a sim state: particle centres and their radius (no image is rendered).

    Args:
        centres: (n, 2) particle centres, metres, table frame.
        radius: particle radius, metres.
        harmonics: Fourier harmonics N, 1..64.
        samples: contour points for the cohesion metric, 3..100000.
        min_particles: fewer particles than this raise NoParticlesFound (default 3).
        pixels_per_radius: resolution of the outlines' raster (``outlines_from_particles``),
            1..64; 8 by default, the loop uses 6 (cohesiveness within 0.003 of 8's).

    Raises:
        InvalidInput: bad shapes, NaN/inf, radius, harmonics or samples.
        NoParticlesFound: fewer than ``min_particles`` centres.
    """
    h, n = check_harmonics(harmonics), check_samples(samples)
    pts = check_centres(centres, _check_min(min_particles))
    r = check_radius(radius)
    disc = math.pi * r * r
    ppr = float(pixels_per_radius)
    if not (math.isfinite(ppr) and 1.0 <= ppr <= 64.0):
        raise InvalidInput(f"pixels_per_radius must be in 1..64, got {pixels_per_radius!r}")
    groups = tuple(
        make_group(pts[members], r, contour, members.size * disc, h, n)
        for contour, members in outlines_from_particles(pts, r, ppr)
    )
    return Scene(groups=groups, particle_radius=r, frame="table")


def scene_from_detection(
    detection: Detection,
    H_table_pixel: object = None,
    harmonics: int = 5,
    samples: int = 64,
    min_particles: int = 3,
) -> Scene:
    """Scene from detected particles; table frame when a homography is given, else pixels.

    Raises:
        InvalidInput: bad homography, harmonics or samples.
        NoParticlesFound: fewer than ``min_particles`` particles detected.
    """
    h, n = check_harmonics(harmonics), check_samples(samples)
    if not isinstance(detection, Detection):
        raise InvalidInput(f"detection must be a Detection, got {type(detection).__name__}")
    count = detection.centres_px.shape[0]
    if count < _check_min(min_particles):
        raise NoParticlesFound(
            f"found {count} particle(s) in the image, need at least {min_particles}"
        )
    H = None if H_table_pixel is None else check_homography(H_table_pixel)
    x, y, w, hh = detection.roi
    if w == 0 or hh == 0:  # no ROI recorded: the whole mask
        x, y, w, hh = 0, 0, detection.mask.shape[1], detection.mask.shape[0]
    offset = np.array([x, y], dtype=float)
    outlines = outline_groups(
        np.ascontiguousarray(detection.mask[y : y + hh, x : x + w]),
        detection.centres_px - offset,
        detection.radius_px,
    )
    r_px = detection.radius_px
    if H is None:
        groups = tuple(
            make_group(
                detection.centres_px[o.members], r_px, o.contour + offset, o.occupied_px, h, n
            )
            for o in outlines
        )
        return Scene(groups=groups, particle_radius=r_px, frame="pixel")
    centre_px = detection.centres_px.mean(axis=0)
    r_table = r_px * math.sqrt(area_scale(H, centre_px))
    groups = tuple(
        make_group(
            pixels_to_table(H, detection.centres_px[o.members]),
            r_table,
            pixels_to_table(H, o.contour + offset),
            o.occupied_px * area_scale(H, detection.centres_px[o.members].mean(axis=0)),
            h,
            n,
        )
        for o in outlines
    )
    return Scene(groups=groups, particle_radius=r_table, frame="table")


def scene_from_image(
    image: np.ndarray,
    settings: SegmentationSettings | None = None,
    H_table_pixel: object = None,
    harmonics: int = 5,
    samples: int = 64,
    min_particles: int = 3,
    background: np.ndarray | None = None,
) -> Scene:
    """Scene from a top-down RGB image (uint8 (H, W, 3)).

    Pixel frame results unless ``H_table_pixel`` (pixels -> table, metres) is given;
    ``background`` is an optional frame of the empty table (uint8 RGB, same size).

    Raises:
        InvalidInput: bad image, settings values, homography, harmonics or samples.
        NoParticlesFound: no (or fewer than ``min_particles``) particles in the image.
    """
    h, n = check_harmonics(harmonics), check_samples(samples)
    detection = detect_particles(image, settings, background=background)
    return scene_from_detection(detection, H_table_pixel, h, n, min_particles)


def _points(arr: np.ndarray) -> list[list[float]]:
    return [[float(a), float(b)] for a, b in np.asarray(arr, dtype=float)]


def group_to_dict(group: Group) -> dict[str, Any]:
    """One group in the spec's JSON form (plus ``particles`` and ``fourier_contour``)."""
    return {
        "particle_count": group.particle_count,
        "contour": _points(group.contour),
        "fourier": {
            "harmonics": group.fourier.harmonics,
            "coefficients": group.fourier.to_pairs(),
        },
        "fourier_contour": _points(group.fourier.sample(group.samples)),
        "area": float(group.area),
        "occupied_area": float(group.occupied_area),
        "centroid": [float(group.centroid[0]), float(group.centroid[1])],
        "cohesion": group.cohesion.to_dict(),
        "particles": _points(group.particles),
    }


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """A scene as plain JSON-ready data (pure, no I/O): the spec's ``/v1/analyze`` body.

    ``main_group`` is the index of the main group in ``groups`` (always 0: largest first).
    """
    return {
        "groups": [group_to_dict(g) for g in scene.groups],
        "main_group": 0,
        "frame": scene.frame,
        "particle_radius": float(scene.particle_radius),
        "particle_count": scene.particle_count,
    }
