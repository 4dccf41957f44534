"""`sheepdog analyze IMAGE`: contour, Fourier coefficients and cohesion of the particle groups.

Exit codes: 0 analysed, 1 no particles found in the image, 2 bad arguments or an unreadable
image. ``--json`` prints the spec's ``/v1/analyze`` body (pixel frame); ``--overlay OUT.png``
draws the expanded contour (blue), the Fourier contour (yellow), its centroid (red) and
the particle centres (white) on the image.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from planner.errors import InvalidImage, NoParticlesFound, PlannerError
from planner.fourier import check_harmonics, check_samples
from planner.image_decode import DEFAULT_MAX_PIXELS, decode_image
from planner.perception import SegmentationSettings
from planner.scene import Scene, scene_from_image, scene_to_dict
from sheepdog.commands import CommandError

MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_PIXELS = DEFAULT_MAX_PIXELS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="contour, Fourier coefficients and cohesion of the particle groups in an image",
        description="Analyse a top-down image of particles (saturated colours on a grey table).",
    )
    p.add_argument("image", type=Path, help="PNG or JPEG image, top-down view")
    p.add_argument("--harmonics", type=int, default=5, help="Fourier harmonics N (1..64)")
    p.add_argument("--samples", type=int, default=64, help="contour points for the metric")
    p.add_argument("--json", action="store_true", help="print the groups as JSON")
    p.add_argument("--overlay", type=Path, default=None, help="write an annotated PNG here")
    p.add_argument(
        "--radius-px",
        type=float,
        default=None,
        help="particle radius in pixels (default: estimate)",
    )
    p.add_argument("--min-particles", type=int, default=3, help="fewer particles than this: exit 1")
    p.set_defaults(run=run)


def read_image(path: Path, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Decode a PNG/JPEG/BMP file into uint8 RGB (H, W, 3), refusing huge or broken files.

    The planner's guarded decode reads the header first: a file declaring more than
    ``max_pixels`` is refused before any pixel is decoded.

    Raises:
        CommandError: missing, unreadable, oversized, corrupt, truncated or not an image.
    """
    if not path.is_file():
        raise CommandError(f"image file not found: {path}")
    size = path.stat().st_size
    if size == 0 or size > MAX_FILE_BYTES:
        raise CommandError(
            f"{path}: file size {size} bytes is not a usable image (empty or > 64 MB)"
        )
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CommandError(f"{path}: cannot read the file ({exc.strerror})") from None
    try:
        return decode_image(data, max_pixels)
    except InvalidImage as exc:
        raise CommandError(f"{path}: not a usable image: {exc}") from None


def draw_overlay(image_rgb: np.ndarray, scene: Scene) -> np.ndarray:
    """A BGR copy of the image with each group's outlines, centroid and particles drawn."""
    out = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR)
    for group in scene.groups:
        outline = np.rint(group.contour).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [outline], True, (255, 0, 0), 1, cv2.LINE_AA)
        fourier = np.rint(group.fourier.sample(256)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [fourier], True, (0, 255, 255), 1, cv2.LINE_AA)
        for u, v in np.rint(group.particles).astype(int):
            cv2.circle(out, (int(u), int(v)), 1, (255, 255, 255), -1)
        cu, cv = (int(x) for x in np.rint(group.centroid))
        cv2.drawMarker(out, (cu, cv), (0, 0, 255), cv2.MARKER_CROSS, 9, 2)
    return out


def summary(scene: Scene) -> str:
    """A few human-readable lines: one per group, main group first."""
    lines = [
        f"{scene.particle_count} particles in {len(scene.groups)} group(s), "
        f"radius {scene.particle_radius:.2f} px"
    ]
    for k, g in enumerate(scene.groups):
        c = g.cohesion
        lines.append(
            f"group {k}{' (main)' if k == 0 else ''}: {g.particle_count} particles, "
            f"area {g.area:.0f} px^2, centroid ({g.centroid[0]:.1f}, {g.centroid[1]:.1f}), "
            f"density {c.density:.3f} regularity {c.regularity:.3f} "
            f"cohesiveness {c.cohesiveness:.3f}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        harmonics = check_harmonics(args.harmonics)
        samples = check_samples(args.samples)
        settings = SegmentationSettings(particle_radius_px=args.radius_px)
    except PlannerError as exc:
        raise CommandError(str(exc)) from None
    if args.min_particles < 1:
        raise CommandError(f"--min-particles must be >= 1, got {args.min_particles}")
    if args.overlay is not None and args.overlay.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise CommandError(f"--overlay must end in .png or .jpg, got {args.overlay}")
    image = read_image(args.image)
    try:
        scene = scene_from_image(
            image, settings, harmonics=harmonics, samples=samples, min_particles=args.min_particles
        )
    except NoParticlesFound as exc:
        print(f"sheepdog analyze: {args.image}: {exc}", file=sys.stderr)
        if args.json:
            print(json.dumps({"groups": [], "main_group": None}))
        return 1
    except PlannerError as exc:
        raise CommandError(f"{args.image}: {exc}") from None
    if args.overlay is not None:
        args.overlay.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(args.overlay), draw_overlay(image, scene)):
            raise CommandError(f"could not write the overlay to {args.overlay}")
    if args.json:
        print(json.dumps(scene_to_dict(scene), allow_nan=False))
    else:
        print(summary(scene))
        if args.overlay is not None:
            print(f"overlay written to {args.overlay}")
    return 0
