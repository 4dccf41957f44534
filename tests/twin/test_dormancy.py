"""Dormant particles (``twin.dormancy``): frozen when resting far from motion, woken in time.

The expected masses and inertias come from the particle URDF and the closed form of a solid
sphere (2/5 m r^2); the comparisons run the same scene with dormancy off.
"""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidInput
from planner.tasks.actions import Grasp, Push
from twin.assets import urdf_path
from twin.cell import CellConfig, HerdingCell
from twin.dormancy import TOOL_NEAR_TABLE_M, Dormancy
from twin.episode import EpisodeConfig
from twin.errors import InvalidConfig
from twin.physics import PhysicsSettings
from twin.rollout import EpisodeRunner

ON = PhysicsSettings()
OFF = PhysicsSettings(dormancy=False)
PAIRS_KEPT = PhysicsSettings(dormant_pairs_filtered=False)


def _urdf_mass() -> float:
    text = urdf_path("particle", "particle").read_text()
    return float(re.search(r'<mass value="([0-9.eE+-]+)"', text).group(1))


def _masses(cell) -> np.ndarray:
    c = cell.client
    return np.array([c.getDynamicsInfo(int(b), -1)[0] for b in cell._world.particles])


def test_a_resting_pile_is_frozen_where_it_lies(make_cell, state_of):
    on = make_cell(physics=ON)
    off = make_cell(physics=OFF)
    on.reset(seed=3, options={"particles": 120, "layout": "blob"})
    off.reset(seed=3, options={"particles": 120, "layout": "blob"})
    np.testing.assert_array_equal(state_of(on), state_of(off))
    assert on._dormancy.frozen.all() and (_masses(on) == 0).all()
    before = state_of(on)
    on._step_physics(60)
    np.testing.assert_array_equal(state_of(on), before)  # static: not even solver jitter


def test_woken_particles_get_their_mass_and_inertia_back(make_cell, push_through_gate):
    cell = make_cell(physics=ON)
    obs, _ = cell.reset(seed=4, options={"particles": 100, "layout": "blob"})
    cell.step(Grasp("right"))
    d = cell._dormancy
    seen_awake = np.zeros(len(d.frozen), dtype=bool)
    inner = d.update

    def update() -> None:
        inner()
        seen_awake[~d.frozen] = True

    d.update = update
    obs, *_ = cell.step(Push("right", push_through_gate(obs)))
    assert seen_awake.sum() > 20  # the push woke the particles it moved
    m, r = _urdf_mass(), cell.workspace.particle_radius_m
    c = cell.client
    for i in np.flatnonzero(~d.frozen):
        info = c.getDynamicsInfo(int(cell._world.particles[i]), -1)
        assert info[0] == pytest.approx(m)
        np.testing.assert_allclose(info[2], [0.4 * m * r * r] * 3, rtol=1e-6)
    assert (_masses(cell)[d.frozen] == 0).all()


def _push_a_row(cell, jitter_m: float = 0.0) -> np.ndarray:
    """Lay 12 touching candies in a row along y = 0 (the rest out of the way), let them rest,
    push the row along x with the tool; returns the row's x after the push."""
    cell.reset(seed=0, options={"particles": 74, "layout": "blob"})
    c, ids = cell.client, cell._world.particles
    r = cell.workspace.particle_radius_m
    d = cell._dormancy
    if d is not None:
        for i in range(len(ids)):
            d._wake(i)
    for k, body in enumerate(ids):
        if k < 12:
            xy = (-0.20 + k * 2.02 * r, jitter_m if k == 3 else 0.0)
        else:
            xy = (-0.30 + 0.02 * (k % 20), 0.2 + 0.02 * (k // 20))
        c.resetBasePositionAndOrientation(int(body), [*xy, r], [0, 0, 0, 1])
    cell._step_physics(90)
    if d is not None:
        d._pos[:] = [c.getBasePositionAndOrientation(int(b))[0] for b in ids]
        d.update()
        assert d.frozen[:12].all()
    cell.step(Grasp("left"))
    obs, *_ = cell.step(Push("left", np.array([[-0.25, 0.0], [-0.02, 0.0]])))
    return obs.particles[:12, 0].copy()


@pytest.mark.parametrize("physics", [ON, PAIRS_KEPT], ids=["pairs filtered", "pairs kept"])
def test_a_push_moves_a_frozen_row_as_without_dormancy(make_cell, physics):
    """Every frozen candy of the row is woken before the push reaches it: the row's front
    ends where it ends with dormancy off. The row buckles chaotically (moving one candy by
    10 um moves the front by 7 mm), so the reference is the spread of three runs with dormancy
    off, the candy moved by 0, 10 um and 100 um."""
    r = 0.0065
    off = [_push_a_row(make_cell(physics=OFF), j) for j in (0.0, 1e-5, 1e-4)]
    on = _push_a_row(make_cell(physics=physics))
    fronts = [x.max() for x in off]
    assert min(fronts) > -0.20 + 11 * 2.02 * r + 0.05  # the row was pushed (a sanity check)
    assert min(fronts) - r / 2 <= on.max() <= max(fronts) + r / 2
    assert (on > -0.02 - 2 * r).all()  # no candy was left behind


def test_delivered_particles_stay_frozen(make_cell, push_through_gate):
    """Candies resting in the box stay put while more candies drop in on top of them."""
    cell = make_cell(physics=ON)
    obs, _ = cell.reset(seed=4, options={"particles": 100, "layout": "blob"})
    cell.step(Grasp("right"))
    obs, *_ = cell.step(Push("right", push_through_gate(obs)))
    cell._step_physics(360)  # 2 s: every delivered candy is at rest
    obs = cell.observe()
    d = cell._dormancy
    delivered = obs.in_box.copy()
    assert delivered.sum() > 5 and d.frozen[delivered].all()
    obs, *_ = cell.step(Push("right", push_through_gate(obs)))
    assert obs.in_box.sum() > delivered.sum()  # more candies fell in on top
    np.testing.assert_array_equal(obs.particles[delivered], cell.observe().particles[delivered])
    assert d.frozen[delivered].all()


@pytest.mark.parametrize(
    "fields",
    [
        {"dormancy_check_steps": 0},
        {"dormancy_check_steps": 2.5},
        {"dormant_clearance_m": 0.0},
        {"dormant_speed_mps": -1.0},
        {"dormant_wake_force_n": float("nan")},
    ],
)
def test_bad_dormancy_settings_are_rejected(fields):
    with pytest.raises(InvalidConfig):
        PhysicsSettings(**fields)


def test_episode_params_set_the_physics():
    runner = EpisodeRunner(EpisodeConfig(seed=0, params={"physics.dormancy": False}))
    assert runner.cell_config.physics.dormancy is False
    with pytest.raises(InvalidInput, match="unknown physics settings"):
        EpisodeRunner(EpisodeConfig(seed=0, params={"physics.nope": 1}))


def test_settling_ends_when_nothing_travels(make_cell, push_through_gate):
    """After a push (settling on displacement), no candy travels faster than the settle speed
    over the next check interval either, and the settle stayed under its cap."""
    cell = make_cell(physics=ON)
    obs, _ = cell.reset(seed=4, options={"particles": 100, "layout": "blob"})
    cell.step(Grasp("right"))
    waits = []
    inner = cell._settle

    def settle() -> None:
        t0 = cell.sim_time_s
        inner()
        waits.append(cell.sim_time_s - t0)

    cell._settle = settle
    obs, *_ = cell.step(Push("right", push_through_gate(obs)))
    ph = cell.config.physics
    assert 0 < waits[0] <= ph.settle_max_s + 1e-9
    before = cell.observe().particles
    every = round(ph.settle_check_s / ph.time_step_s)
    cell._step_physics(every)
    moved = np.linalg.norm(cell.observe().particles - before, axis=1)
    assert moved.max() / (every * ph.time_step_s) < 2 * ph.settle_speed_mps


def _particle_contacts(cell) -> int:
    ids = {int(b) for b in cell._world.particles}
    return sum(1 for cp in cell.client.getContactPoints() if cp[1] in ids or cp[2] in ids)


def test_frozen_particles_leave_the_static_pairs(make_cell, state_of):
    """A frozen pile has no contacts left (Bullet kept testing and reporting those of two
    static bodies: one per candy on the table and more between candies) and lies still."""
    kept = make_cell(physics=PAIRS_KEPT)
    kept.reset(seed=3, options={"particles": 120, "layout": "blob"})
    assert kept._dormancy.frozen.all() and _particle_contacts(kept) >= 120
    cell = make_cell(physics=ON)
    cell.reset(seed=3, options={"particles": 120, "layout": "blob"})
    np.testing.assert_array_equal(state_of(cell), state_of(kept))
    assert cell._dormancy.frozen.all() and _particle_contacts(cell) == 0
    before = state_of(cell)
    cell._step_physics(60)
    np.testing.assert_array_equal(state_of(cell), before)


def test_a_woken_particle_rests_on_the_table_again(make_cell):
    """Woken, a frozen candy gets its pairs back: it stays on the table (centre one radius
    above it, within the solver's 0.5 mm) instead of falling through, and touches it."""
    cell = make_cell(physics=ON)
    cell.reset(seed=3, options={"particles": 120, "layout": "blob"})
    d = cell._dormancy
    for i in range(len(d.frozen)):
        d._wake(i)
    d._every = 10**6  # no dormancy update: every candy stays awake
    cell._step_physics(90)
    z = cell.observe().particles[:, 2]
    r = cell.workspace.particle_radius_m
    assert not d.frozen.any()
    np.testing.assert_allclose(z[z < 2 * r], r, atol=5e-4)  # the bottom layer
    assert z.min() > r - 5e-4
    assert _particle_contacts(cell) >= 120


def test_same_seed_same_run_with_dormancy(make_cell, state_of, push_through_gate):
    """Two cells, one seed, the same push: every state equal (freezing and waking included)."""
    states = []
    for _ in range(2):
        cell = make_cell(physics=ON)
        obs, _ = cell.reset(seed=4, options={"particles": 100, "layout": "blob"})
        cell.step(Grasp("right"))
        cell.step(Push("right", push_through_gate(obs)))
        states.append((state_of(cell), cell._dormancy.frozen.copy()))
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])


@pytest.fixture(scope="module")
def dormancy() -> Dormancy:
    """The dormancy of a built 74-candy cell (its grid, kernel and settings)."""
    with HerdingCell(CellConfig(particles=74)) as cell:
        cell.reset(seed=0)
        yield cell._dormancy


def _near_on_the_whole_grid(d: Dormancy, xy, moving, boxes) -> np.ndarray:
    """The rule of the module docstring computed plainly: mark the cells of the moving
    particles and of the low boxes on the whole grid, dilate it by the kernel, read each
    particle's cell (off the grid: near)."""
    cell, lo, shape = d._cell, d._lo, d._shape
    grid = np.zeros(shape, dtype=np.uint8)
    ij = np.floor((xy - lo) / cell).astype(int)
    on = (ij >= 0).all(axis=1) & (ij < np.array(shape)).all(axis=1)
    grid[ij[moving & on, 0], ij[moving & on, 1]] = 1
    for (x0, y0, z0), (x1, y1, _) in boxes:
        if z0 > TOOL_NEAR_TABLE_M:
            continue
        a = np.floor((np.array([x0, y0]) - lo) / cell).astype(int)
        b = np.floor((np.array([x1, y1]) - lo) / cell).astype(int)
        if (b >= 0).all() and (a < np.array(shape)).all():
            a, b = np.clip(a, 0, np.array(shape) - 1), np.clip(b, 0, np.array(shape) - 1)
            grid[a[0] : b[0] + 1, a[1] : b[1] + 1] = 1
    near = cv2.dilate(grid, d._kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    out = np.ones(len(xy), dtype=bool)
    out[on] = near[ij[on, 0], ij[on, 1]]
    return out


_offset = st.floats(-0.07, 0.07, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(
    centre=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.4, 0.4)),
    points=st.lists(st.tuples(_offset, _offset, st.booleans()), min_size=1, max_size=60),
    boxes=st.lists(
        st.tuples(
            _offset,
            _offset,
            st.one_of(
                st.sampled_from([TOOL_NEAR_TABLE_M, TOOL_NEAR_TABLE_M + 1e-3]), st.floats(0, 0.1)
            ),
            st.floats(0, 0.05),
            st.floats(0, 0.05),
        ),
        max_size=3,
    ),
)
def test_the_near_test_on_the_marked_region_equals_the_whole_grid(dormancy, centre, points, boxes):
    """``Dormancy._mark_near`` (grid built and dilated only around the marks, boxes gridded
    in floats) flags exactly the particles the plain whole-grid rule flags, for particles and
    boxes around any point on and off the grid (near its edges too), high and low."""
    d = dormancy
    xy = np.array([(centre[0] + x, centre[1] + y) for x, y, _ in points])
    moving = np.array([m for *_, m in points])
    cx, cy = centre
    aabbs = [((cx + x, cy + y, z), (cx + x + w, cy + y + h, z + 0.05)) for x, y, z, w, h in boxes]
    cells, inside = d._cells(xy)
    out = ~inside
    d._mark_near(cells, inside, moving, d._box_cells(aabbs), out)
    np.testing.assert_array_equal(out, _near_on_the_whole_grid(d, xy, moving, aabbs))


def test_near_means_within_the_clearance_plus_a_cell_diagonal_in_cells(dormancy):
    """Around one moving particle, a particle counts as near exactly when its grid cell lies
    within clearance / cell + sqrt(2) cells of the mover's (the closed form of the module
    docstring), on every side of it."""
    d = dormancy
    r = ON.dormant_clearance_m / d._cell + np.sqrt(2.0)  # the fixture's settings
    i, j = np.mgrid[-10:11, -10:11]
    centre = d._lo + d._cell * (np.array([60, 50]) + 0.5)
    xy = np.vstack([centre, centre + d._cell * np.column_stack([i.ravel(), j.ravel()])])
    moving = np.zeros(len(xy), dtype=bool)
    moving[0] = True
    cells, inside = d._cells(xy)
    out = ~inside
    d._mark_near(cells, inside, moving, [], out)
    np.testing.assert_array_equal(out[1:], (i * i + j * j <= r * r).ravel())
