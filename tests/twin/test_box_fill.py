"""``benchmarks/box_fill.split_undelivered``: hand-placed candies against the workspace's
extents (table x -0.36..0.20, y -0.28..0.28; box x 0.20..0.36, y -0.12..0.12)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from planner.workspace import default_workspace

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "box_fill.py"
_spec = importlib.util.spec_from_file_location("box_fill", _PATH)
box_fill = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(box_fill)


def test_each_candy_is_counted_where_it_lies():
    pos = np.array(
        [
            [0.25, 0.0, -0.03],  # delivered
            [0.0, 0.0, 0.0065],  # on the table
            [0.24, -0.02, 0.008],  # on the heap in the box, above the plane
            [0.24, 0.05, 0.0],  # at the plane exactly: not below it
            [-0.40, 0.0, -0.1],  # off the back
            [0.1, -0.31, -0.09],  # off the right side
            [-0.2, 0.30, -0.09],  # off the left side
            [0.28, 0.15, -0.09],  # beside the box
        ]
    )
    got = box_fill.split_undelivered(pos, default_workspace())
    assert got == {"over_box": 2, "back": 1, "right": 1, "left": 1, "other": 1}
