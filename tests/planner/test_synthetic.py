"""planner.synthetic.hex_pile against the geometry of a hexagonal packing."""

import math

import numpy as np
import pytest

from planner.synthetic import hex_pile


@pytest.mark.parametrize("n", [1, 7, 140])
def test_hex_pile_is_a_compact_pile_of_touching_discs(n):
    radius = 0.0065
    pts = hex_pile(n, radius)
    assert pts.shape == (n, 2)
    if n > 1:
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(n)
        assert d.min() == pytest.approx(2 * radius)  # touching, never overlapping
    # compact: the pile's radius is that of a hexagonal packing (density pi / (2 sqrt 3))
    area = n * math.pi * radius**2 / (math.pi / (2 * math.sqrt(3)))
    assert np.linalg.norm(pts, axis=1).max() <= math.sqrt(area / math.pi) + 2 * radius
