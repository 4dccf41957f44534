"""The bit-packed disc closing against two independent references (OpenCV and brute force)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.morphology import close_disc, disc_kernel


def opencv_closing(mask: np.ndarray, radius: float) -> np.ndarray:
    """OpenCV's closing with the disc kernel on a raster padded with background."""
    pad = int(math.ceil(radius)) + 1
    padded = cv2.copyMakeBorder(mask, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, disc_kernel(radius))
    return closed[pad:-pad, pad:-pad]


def brute_closing(mask: np.ndarray, radius: float) -> np.ndarray:
    """Closing by definition: OR then AND over every offset (dx, dy) with dx^2 + dy^2 <= r^2."""
    reach = int(math.floor(radius))
    offsets = [
        (dy, dx)
        for dy in range(-reach, reach + 1)
        for dx in range(-reach, reach + 1)
        if dx * dx + dy * dy <= radius * radius
    ]
    pad = 2 * reach + 1
    grid = np.zeros((mask.shape[0] + 2 * pad, mask.shape[1] + 2 * pad), bool)
    grid[pad:-pad, pad:-pad] = mask > 0
    dilated = np.zeros_like(grid)
    for dy, dx in offsets:
        dilated |= np.roll(grid, (dy, dx), axis=(0, 1))
    closed = np.ones_like(grid)
    for dy, dx in offsets:
        closed &= np.roll(dilated, (dy, dx), axis=(0, 1))
    return np.where(closed[pad:-pad, pad:-pad], 255, 0).astype(np.uint8)


@settings(max_examples=60)
@given(
    seed=st.integers(0, 2**32 - 1),
    radius=st.one_of(st.sampled_from([1.0, 1.5, 2.0, 3.0, 6.0, 6.5, 8.0]), st.floats(1.0, 14.0)),
    height=st.integers(1, 150),
    width=st.integers(1, 150),
    density=st.floats(0.002, 0.5),
)
def test_close_disc_is_opencv_padded_closing(seed, radius, height, width, density):
    rng = np.random.default_rng(seed)
    mask = np.where(rng.random((height, width)) < density, 255, 0).astype(np.uint8)
    mask[:, : int(rng.integers(0, 3))] = 255  # foreground on the border too
    got = close_disc(mask, radius)
    assert got.dtype == np.uint8 and got.shape == mask.shape and got.flags.c_contiguous
    np.testing.assert_array_equal(got, opencv_closing(mask, radius))


@pytest.mark.parametrize("radius", [1.0, 2.5, 4.0, 6.18, 9.0])
def test_close_disc_matches_the_definition(radius):
    rng = np.random.default_rng(int(radius * 100))
    mask = np.where(rng.random((70, 90)) < 0.06, 255, 0).astype(np.uint8)
    np.testing.assert_array_equal(close_disc(mask, radius), brute_closing(mask, radius))


def test_close_disc_of_large_radius_and_blank_mask():
    mask = np.zeros((40, 300), np.uint8)
    np.testing.assert_array_equal(close_disc(mask, 5.0), mask)
    mask[20, 10] = mask[20, 200] = 255
    mask[5:8, 100:160] = 255
    for radius in (30.0, 70.0):  # shifts beyond one 64-bit word
        np.testing.assert_array_equal(close_disc(mask, radius), opencv_closing(mask, radius))


def test_close_disc_does_not_modify_its_input():
    mask = np.zeros((30, 30), np.uint8)
    mask[10:12, 5:25:4] = 255
    before = mask.copy()
    close_disc(mask, 3.0)
    np.testing.assert_array_equal(mask, before)
