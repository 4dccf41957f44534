"""The task planner's ``check()`` (planner.tasks.vision) on the twin's own camera frames.

Both renderers: the check must count what perception counts, so a table with candies on it is
never declared clear (a raster frame's floor, walls and box once made the check's background
estimate wrong and it counted 0 of 74)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.tasks.factory import TaskPlannerSettings, make_vision_check
from twin.cell import CellConfig, HerdingCell


@pytest.mark.parametrize("renderer", ["raster", "tiny"])
def test_check_counts_the_candies_on_the_table(renderer):
    with HerdingCell(CellConfig(renderer=renderer)) as cell:
        cell.reset(seed=0, options={"particles": 74, "layout": "blob"})
        obs = cell.observe(render=True)
        vision = make_vision_check(
            TaskPlannerSettings(), H_table_pixel=cell.camera.H_table_pixel, workspace=cell.workspace
        )
        truth = int(np.sum(obs.on_table))
        assert abs(vision.check(obs.image).on_table - truth) <= 0.02 * truth
