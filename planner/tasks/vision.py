"""The vision check behind ``check()`` (the paper's vision-based task planner).

Counts the particles left on the table with image processing
(:func:`planner.perception.detect_particles`); when few remain, a more sensitive pass
(lower saturation/value thresholds, smaller minimum blob) looks again, since "basic image
processing could fail to detect them due to factors like varying lighting". With a VLM
configured, low counts are confirmed by it; the VLM also picks the starting candidate
trajectory. Every VLM failure falls back to the image-processing answer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from planner.calibration import CameraCalibration, table_region
from planner.errors import InvalidInput, NoParticlesFound
from planner.on_table import centres_on_table
from planner.perception import SegmentationSettings, check_image, detect_particles
from planner.tasks.vlm import VLMBackend
from planner.workspace import Workspace

VLM_POLICIES = ("max", "trust")


@dataclass(frozen=True)
class VisionSettings:
    """Thresholds of the vision check.

    Attributes:
        segmentation: the first pass (default: the spec's saturated-colour segmentation).
        sensitive_below: run the sensitive pass when the first pass counts <= this many.
        sensitive_saturation_min: HSV saturation floor (fraction) of the sensitive pass,
            replacing each colour class's; 0.2 against the default third.
        sensitive_value_min: HSV value floor (fraction) of the sensitive pass.
        sensitive_min_area_fraction: smallest blob of the sensitive pass, as a fraction of
            one particle's area (0.25 in the first pass).
        vlm_below: ask the VLM (when configured) when the count is <= this many.
        vlm_pick_below: let the VLM choose the starting candidate trajectory (the paper's
            "as the particle ensemble becomes smaller") when the particles seen on the table
            are <= this many.
        vlm_policy: ``"max"`` keeps the larger of the image and VLM counts (never releases
            early on a missed straggler); ``"trust"`` takes the VLM's count.
        table_margin_m: with a homography, only centres this far inside the table count.
    """

    segmentation: SegmentationSettings = field(default_factory=SegmentationSettings)
    sensitive_below: int = 10
    sensitive_saturation_min: float = 0.2
    sensitive_value_min: float = 0.08
    sensitive_min_area_fraction: float = 0.1
    vlm_below: int = 10
    vlm_pick_below: int = 20
    vlm_policy: str = "max"
    table_margin_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("sensitive_below", "vlm_below", "vlm_pick_below"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InvalidInput(f"{name} must be an integer >= 0, got {v!r}")
        for name in ("sensitive_saturation_min", "sensitive_value_min"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.0 <= v <= 1.0):
                raise InvalidInput(f"{name} must be a fraction in 0..1, got {v}")
        if not 0.0 <= self.sensitive_min_area_fraction < 1.0:
            raise InvalidInput(
                f"sensitive_min_area_fraction must be in [0, 1), got "
                f"{self.sensitive_min_area_fraction}"
            )
        if self.vlm_policy not in VLM_POLICIES:
            raise InvalidInput(f"vlm_policy must be one of {VLM_POLICIES}, got {self.vlm_policy!r}")
        if not (np.isfinite(self.table_margin_m) and self.table_margin_m >= 0):
            raise InvalidInput(f"table_margin_m must be >= 0 metres, got {self.table_margin_m}")

    def sensitive_segmentation(self) -> SegmentationSettings:
        """The first pass's settings with the sensitive pass's lower floors (for the
        default table-difference rule: half the colour distance)."""
        seg = self.segmentation
        area = min(seg.min_area_fraction, self.sensitive_min_area_fraction)
        if seg.colours is None:
            return replace(seg, colour_distance=max(1.0, 0.5 * seg.colour_distance),
                           min_area_fraction=area)  # fmt: skip
        colours = tuple(
            replace(
                c,
                saturation_min=min(c.saturation_min, self.sensitive_saturation_min),
                value_min=min(c.value_min, self.sensitive_value_min),
            )
            for c in seg.colours
        )
        return replace(
            self.segmentation,
            colours=colours,
            min_area_fraction=min(
                self.segmentation.min_area_fraction, self.sensitive_min_area_fraction
            ),
        )


@dataclass(frozen=True, eq=False)
class CheckResult:
    """What ``check()`` found.

    Attributes:
        on_table: the particles counted on the table (the decision-relevant figure).
        image_count: the first image-processing pass's count.
        sensitive_count: the sensitive pass's count, None when it did not run.
        vlm_count: the VLM's count, None when not asked or it failed.
        method: which figure ``on_table`` comes from: "image", "sensitive" or "vlm".
        centres_px: (n, 2) centres counted on the table (pixels) by the last image pass.
    """

    on_table: int
    image_count: int
    sensitive_count: int | None
    vlm_count: int | None
    method: str
    centres_px: np.ndarray


class VisionCheck:
    """Counts the particles left on the table in a top-down image.

    Args:
        settings: thresholds.
        vlm: optional VLM backend to confirm low counts and pick starting points.
        H_table_pixel: optional homography pixels -> table (metres); with ``workspace`` it
            restricts the count to centres over the table (the box and beyond are excluded).
        workspace: the cell geometry (needed with ``H_table_pixel`` or ``calibration``).
        calibration: optional camera calibration (homography and lens distortion), used
            instead of ``H_table_pixel``: the table's region and the centres' table positions
            are those perception uses (``planner.on_table``, with its gate-edge rule).
    """

    def __init__(
        self,
        settings: VisionSettings | None = None,
        *,
        vlm: VLMBackend | None = None,
        H_table_pixel: np.ndarray | None = None,
        workspace: Workspace | None = None,
        calibration: CameraCalibration | None = None,
    ) -> None:
        self.settings = settings or VisionSettings()
        self.vlm = vlm
        self.H = None
        self.calibration: CameraCalibration | None = None
        self._region: np.ndarray | None = None
        if calibration is not None:
            if not isinstance(calibration, CameraCalibration):
                raise InvalidInput(
                    f"calibration must be a CameraCalibration, got {type(calibration).__name__}"
                )
            H_table_pixel = calibration.H_table_pixel
        if H_table_pixel is not None:
            H = np.asarray(H_table_pixel, dtype=float)
            if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-15:
                raise InvalidInput(f"H_table_pixel must be a finite invertible 3x3, got {H.shape}")
            if workspace is None:
                raise InvalidInput("H_table_pixel needs the workspace to know the table")
            self.H = H
            self.calibration = calibration or CameraCalibration(H, np.eye(3))
        self.workspace = workspace

    def _count(self, image: np.ndarray, seg: SegmentationSettings) -> np.ndarray:
        region = None
        cal, ws = self.calibration, self.workspace
        if cal is not None and ws is not None:
            # the same table region perception uses: the floor, walls and box stay outside
            if self._region is None or self._region.shape != image.shape[:2]:
                self._region = table_region(cal, ws, image.shape[:2])
            region = self._region
        try:
            det = detect_particles(image, seg, region)
        except NoParticlesFound:
            return np.zeros((0, 2))
        if cal is None or ws is None or det.centres_px.shape[0] == 0:
            return det.centres_px
        margin = self.settings.table_margin_m
        _, px = centres_on_table(det.centres_px, det.mask, cal, ws, margin, det.radius_px)
        return px

    def check(self, image_rgb: np.ndarray) -> CheckResult:
        """Count the particles on the table in ``image_rgb`` (uint8 (H, W, 3) RGB).

        Raises:
            InvalidInput: not a uint8 RGB image. VLM failures never raise.
        """
        image = check_image(image_rgb)
        s = self.settings
        centres = self._count(image, s.segmentation)
        image_count = int(centres.shape[0])
        on_table, method, sensitive = image_count, "image", None
        if image_count <= s.sensitive_below:
            more = self._count(image, s.sensitive_segmentation())
            sensitive = int(more.shape[0])
            if sensitive > on_table:
                on_table, method, centres = sensitive, "sensitive", more
        vlm_count = None
        if self.vlm is not None and on_table <= s.vlm_below:
            vlm_count = self.vlm.count_remaining(image, on_table)
            if vlm_count is not None and (s.vlm_policy == "trust" or vlm_count > on_table):
                on_table, method = vlm_count, "vlm"
        return CheckResult(on_table, image_count, sensitive, vlm_count, method, centres)

    def pick_trajectory(
        self,
        image_rgb: np.ndarray,
        candidates: Sequence[object],
        default: int = 0,
        tolerance_m: float = 0.03,
    ) -> int:
        """The candidate trajectory to follow: the VLM's pick when it answers validly, else
        ``default`` (e.g. the pipeline's selection).

        Raises:
            InvalidInput: no candidates, or ``default`` out of range.
        """
        n = len(candidates)
        if n == 0:
            raise InvalidInput("pick_trajectory needs at least one candidate trajectory")
        if isinstance(default, bool) or not isinstance(default, int) or not 0 <= default < n:
            raise InvalidInput(f"default must be an index in 0..{n - 1}, got {default!r}")
        if self.vlm is None:
            return default
        gate = self.workspace.gate if self.workspace is not None else np.zeros(2)
        pick = self.vlm.pick_start(
            check_image(image_rgb),
            candidates,
            gate,
            H_table_pixel=self.H,
            tolerance_m=tolerance_m,
        )
        return default if pick is None else pick
