"""Shared shapes and images for the perception-core tests (numbers from closed forms).

The helpers are handed out as fixtures: under ``--import-mode=importlib`` a test module
cannot import this conftest.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.synthetic import make_scene_image


def eight_point_rectangle(width: float, height: float) -> np.ndarray:
    """Four corners plus four edge midpoints, CCW, centred at the origin (Table I shapes)."""
    a, b = width / 2, height / 2
    return np.array([[-a, -b], [0, -b], [a, -b], [a, 0], [a, b], [0, b], [-a, b], [-a, 0]])


def circle_points(radius: float, n: int = 720, centre=(0.0, 0.0)) -> np.ndarray:
    t = np.arange(n) * (2 * math.pi / n)
    return np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)])


def star_polygon(points: int = 5, outer: float = 1.0, inner: float = 0.45) -> np.ndarray:
    """A regular star with straight edges (alternating outer and inner vertices), CCW."""
    k = np.arange(2 * points)
    r = np.where(k % 2 == 0, outer, inner)
    t = k * math.pi / points
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@pytest.fixture(name="eight_point_rectangle", scope="session")
def _eight_point_rectangle():
    return eight_point_rectangle


@pytest.fixture(name="circle_points", scope="session")
def _circle_points():
    return circle_points


@pytest.fixture(name="star_polygon", scope="session")
def _star_polygon():
    return star_polygon


@pytest.fixture(name="rotation", scope="session")
def _rotation():
    return rotation


@pytest.fixture(scope="session")
def pile_images():
    """Synthetic images keyed by particle count (touching discs included)."""
    layouts = {74: "pile", 95: "pile", 128: "clusters", 140: "pile", 500: "scatter"}
    return {
        n: make_scene_image(n, seed=n, layout=layout, touching_fraction=0.4)
        for n, layout in layouts.items()
    }
