"""Fourier contours: a closed curve as the truncated complex series of the paper (Sec. III-A).

A closed contour is the complex function z(tau) = x(tau) + i y(tau), tau in [0, 2 pi), written
as ``z(tau) = sum_{n=-N}^{N} c_n exp(i n tau)``.

Why n = -N..N and not the paper's n = 0..N: with only non-negative harmonics every term turns
counter-clockwise, so the series can only draw curves whose winding is a sum of CCW circles
(a circle, or epicycles of it); an ellipse already needs c_{-1} (z = c_1 e^{i tau} +
c_{-1} e^{-i tau}), and a square needs c_{-3}. The two-sided series is the standard complex
Fourier descriptor and represents any closed curve; it has 2N + 1 coefficients.

Conventions:
  * The contour is made counter-clockwise (positive shoelace area in its own coordinates)
    before fitting, so ``c_1`` dominates and the analytic area is positive.
  * tau is proportional to arc length: the contour is resampled at equal arc-length steps
    before the FFT, so a vertex-dense stretch of contour does not get more weight.
  * Fixed start point: the parameter origin is shifted so that ``c_1`` is real and positive.
    For a near-circular shape that puts tau = 0 on the +x ray from the centre. Unlike "the
    first pixel of findContours" or "the point of largest x", this choice moves continuously
    with the contour, so the coefficients of a slowly deforming group do not jump between
    frames. (A start shift t0 multiplies c_n by exp(i n t0); we choose t0 = -arg c_1.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from planner.errors import DegenerateContour, InvalidInput
from planner.geometry import as_points

MAX_HARMONICS = 64
"""Largest accepted number of harmonics N (the fit resamples at >= 8 N points)."""

MAX_SAMPLES = 100_000
"""Largest number of points ``FourierContour.sample`` will produce."""


def check_harmonics(harmonics: object) -> int:
    """Validate a number of harmonics N and return it as ``int``.

    Raises:
        InvalidInput: not an integer in 1..MAX_HARMONICS.
    """
    if isinstance(harmonics, bool) or not isinstance(harmonics, int | np.integer):
        raise InvalidInput(f"harmonics must be an integer 1..{MAX_HARMONICS}, got {harmonics!r}")
    if not 1 <= int(harmonics) <= MAX_HARMONICS:
        raise InvalidInput(f"harmonics must be 1..{MAX_HARMONICS}, got {int(harmonics)}")
    return int(harmonics)


def check_samples(samples: object, name: str = "samples") -> int:
    """Validate a number of contour samples (3..MAX_SAMPLES) and return it as ``int``.

    Raises:
        InvalidInput: not an integer in 3..MAX_SAMPLES.
    """
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer):
        raise InvalidInput(f"{name} must be an integer 3..{MAX_SAMPLES}, got {samples!r}")
    if not 3 <= int(samples) <= MAX_SAMPLES:
        raise InvalidInput(f"{name} must be 3..{MAX_SAMPLES}, got {int(samples)}")
    return int(samples)


@dataclass(frozen=True, eq=False)
class FourierContour:
    """A closed curve as complex Fourier coefficients for n = -N..N.

    Attributes:
        coefficients: complex (2N + 1,) array, ``coefficients[k]`` is c_{k - N}; same units
            and frame as the contour it was fitted to (metres in the table frame, or pixels).
        harmonics: N.
    """

    coefficients: np.ndarray
    harmonics: int

    def __post_init__(self) -> None:
        n = check_harmonics(self.harmonics)
        try:
            c = np.array(self.coefficients, dtype=complex)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"coefficients must be complex numbers: {exc}") from None
        if c.shape != (2 * n + 1,):
            raise InvalidInput(
                f"coefficients must have shape ({2 * n + 1},) for harmonics={n}, got {c.shape}"
            )
        if not np.all(np.isfinite(c)):
            raise InvalidInput("coefficients hold NaN or inf")
        c.setflags(write=False)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "harmonics", n)

    @classmethod
    def _trusted(cls, coefficients: np.ndarray, harmonics: int) -> FourierContour:
        """A contour from a fresh complex (2N + 1,) array and a checked N, which it takes
        over (made read-only) without ``__post_init__``'s copy and shape checks.

        Raises:
            InvalidInput: NaN or inf among the coefficients (as ``__post_init__``).
        """
        if not np.isfinite(coefficients).all():
            raise InvalidInput("coefficients hold NaN or inf")
        fc = object.__new__(cls)
        coefficients.setflags(write=False)
        object.__setattr__(fc, "coefficients", coefficients)
        object.__setattr__(fc, "harmonics", harmonics)
        return fc

    @property
    def orders(self) -> np.ndarray:
        """The harmonic orders n = -N..N (int (2N + 1,)), aligned with ``coefficients``."""
        return np.arange(-self.harmonics, self.harmonics + 1)

    def coefficient(self, n: int) -> complex:
        """c_n for -N <= n <= N, and 0 outside (the series is truncated)."""
        if abs(n) > self.harmonics:
            return 0j
        return complex(self.coefficients[n + self.harmonics])

    def sample(self, n: int = 64) -> np.ndarray:
        """Points of the curve at tau = 2 pi j / n, j = 0..n-1: (n, 2), CCW, start point first.

        Raises:
            InvalidInput: n is not an integer in 3..MAX_SAMPLES.
        """
        z = self._sample_complex(check_samples(n, "n"))
        return np.column_stack([z.real, z.imag])

    def _sample_complex(self, n: int) -> np.ndarray:
        """``sample`` as complex x + i y (n,) for a checked n."""
        if n > 2 * self.harmonics:  # exact: z_j = n * ifft(c placed at n mod n)
            spectrum = np.zeros(n, dtype=complex)
            spectrum[self.orders % n] = self.coefficients
            return np.fft.ifft(spectrum) * n
        tau = np.arange(n) * (2.0 * math.pi / n)
        return np.exp(1j * np.outer(tau, self.orders)) @ self.coefficients

    def sample_uniform(self, n: int = 64) -> np.ndarray:
        """n points (n, 2) equally spaced along the curve's own arc length, from tau = 0, CCW.

        ``sample`` is uniform in tau, i.e. in the arc length of the contour that was fitted;
        a jagged outline spends much of tau in small notches, which the smooth truncated
        curve squeezes together. This one is uniform along the smooth curve itself.

        Raises:
            InvalidInput: n is not an integer in 3..MAX_SAMPLES.
        """
        n = check_samples(n, "n")
        dense = self._sample_complex(max(256, 4 * n, 32 * self.harmonics))
        return np.column_stack(_resample_parts(dense, n))

    @cached_property
    def area(self) -> float:
        """Enclosed area from the coefficients: pi * sum_n n |c_n|^2 (units^2, > 0 for CCW)."""
        return float(math.pi * np.sum(self.orders * np.abs(self.coefficients) ** 2))

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid (2,) from the coefficients.

        By Green's theorem, integral of z over the area = (1 / 2i) * closed integral of |z|^2 dz
        = pi * sum_{p, m} m c_p c_m conj(c_{p+m}); divided by the area.

        Raises:
            DegenerateContour: the curve encloses no area.
        """
        area = self.area
        c = self.coefficients
        scale = math.pi * float(np.sum(np.abs(self.orders) * np.abs(c) ** 2))
        if not area > 1e-12 * scale:
            raise DegenerateContour(f"Fourier contour encloses no area (area {area:g})")
        # lag[k] = sum_q c[q + k - (L - 1)] conj(c[q]); R(m) = sum_p c_p conj(c_{p+m}) = lag at -m
        lag = np.correlate(c, c, mode="full")
        m = self.orders
        total = complex(np.sum(m * c * lag[(c.size - 1) - m]))
        z = math.pi * total / area
        return np.array([z.real, z.imag])

    def to_pairs(self) -> list[list[float]]:
        """Coefficients as ``[[re, im], ...]`` for n = -N..N (the spec's JSON form)."""
        return [[float(v.real), float(v.imag)] for v in self.coefficients]


def resample_closed(points: np.ndarray, count: int) -> np.ndarray:
    """Resample a closed polygon (m, 2) at ``count`` points equally spaced in arc length.

    The first output point is the first input point. Input is trusted (finite, distinct).
    """
    closed = np.concatenate([points, points[:1]])
    step = np.diff(closed, axis=0)
    s = np.zeros(closed.shape[0])
    np.cumsum(np.hypot(step[:, 0], step[:, 1]), out=s[1:])
    t = np.arange(count) * (s[-1] / count)
    return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])


def _resample_complex(z: np.ndarray, count: int) -> np.ndarray:
    """``resample_closed`` on a closed curve given as complex x + i y (m,), returning
    complex: the same steps, lengths and interpolation, bit for bit (the coordinates are
    interpolated apart: np.interp's complex branch rounds its slopes differently)."""
    x, y = _resample_parts(z, count)
    return x + 1j * y


def _resample_parts(z: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``_resample_complex`` as its x and y coordinates (count,) each."""
    closed = np.append(z, z[:1])
    step = closed[1:] - closed[:-1]
    s = np.zeros(closed.size)
    np.cumsum(np.hypot(step.real, step.imag), out=s[1:])
    t = np.arange(count) * (s[-1] / count)
    return np.interp(t, s, closed.real), np.interp(t, s, closed.imag)


def shoelace_area(pts: np.ndarray) -> float:
    """Signed area of a closed polygon (m, 2), > 0 when CCW (slices, no np.roll copies)."""
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(y[:-1], x[1:]) + x[-1] * y[0] - y[-1] * x[0])


def clean_contour(pts: np.ndarray) -> np.ndarray:
    """A finite float (m >= 3, 2) contour without repeated consecutive points, CCW."""
    scale = float(max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1])))  # per column: faster, same value
    if scale == 0.0:
        raise DegenerateContour("contour points are all identical")
    step = np.diff(pts, axis=0, prepend=pts[-1:])
    moved = np.maximum(np.abs(step[:, 0]), np.abs(step[:, 1])) > 1e-12 * scale
    if not moved.all():
        pts = pts[moved]
    if pts.shape[0] < 3:
        raise DegenerateContour(f"contour needs at least 3 distinct points, got {pts.shape[0]}")
    area = shoelace_area(pts)
    if abs(area) <= 1e-9 * scale * scale:
        raise DegenerateContour("contour encloses no area (collinear points)")
    return pts if area > 0 else pts[::-1].copy()


def fit_fourier(contour: object, harmonics: int = 5) -> FourierContour:
    """Fit the complex Fourier series with n = -N..N to a closed contour.

    Args:
        contour: (m, 2) points in order (either orientation), first point not repeated; any
            units and frame (the result keeps them).
        harmonics: N, 1..64 (default 5, the paper's macro-scale choice).

    Returns:
        The FourierContour (CCW, arc-length parameter, start point fixed by arg c_1 = 0).

    Raises:
        InvalidInput: bad shape, NaN/inf, fewer than 3 points, harmonics out of range.
        DegenerateContour: fewer than 3 distinct points or zero enclosed area.
    """
    n = check_harmonics(harmonics)
    return fit_points(clean_contour(as_points(contour, "contour", min_points=3)), n)


def fit_points(pts: np.ndarray, harmonics: int) -> FourierContour:
    """``fit_fourier`` for trusted input: ``pts`` a finite float (m, 2) array already through
    ``clean_contour`` (or a polygon it would leave unchanged), ``harmonics`` checked."""
    n = harmonics
    count = max(256, 1 << math.ceil(math.log2(8 * n + 1)))
    res = _resample_complex(pts[:, 0] + 1j * pts[:, 1], count)
    spectrum = np.fft.fft(res) / count
    orders = np.arange(-n, n + 1)
    c = spectrum[orders % count]
    c1 = c[n + 1]
    if abs(c1) > 1e-12 * float(np.max(np.abs(c))):
        c = c * np.exp(-1j * orders * np.angle(c1))
    return FourierContour._trusted(c, n)
