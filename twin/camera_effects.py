"""What a real colour camera adds to the twin's ideal frame: light, lens, focus, sensor, JPEG.

``apply_effects(image, effects, rng)`` is a pure step on a rendered RGB frame (whatever
renders it), in the order the light takes:

1. light: illumination field = vignetting (relative fall-off ``vignetting`` at the image
   corners, quadratic in the radius) times a soft shadow across the frame (a smoothstep of
   depth ``shadow`` over ``shadow_width`` of the diagonal at angle ``shadow_angle_deg``);
2. lens: Brown-Conrady distortion (``planner.calibration.LensDistortion``), the ideal
   frame resampled (bilinear) at the undistorted position of each output pixel;
3. defocus: a Gaussian blur of standard deviation ``defocus_px``;
4. exposure and white balance: per-channel gains ``exposure * white_balance``;
5. sensor noise: shot noise (variance ``shot_gain`` times the level, in 8-bit levels) plus
   read noise (standard deviation ``read_noise``), then rounding and clipping to 0..255;
6. JPEG compression at ``jpeg_quality`` (None: none), as OpenCV encodes (4:2:0 chroma).

Presets: ``ideal`` (no effect: the frame is returned as rendered) and ``realistic`` (each
episode draws its camera from the ranges of ``REALISTIC``, from the episode's seed, so an
evaluation sees many cameras; the loop is told the drawn lens distortion, as a calibrated
camera would be). The noise of each frame comes from the generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from planner.calibration import LensDistortion, undistort_pixels
from twin.errors import InvalidConfig

CAMERA_PRESETS = ("ideal", "realistic")


@dataclass(frozen=True)
class CameraEffects:
    """One camera's departures from the ideal pinhole renderer (all zero/one: ideal).

    Attributes:
        read_noise: read-noise standard deviation, 8-bit levels.
        shot_gain: shot-noise variance per level (variance = shot_gain * level), levels.
        defocus_px: Gaussian blur standard deviation, pixels.
        exposure: overall gain (1 = as rendered).
        white_balance: (r, g, b) channel gains on top of the exposure.
        jpeg_quality: JPEG quality 1..100, or None for no compression.
        distortion: the lens's Brown-Conrady distortion.
        vignetting: relative darkening at the image corners, 0..0.9.
        shadow: depth of the soft shadow, 0..0.9 (0: none).
        shadow_angle_deg: direction the shadow deepens toward, degrees (u right, v down).
        shadow_width: width of the shadow's soft edge as a fraction of the image diagonal.
    """

    read_noise: float = 0.0
    shot_gain: float = 0.0
    defocus_px: float = 0.0
    exposure: float = 1.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    jpeg_quality: int | None = None
    distortion: LensDistortion = field(default_factory=LensDistortion)
    vignetting: float = 0.0
    shadow: float = 0.0
    shadow_angle_deg: float = 0.0
    shadow_width: float = 0.5

    def __post_init__(self) -> None:
        ranges = {
            "read_noise": (0.0, 50.0),
            "shot_gain": (0.0, 5.0),
            "defocus_px": (0.0, 10.0),
            "exposure": (0.05, 5.0),
            "vignetting": (0.0, 0.9),
            "shadow": (0.0, 0.9),
            "shadow_angle_deg": (-360.0, 360.0),
            "shadow_width": (0.01, 2.0),
        }
        for name, (lo, hi) in ranges.items():
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise InvalidConfig(f"camera effect {name} must be in {lo}..{hi}, got {v!r}")
        wb = self.white_balance
        if len(wb) != 3 or not all(math.isfinite(g) and 0.2 <= g <= 5.0 for g in wb):
            raise InvalidConfig(f"white_balance must be three gains in 0.2..5, got {wb!r}")
        q = self.jpeg_quality
        if q is not None and not (isinstance(q, int) and 1 <= q <= 100):
            raise InvalidConfig(f"jpeg_quality must be None or an int in 1..100, got {q!r}")
        if not isinstance(self.distortion, LensDistortion):
            raise InvalidConfig("distortion must be a planner.calibration.LensDistortion")

    @property
    def is_ideal(self) -> bool:
        """True when the effects leave a frame unchanged."""
        return self == CameraEffects()

    def to_dict(self) -> dict[str, object]:
        """JSON-ready parameters (for the episode report)."""
        d = self.distortion
        return {
            "read_noise": round(self.read_noise, 3),
            "shot_gain": round(self.shot_gain, 4),
            "defocus_px": round(self.defocus_px, 3),
            "exposure": round(self.exposure, 3),
            "white_balance": [round(g, 3) for g in self.white_balance],
            "jpeg_quality": self.jpeg_quality,
            "distortion": [round(c, 5) for c in (d.k1, d.k2, d.p1, d.p2)],
            "vignetting": round(self.vignetting, 3),
            "shadow": round(self.shadow, 3),
        }


@dataclass(frozen=True)
class EffectRanges:
    """Uniform ranges (lo, hi) an episode's camera is drawn from (``draw_effects``)."""

    read_noise: tuple[float, float] = (2.0, 6.0)
    shot_gain: tuple[float, float] = (0.05, 0.25)
    defocus_px: tuple[float, float] = (0.6, 1.2)
    exposure: tuple[float, float] = (0.75, 1.2)
    white_balance: tuple[float, float] = (0.9, 1.1)
    jpeg_quality: tuple[int, int] = (50, 85)
    k1: tuple[float, float] = (-0.12, 0.05)
    k2: tuple[float, float] = (-0.02, 0.04)
    tangential: tuple[float, float] = (-0.002, 0.002)
    vignetting: tuple[float, float] = (0.1, 0.3)
    shadow: tuple[float, float] = (0.0, 0.2)


REALISTIC = EffectRanges()
"""The ``realistic`` preset: at least the mild effects that broke the old perception
(noise sigma 3-8, defocus 0.6-1.2 px, exposure 0.7-1.2, white balance +-10 %, JPEG 50-80)
plus lens distortion and uneven light."""


def draw_effects(preset: str, rng: np.random.Generator) -> CameraEffects:
    """One camera drawn for the preset (``ideal`` draws nothing).

    Raises:
        InvalidConfig: unknown preset.
    """
    if preset not in CAMERA_PRESETS:
        raise InvalidConfig(f"camera preset must be one of {CAMERA_PRESETS}, got {preset!r}")
    if preset == "ideal":
        return CameraEffects()
    r = REALISTIC

    def u(span: tuple[float, float]) -> float:
        return float(rng.uniform(*span))

    wb = (u(r.white_balance), 1.0, u(r.white_balance))
    return CameraEffects(
        read_noise=u(r.read_noise),
        shot_gain=u(r.shot_gain),
        defocus_px=u(r.defocus_px),
        exposure=u(r.exposure),
        white_balance=wb,
        jpeg_quality=int(rng.integers(r.jpeg_quality[0], r.jpeg_quality[1] + 1)),
        distortion=LensDistortion(u(r.k1), u(r.k2), u(r.tangential), u(r.tangential)),
        vignetting=u(r.vignetting),
        shadow=u(r.shadow),
        shadow_angle_deg=u((0.0, 360.0)),
        shadow_width=u((0.4, 0.8)),
    )


def illumination(shape: tuple[int, int], effects: CameraEffects) -> np.ndarray:
    """float32 (H, W) light field: vignetting times the soft shadow (1 = unchanged)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    du, dv = u - (w - 1) / 2.0, v - (h - 1) / 2.0
    half_diag2 = ((w - 1) / 2.0) ** 2 + ((h - 1) / 2.0) ** 2
    light = 1.0 - effects.vignetting * (du * du + dv * dv) / half_diag2
    if effects.shadow > 0:
        a = math.radians(effects.shadow_angle_deg)
        along = (du * math.cos(a) + dv * math.sin(a)) / math.sqrt(4 * half_diag2)  # -0.5..0.5
        t = np.clip(along / effects.shadow_width + 0.5, 0.0, 1.0)
        light *= 1.0 - effects.shadow * (t * t * (3.0 - 2.0 * t))
    return light.astype(np.float32)


MAP_STEP = 8


@lru_cache(maxsize=8)
def _distortion_maps(
    shape: tuple[int, int], K: tuple[float, ...], distortion: LensDistortion
) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps: for each output (distorted) pixel, where it lies in the ideal frame.

    The exact inverse (``undistort_pixels``) is evaluated every ``MAP_STEP`` pixels and
    interpolated bilinearly in between (the map is smooth: its second derivative over 8
    pixels moves it by less than a hundredth of a pixel for the realistic ranges).
    """
    h, w = shape
    gh, gw = -(-(h - 1) // MAP_STEP) + 1, -(-(w - 1) // MAP_STEP) + 1
    v, u = np.mgrid[0:gh, 0:gw] * MAP_STEP
    seen = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    ideal = undistort_pixels(np.array(K).reshape(3, 3), distortion, seen)
    grid_u = ideal[:, 0].reshape(gh, gw).astype(np.float32)
    grid_v = ideal[:, 1].reshape(gh, gw).astype(np.float32)
    # grid node j sits at pixel j * MAP_STEP: an affine warp of the grid onto the pixels
    scale = np.float32(1.0 / MAP_STEP)
    M = np.array([[scale, 0, 0], [0, scale, 0]], np.float32)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    map_u = cv2.warpAffine(grid_u, M, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    map_v = cv2.warpAffine(grid_v, M, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    return map_u, map_v


def apply_effects(
    image: np.ndarray, effects: CameraEffects, K: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The frame a camera with ``effects`` would give of the ideal frame ``image``.

    Args:
        image: uint8 (H, W, 3) RGB, as rendered (an ideal pinhole camera).
        effects: the camera's effects.
        K: (3, 3) intrinsic matrix of the frame, pixels (the distortion's centre and scale).
        rng: source of this frame's sensor noise.

    Returns:
        uint8 (H, W, 3) RGB; ``image`` itself when the effects are ideal.

    Raises:
        InvalidConfig: image not uint8 (H, W, 3).
    """
    if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3):
        raise InvalidConfig("image must be a uint8 (H, W, 3) RGB array")
    if effects.is_ideal:
        return image
    h, w = image.shape[:2]
    img = image.astype(np.float32)
    if effects.vignetting > 0 or effects.shadow > 0:
        img *= illumination((h, w), effects)[:, :, None]
    if not effects.distortion.is_ideal:
        key = tuple(float(x) for x in np.asarray(K, dtype=float).ravel())
        map_u, map_v = _distortion_maps((h, w), key, effects.distortion)
        img = cv2.remap(img, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if effects.defocus_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), effects.defocus_px)
    gains = np.float32(effects.exposure) * np.array(effects.white_balance, np.float32)
    img *= gains[None, None, :]
    if effects.shot_gain > 0 or effects.read_noise > 0:
        var = effects.shot_gain * np.maximum(img, 0.0) + effects.read_noise**2
        img += np.sqrt(var) * rng.standard_normal(img.shape, dtype=np.float32)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if effects.jpeg_quality is not None:
        ok, buf = cv2.imencode(
            ".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, effects.jpeg_quality]
        )
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 frame
            raise InvalidConfig("JPEG encoding failed")
        out = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1])
    return out
