"""HerdingCell: Gymnasium contract, determinism, delivery, and hostile input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.tasks.actions import Check, Grasp, Herd, Push, Release
from planner.workspace import PARTICLE_RANGE
from twin.cell import CellConfig, HerdingCell
from twin.errors import (
    InvalidConfig,
    InvalidOption,
    InvalidPath,
    NotReset,
    PathOutsideTable,
    ToolStateError,
    TwinError,
    UnknownAction,
    UnknownArm,
)
from twin.physics import PhysicsSettings


def test_reset_gives_a_consistent_observation(make_cell):
    cell = make_cell()
    obs, info = cell.reset(seed=0, options={"particles": 80, "layout": "string"})
    assert info == {"particles": 80, "layout": "string", "seed": 0}
    assert obs.particles.shape == (80, 3) and obs.in_box.shape == obs.on_table.shape == (80,)
    assert obs.on_table.all() and not obs.in_box.any()
    np.testing.assert_allclose(obs.particles[:, 2], cell.workspace.particle_radius_m, atol=5e-4)
    assert obs.sim_time_s == 0.0 and cell.sim_time_s == 0.0
    assert obs.holding == {"left": False, "right": False}
    assert set(obs.tool_poses) == {"left", "right"} and obs.image is None
    assert isinstance(cell.client_id, int)
    assert cell.camera.H_table_pixel.shape == (3, 3)


def test_two_cells_have_their_own_clients(make_cell):
    a, b = make_cell(), make_cell()
    assert a.client_id != b.client_id


def test_same_seed_same_states_step_for_step(make_cell, state_of, push_through_gate):
    cells = [make_cell(), make_cell()]
    obs = [c.reset(seed=11)[0] for c in cells]
    np.testing.assert_array_equal(state_of(cells[0]), state_of(cells[1]))
    path = push_through_gate(obs[0])
    actions = [Grasp("left"), Herd("left", path[:2]), Check(), Push("left", path), Release("left")]
    for action in actions:
        r0 = cells[0].step(action)
        r1 = cells[1].step(action)
        np.testing.assert_array_equal(state_of(cells[0]), state_of(cells[1]))
        assert r0[1:4] == r1[1:4] and r0[4] == r1[4]


def test_push_through_the_gate_delivers_into_the_box(make_cell, push_through_gate):
    cell = make_cell(render_observations=True)
    obs, _ = cell.reset(seed=4, options={"particles": 100, "layout": "blob"})
    obs, _, _, _, _ = cell.step(Grasp("right"))
    assert obs.holding["right"] and obs.image is not None and obs.image.shape == (480, 640, 3)
    obs, reward, terminated, truncated, info = cell.step(Push("right", push_through_gate(obs)))
    ws = cell.workspace
    p = obs.particles
    # independent box check: footprint from the workspace, and below the table top
    inside = (
        (p[:, 0] > ws.box_x[0])
        & (p[:, 0] < ws.box_x[1])
        & (np.abs(p[:, 1]) < ws.box_y[1])
        & (p[:, 2] < 0)
    )
    np.testing.assert_array_equal(obs.in_box, inside)
    assert reward == inside.sum() > 0
    assert not truncated and terminated == (not obs.on_table.any())
    assert info["sim_time_s"] > 0 and obs.sim_time_s == pytest.approx(info["sim_time_s"])
    assert info["in_box"] == inside.sum() and info["tool_lag_m"] < 0.01
    on = obs.on_table
    assert np.all(p[on, 2] > 0) and not np.any(on & obs.in_box)


def _expect_unchanged(state_of, cell, action, exc, match):
    before, t0 = state_of(cell), cell.sim_time_s
    holding = dict(cell.observe().holding)
    with pytest.raises(exc, match=match):
        cell.step(action)
    np.testing.assert_array_equal(state_of(cell), before)
    assert cell.sim_time_s == t0 and cell.observe().holding == holding


def test_bad_actions_raise_and_leave_the_world_unchanged(make_cell, state_of):
    cell = make_cell()
    cell.reset(seed=1)
    good = np.array([[-0.2, 0.0], [0.0, 0.0]])
    _expect_unchanged(state_of, cell, Herd("left", good), ToolStateError, "holds no tool")
    _expect_unchanged(state_of, cell, Release("left"), ToolStateError, "holds no tool")
    cell.step(Grasp("left"))
    _expect_unchanged(state_of, cell, Grasp("left"), ToolStateError, "already holds")
    outside = np.array([[-0.2, 0.0], [-0.2, 0.40]])
    _expect_unchanged(state_of, cell, Herd("left", outside), PathOutsideTable, "leaves the table")
    through_wall = np.array([[0.1, 0.2], [0.25, 0.2]])  # beyond the gate, not in the opening
    _expect_unchanged(
        state_of, cell, Push("left", through_wall), PathOutsideTable, "beyond the gate"
    )
    nan = Herd("left", good)
    object.__setattr__(nan, "path", np.array([[np.nan, 0.0], [0.0, 0.0]]))
    _expect_unchanged(state_of, cell, nan, InvalidPath, "NaN")
    zero = Herd("left", np.array([[0.0, 0.0], [0.0, 0.0]]))
    _expect_unchanged(state_of, cell, zero, InvalidPath, "zero length")
    zigzag = Push("left", np.tile([[-0.3, 0.0], [0.1, 0.0]], (20, 1)))  # 15.6 m of travel
    _expect_unchanged(state_of, cell, zigzag, InvalidPath, "length")
    bad_arm = Herd("left", good)
    object.__setattr__(bad_arm, "arm", "middle")
    _expect_unchanged(state_of, cell, bad_arm, UnknownArm, "middle")
    _expect_unchanged(state_of, cell, "push it", UnknownAction, "str")
    _expect_unchanged(state_of, cell, None, UnknownAction, "NoneType")


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"particles": PARTICLE_RANGE[0] - 1}, f"{PARTICLE_RANGE[0]}..{PARTICLE_RANGE[1]}"),
        ({"particles": PARTICLE_RANGE[1] + 1}, f"{PARTICLE_RANGE[0]}..{PARTICLE_RANGE[1]}"),
        ({"particles": "many"}, f"{PARTICLE_RANGE[0]}..{PARTICLE_RANGE[1]}"),
        ({"particles": 100.0}, f"{PARTICLE_RANGE[0]}..{PARTICLE_RANGE[1]}"),
        ({"layout": "spiral"}, "layout"),
        ({"colour": "red"}, "unknown reset options"),
    ],
)
def test_bad_reset_options_are_rejected(make_cell, options, match):
    cell = make_cell()
    with pytest.raises(InvalidOption, match=match):
        cell.reset(seed=0, options=options)
    with pytest.raises(InvalidOption, match="seed"):
        cell.reset(seed=-1)


def test_step_before_reset_and_after_close():
    cell = HerdingCell(CellConfig(particles=74))
    with pytest.raises(NotReset):
        cell.step(Check())
    with pytest.raises(NotReset):
        cell.render()
    with cell:
        cell.reset(seed=0)
    with pytest.raises(NotReset, match="closed"):
        cell.reset(seed=0)
    cell.close()  # idempotent


@pytest.mark.parametrize(
    "fields",
    [{"mode": "teleport"}, {"particles": 10}, {"layout": "ring"}, {"reset_settle_s": -1.0}],
)
def test_bad_config_is_rejected(fields):
    with pytest.raises(InvalidConfig):
        CellConfig(**fields)


def test_non_default_geometry_is_rejected():
    from planner.workspace import Workspace

    with pytest.raises(InvalidConfig, match="gate_opening_m"):
        CellConfig(workspace=Workspace(gate_opening_m=0.2))


@pytest.mark.parametrize(
    "fields",
    [
        {"time_step_s": 0.0},
        {"time_step_s": float("nan")},
        {"solver_iterations": 0},
        {"particle_shape": "cube"},
        {"particle_restitution": 1.5},
        {"particle_friction": -0.1},
        {"tool_speed_mps": 5.0},
    ],
)
def test_bad_physics_settings_are_rejected(fields):
    with pytest.raises(InvalidConfig):
        PhysicsSettings(**fields)


def test_errors_are_value_errors():
    assert issubclass(TwinError, ValueError)


@pytest.mark.slow
def test_disc_particles_run_too(make_cell, push_through_gate):
    cell = make_cell(physics=PhysicsSettings(particle_shape="cylinder"))
    obs, _ = cell.reset(seed=2)
    assert np.all(np.abs(obs.particles[:, 2] - 0.003) < 1e-3)
    cell.step(Grasp("left"))
    obs, reward, *_ = cell.step(Push("left", push_through_gate(obs)))
    assert reward >= 0 and obs.particles.shape == (74, 3)


@settings(max_examples=80)
@given(st.lists(st.tuples(st.floats(-0.5, 0.4), st.floats(-0.4, 0.4)), min_size=2, max_size=6))
def test_path_check_agrees_with_independent_geometry(points):
    from shapely.geometry import LineString, box

    from planner.workspace import default_workspace
    from twin.motion import MotionSettings, validate_path

    ws, ms = default_workspace(), MotionSettings()
    allowed = box(ws.table_x[0], ws.table_y[0], ws.gate_x, ws.table_y[1]).union(
        box(ws.gate_x, -ws.gate_opening_m / 2, ws.gate_x + ms.gate_entry_m, ws.gate_opening_m / 2)
    )
    pts = np.array(points)
    line = LineString(pts)
    if line.length < 1e-5:
        return
    inside = allowed.buffer(1e-7).covers(line)
    clearly_out = not allowed.buffer(-1e-3).union(allowed).buffer(2e-3).covers(line)
    try:
        path, headings = validate_path(pts, None, ws, ms)
    except PathOutsideTable:
        assert not inside
        return
    assert not clearly_out
    assert path.shape == pts.shape and headings.shape == (len(pts),)
