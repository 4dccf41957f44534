"""The exact near test of ``twin.dormancy`` (``PhysicsSettings.dormant_exact_min_particles``).

A resting particle on the grid counts as near exactly when it lies within the clearance
(horizontally) of a moving particle's centre or of a low tool/link bounding box; the expected
values are the plain Euclidean distances (``np.hypot``), not the module's code path.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.cell import CellConfig, HerdingCell
from twin.dormancy import TOOL_NEAR_TABLE_M, Dormancy
from twin.errors import InvalidConfig
from twin.physics import PhysicsSettings

CLEARANCE = PhysicsSettings().dormant_clearance_m


@pytest.fixture(scope="module")
def dormancy() -> Dormancy:
    """The dormancy of a built 74-candy cell (its grid, kernel and clearance; the tests call
    the exact refinement directly)."""
    with HerdingCell(CellConfig(particles=74)) as cell:
        cell.reset(seed=0)
        yield cell._dormancy


def _near(d: Dormancy, xy: np.ndarray, moving: np.ndarray, aabbs: list, exact: bool):
    """The update's near test on given points, flags and boxes: the grid, then (``exact``)
    the distance refinement."""
    pos = np.column_stack([xy, np.zeros(len(xy))])
    cells, inside = d._cells(xy)
    out = ~inside
    low = [(lo, hi) for lo, hi in aabbs if lo[2] <= TOOL_NEAR_TABLE_M]
    d._mark_near(cells, inside, moving, d._box_cells(low), out)
    if exact:
        d._keep_within(pos, inside, moving, low, out)
    return out, inside


def _box_distance(p, lo, hi) -> float:
    """Horizontal distance (m) from point p to the box [lo, hi] (0 inside)."""
    dx = max(lo[0] - p[0], 0.0, p[0] - hi[0])
    dy = max(lo[1] - p[1], 0.0, p[1] - hi[1])
    return float(np.hypot(dx, dy))


_offset = st.floats(-0.08, 0.08, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(
    centre=st.tuples(st.floats(-0.25, 0.1), st.floats(-0.18, 0.18)),
    points=st.lists(st.tuples(_offset, _offset, st.booleans()), min_size=1, max_size=60),
    boxes=st.lists(
        st.tuples(
            _offset,
            _offset,
            st.sampled_from([0.0, 0.02, TOOL_NEAR_TABLE_M + 1e-3, 0.1]),
            st.floats(0, 0.05),
            st.floats(0, 0.05),
        ),
        max_size=3,
    ),
)
def test_a_resting_particle_is_near_iff_within_the_clearance(dormancy, centre, points, boxes):
    """On the table, a resting particle is near exactly when a moving particle's centre or a
    low box lies within the clearance; boxes above ``TOOL_NEAR_TABLE_M`` count for nothing;
    the exact set lies inside the grid test's (which it refines)."""
    d = dormancy
    xy = np.array([(centre[0] + x, centre[1] + y) for x, y, _ in points])
    moving = np.array([m for *_, m in points])
    cx, cy = centre
    aabbs = [((cx + x, cy + y, z), (cx + x + w, cy + y + h, z + 0.05)) for x, y, z, w, h in boxes]
    exact, inside = _near(d, xy, moving, aabbs, exact=True)
    grid, _ = _near(d, xy, moving, aabbs, exact=False)
    assert inside.all()
    assert not (exact & ~grid).any()
    movers = xy[moving]
    for i in np.flatnonzero(~moving):
        dist = [float(np.hypot(*(xy[i] - m))) for m in movers]
        dist += [_box_distance(xy[i], lo, hi) for lo, hi in aabbs if lo[2] <= TOOL_NEAR_TABLE_M]
        expected = bool(dist) and min(dist) <= CLEARANCE
        if dist and abs(min(dist) - CLEARANCE) < 1e-9:
            continue  # on the boundary: rounding decides
        assert exact[i] == expected, (i, min(dist, default=None))


def test_the_grid_slack_is_gone_on_a_ring_around_a_mover(dormancy):
    """Around one moving particle, 32 resting ones 2 mm inside the clearance are all near and
    32 ones 5 mm outside it none (the grid test alone flags some of those: its slack)."""
    d = dormancy
    centre = np.array([-0.1, 0.0])
    a = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    xy = np.vstack(
        [centre, centre + (CLEARANCE - 0.002) * ring, centre + (CLEARANCE + 0.005) * ring]
    )
    moving = np.zeros(len(xy), dtype=bool)
    moving[0] = True
    exact, _ = _near(d, xy, moving, [], exact=True)
    grid, _ = _near(d, xy, moving, [], exact=False)
    assert exact[1:33].all() and not exact[33:].any()
    assert grid[1:33].all() and grid[33:].any()


def test_a_tool_box_wakes_within_the_clearance_of_its_sides(dormancy):
    """A low box's reach is the clearance from its sides (closed form: the distance to a
    rectangle), not from its centre: 2 cm beyond a 10 cm box's end is near, 4 cm beyond it
    is not, 2.3 cm beside its long side is."""
    xy = np.array([[-0.05 + 0.02, 0.0], [-0.05 + 0.04, 0.0], [-0.1, 0.028]])
    box = [((-0.15, -0.005, 0.0), (-0.05, 0.005, 0.04))]
    exact, _ = _near(dormancy, xy, np.zeros(3, dtype=bool), box, exact=True)
    assert exact.tolist() == [True, False, True]


@pytest.mark.parametrize(("minimum", "exact"), [(0, True), (74, True), (75, False), (300, False)])
def test_the_exact_test_runs_from_its_pile_size(minimum, exact):
    """A 74-candy world uses the exact test iff the threshold is at most 74 (the default 300
    keeps the grid alone at 74..140 candies, as before)."""
    physics = PhysicsSettings(dormant_exact_min_particles=minimum)
    with HerdingCell(CellConfig(particles=74, physics=physics)) as cell:
        cell.reset(seed=0)
        assert cell._dormancy._exact is exact


@pytest.mark.parametrize("bad", [-1, 1.5, True, "300", None])
def test_a_bad_threshold_is_rejected(bad):
    with pytest.raises(InvalidConfig, match="dormant_exact_min_particles"):
        PhysicsSettings(dormant_exact_min_particles=bad)
