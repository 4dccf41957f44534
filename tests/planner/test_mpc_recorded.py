"""MPC on problems recorded from real episodes, the recorder, warm vs cold, starts near walls.

Clearances are measured here with shapely (independent of the refiner's numpy check): the tool
points are recomputed from the states, the walls are LineStrings.

Fixture ``data/mpc_problems.jsonl``: every in-loop ``refine`` call of demo episodes recorded
with ``SHEEPDOG_MPC_RECORD`` on main at 2a5db2a (herd: kinematic seeds 0, 2, 3 and arms seeds
1-4; landmark seed 1; mpc-direct seed 0; 74-140 candies), exact repeats of one call in a row
dropped, plus "-measured" copies of the herd calls whose start heading is the previous
stroke's last heading (as when the loop starts from the tool's measured pose).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from planner.errors import InvalidInput
from planner.mpc import MPCRefiner, MPCSettings
from planner.mpc.clearance import MIN_START_CLEARANCE_M, RAMP_STAGES
from planner.mpc.record import (
    SOLVER_FIELDS,
    ProblemRecorder,
    RecordedProblem,
    current_solver,
    load_problems,
    replay_kwargs,
    sequences,
)
from planner.workspace import default_workspace

FIXTURE = Path(__file__).parent / "data" / "mpc_problems.jsonl"
WALLS = default_workspace().walls
TOL = 1e-4
SETTINGS = MPCSettings(deadline_s=30.0)  # generous: the machine is shared (a safety net only)
LOOPLIKE = MPCSettings(fallback_solver=None, deadline_s=30.0)
SQP_TOL_PR = 1e-6  # sqpmethod's default primal tolerance (the refiner does not change it)
TARGET_OPTIMAL = 0.95
FLOOR_OPTIMAL = 0.72  # measured 0.797 on this fixture (HPIPM mu0 1, dynamics Hessian, tol_du 1e-3)


def tool_clearance(states: np.ndarray, walls: np.ndarray, tool_length: float) -> np.ndarray:
    """Per-state distance of the tooltip, both crossbar ends and the whole crossbar to the
    walls, and of the straight pieces into each state (shapely)."""
    th = states[:, 2]
    normal = np.column_stack([-np.sin(th), np.cos(th)]) * tool_length / 2
    tracks = [states[:, :2], states[:, :2] + normal, states[:, :2] - normal]
    lines = [LineString(w) for w in walls]
    out = np.full(states.shape[0], math.inf)
    for k in range(states.shape[0]):
        geoms = [Point(t[k]) for t in tracks]
        geoms.append(LineString([tracks[1][k], tracks[2][k]]))
        if k > 0:
            geoms += [LineString([t[k - 1], t[k]]) for t in tracks]
        out[k] = min(g.distance(w) for g in geoms for w in lines)
    return out


@pytest.fixture(scope="module")
def recorded() -> list[RecordedProblem]:
    return load_problems(FIXTURE)


@pytest.fixture(scope="module")
def solved(recorded):
    """Every recorded problem solved as the loop runs it: one refiner per sequence, in order."""
    out = []
    for seq in sequences(recorded):
        refiner = MPCRefiner(replace(current_solver(seq[0].settings), deadline_s=30.0))
        for rec in seq:
            out.append((rec, refiner.refine(**replay_kwargs(rec))))
    return out


def test_fixture_is_real_and_small(recorded):
    assert FIXTURE.stat().st_size < 400_000
    assert len(recorded) >= 150
    kinds = {r.sequence.split("_")[0] for r in recorded}
    assert {"kin", "arms"} <= kinds
    assert {r.reference for r in recorded} == {"segment", "path"}


@pytest.mark.slow
def test_recorded_outputs_keep_their_clearance(solved):
    """Never within the clearance of a wall: from the start's own clearance when the start is
    inside it, the full clearance from state RAMP_STAGES on."""
    checked = 0
    for rec, out in solved:
        s = rec.settings
        c = s.clearance_m if rec.clearance_m is None else rec.clearance_m
        assert np.all(np.isfinite(out.states))
        if out.status != "optimal":
            assert out.fallback
            continue
        d = tool_clearance(out.states, rec.walls, s.tool_length_m)
        d0 = d[0]
        assert np.all(d[1:] >= min(c, d0) - TOL)
        assert np.all(d[RAMP_STAGES:] >= c - TOL)
        checked += 1
    assert checked > 0


@pytest.mark.slow
def test_recorded_outputs_keep_the_speed_limits(solved):
    """Every optimal answer moves the tooltip no faster than v_max and turns no faster than
    omega_max, measured from the states alone (chord length / dt, heading change / dt), and
    starts at the tool's start pose. The states meet the dynamics to sqpmethod's primal
    tolerance (its default ``tol_pr`` 1e-6: metres, radians), so a rate measured from them
    may exceed its bound by that over dt."""
    checked = 0
    for rec, out in solved:
        if out.status != "optimal":
            continue
        s = rec.settings
        st = out.states
        speed = np.linalg.norm(np.diff(st[:, :2], axis=0), axis=1) / s.dt_s
        turn = np.abs(np.diff(st[:, 2])) / s.dt_s
        slack = SQP_TOL_PR / s.dt_s
        assert speed.max() <= s.v_max_mps + slack
        assert turn.max() <= s.omega_max_rps + slack
        assert np.allclose(st[0, :2], rec.start[:2], atol=1e-9)
        if not rec.free_heading:
            assert abs(math.remainder(st[0, 2] - rec.start[2], 2 * math.pi)) < 1e-9
        checked += 1
    assert checked > 0


@pytest.mark.slow
def test_recorded_problems_meet_a_floor(solved):
    share = np.mean([out.status == "optimal" for _, out in solved])
    assert share >= FLOOR_OPTIMAL


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="target of issues 15/19 not reached: 0.797 measured; 17 of the 217 starts touch a "
    "wall, so 0.922 is the ceiling of any honest solver here (docs/mpc.md)",
)
def test_recorded_problems_meet_the_target(solved):
    share = np.mean([out.status == "optimal" for _, out in solved])
    assert share >= TARGET_OPTIMAL


def test_warm_and_cold_agree():
    """A receding-horizon step warm-started from the shifted last solution and the same
    problem solved cold reach the same trajectory (1 mm, 10 mrad)."""
    path = np.array([[-0.25, 0.1], [-0.05, 0.05], [0.1, 0.0]])
    warm = MPCRefiner(LOOPLIKE)
    out = warm.refine(path, [-0.25, 0.1, -0.2], WALLS, reference="path")
    assert out.status == "optimal"
    for _ in range(3):
        start, u_prev = out.states[1].copy(), out.controls[0].copy()
        out = warm.refine(path, start, WALLS, reference="path", u_prev=u_prev)
        fresh = MPCRefiner(LOOPLIKE)
        cold = fresh.refine(path, start, WALLS, reference="path", u_prev=u_prev)
        assert out.status == cold.status == "optimal"
        assert fresh.warm_starts == 0
        assert np.max(np.abs(out.states[:, :2] - cold.states[:, :2])) < 1e-3
        assert np.max(np.abs(out.states[:, 2] - cold.states[:, 2])) < 1e-2
    assert warm.warm_starts == 3  # every step after the first started on the shifted one


def test_current_solver_keeps_the_recorded_problem(recorded):
    """A replay takes today's solver configuration and keeps everything that poses the
    problem (and the caller's fallback and deadline) as recorded."""
    old = replace(recorded[0].settings, tol_du=1e-6, max_iter=7, qpsol="qrqp", horizon=30)
    now = current_solver(old)
    today = MPCSettings()
    for name in SOLVER_FIELDS:
        assert getattr(now, name) == getattr(today, name)
    assert now.horizon == 30 and now.clearance_m == old.clearance_m
    assert now.fallback_solver == old.fallback_solver and now.deadline_s == old.deadline_s
    assert replace(now, **{n: getattr(old, n) for n in SOLVER_FIELDS}) == old


def test_start_heading_across_the_path():
    """The measured heading need not point along the path: the tool turns onto it."""
    path = np.array([[-0.2, 0.0], [-0.05, 0.0]])
    out = MPCRefiner(SETTINGS).refine(path, [-0.2, 0.0, math.pi / 2], WALLS, reference="segment")
    assert out.status == "optimal"
    assert np.allclose(out.states[0], [-0.2, 0.0, math.pi / 2])
    assert np.linalg.norm(out.states[-1, :2] - path[-1]) < 0.01


def test_start_inside_the_clearance_ramps_out():
    """Tooltip 4 mm from the lower gate wall's end, heading away from it: the requested 1 cm
    cannot hold at once; the output never comes closer than the start and keeps 1 cm from
    state RAMP_STAGES on."""
    start = np.array([0.196, -0.084, math.pi])
    path = np.array([start[:2], [0.05, -0.05]])
    out = MPCRefiner(SETTINGS).refine(path, start, WALLS, clearance_m=0.01, reference="path")
    d = tool_clearance(out.states, WALLS, 0.10)
    assert d[0] < 0.01
    assert out.status == "optimal"
    assert np.all(d >= d[0] - TOL) and np.all(d[RAMP_STAGES:] >= 0.01 - TOL)


def test_start_touching_a_wall_is_infeasible_at_once():
    start = [0.19, 0.15, math.pi / 2]  # the crossbar crosses the upper gate wall
    assert tool_clearance(np.array([start]), WALLS, 0.10)[0] < MIN_START_CLEARANCE_M
    out = MPCRefiner(SETTINGS).refine([[0.0, 0.15]], start, WALLS)
    assert out.status == "infeasible" and out.fallback and out.iterations == 0


def test_free_heading_turns_a_lifted_tool_off_the_wall():
    """A touch-down pose whose crossbar would reach the wall: with a free heading the
    refinement starts from the nearest heading (5 degree steps) that keeps the clearance;
    the answer stays honest (optimal only when clear, else the marked fallback)."""
    start = [0.151, 0.15, -math.pi / 2]  # heading down: the bar reaches the wall at x = 0.2
    assert tool_clearance(np.array([start]), WALLS, 0.10)[0] < MIN_START_CLEARANCE_M
    path = np.array([[0.151, 0.15], [0.0, 0.15]])
    out = MPCRefiner(SETTINGS).refine(
        path, start, WALLS, clearance_m=0.007, reference="path", free_heading=True
    )
    th = out.states[0, 2]
    assert np.allclose(out.states[0, :2], start[:2])
    assert tool_clearance(out.states[:1], WALLS, 0.10)[0] >= 0.007 - TOL
    # nearest: the bar's x-extent 0.05 |sin th| must stay <= 0.2 - 0.007 - 0.151 = 0.042
    turned = abs(math.remainder(th - start[2], 2 * math.pi))
    limit = math.pi / 2 - math.asin(0.042 / 0.05)
    assert limit - 1e-9 <= turned <= limit + math.radians(5) + 1e-9
    d = tool_clearance(out.states, WALLS, 0.10)
    if out.status == "optimal":
        assert np.all(d >= 0.007 - TOL)
    else:
        assert out.fallback


def test_recorder_round_trip(tmp_path):
    target = tmp_path / "rec" / "mpc.jsonl"
    refiner = MPCRefiner(SETTINGS, recorder=ProblemRecorder(target, label="t"))
    path = np.array([[-0.2, 0.0], [-0.1, 0.02]])
    first = refiner.refine(path, [-0.2, 0.0, 0.1], WALLS, reference="path", u_prev=[0.05, 0.0])
    second = refiner.refine(path, first.states[1], WALLS, reference="path")
    back = load_problems(target)
    assert [p.index for p in back] == [0, 1] and back[0].sequence == back[1].sequence
    assert back[0].status == first.status and back[0].reference == "path"
    assert np.array_equal(back[0].u_prev, [0.05, 0.0])
    again = MPCRefiner(SETTINGS).refine(**replay_kwargs(back[0]))
    assert np.allclose(again.states, first.states, atol=1e-9)
    assert np.allclose(back[1].start, second.states[0])


def test_recorder_off_by_default(monkeypatch):
    monkeypatch.delenv("SHEEPDOG_MPC_RECORD", raising=False)
    assert MPCRefiner(SETTINGS).recorder is None


def test_recorder_from_env(tmp_path, monkeypatch):
    target = tmp_path / "env.jsonl"
    monkeypatch.setenv("SHEEPDOG_MPC_RECORD", str(target))
    MPCRefiner(SETTINGS).refine([[-0.1, 0.0]], [-0.2, 0.0, 0.0], WALLS)
    assert len(load_problems(target)) == 1


@pytest.mark.parametrize("line", ["not json", '{"version": 99}', '{"version": 1}'])
def test_bad_recorded_lines(tmp_path, line):
    f = tmp_path / "bad.jsonl"
    f.write_text(line + "\n")
    with pytest.raises(InvalidInput, match="bad.jsonl:1"):
        load_problems(f)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_rejected(bad):
    r = MPCRefiner(SETTINGS)
    with pytest.raises(InvalidInput):
        r.refine([[0.0, bad]], [0.0, 0.0, 0.0], WALLS)
    with pytest.raises(InvalidInput):
        r.refine([[0.1, 0.0]], [0.0, 0.0, bad], WALLS)
    with pytest.raises(InvalidInput):
        r.refine([[0.1, 0.0]], [0.0, 0.0, 0.0], [[[0.2, 0.0], [0.2, bad]]])
    with pytest.raises(InvalidInput):
        r.refine([[0.1, 0.0]], [0.0, 0.0, 0.0], WALLS, clearance_m=bad)
    with pytest.raises(InvalidInput):
        r.refine([[0.1, 0.0]], [0.0, 0.0, 0.0], WALLS, u_prev=[0.0, bad])


def test_push_from_beside_the_gate_wall_backs_off():
    """Recorded on development seed 2 (main 1dd37a8, infeasible there): a lifted tool
    touching down 1 cm left of the lower gate wall, pushing up to the gate. Its free heading
    is turned away from the gate (the crossbar would cross the wall otherwise); the old guess
    turned on the spot, hit the wall and held still, and sqpmethod stopped after 25
    iterations. The cold guess now drives off first: the answer is optimal, keeps the
    clearance (shapely) and ends near the path's end."""
    x, y = 0.19040040392090715, -0.1547550140263337
    path = np.array([[x, y], [0.15, 0.0], [0.2, 0.0], [0.226, 0.0]])
    settings = replace(LOOPLIKE, clearance_m=0.007)
    out = MPCRefiner(settings).refine(
        path, [x, y, 1.8261573727310816], WALLS, reference="path", free_heading=True
    )
    assert out.status == "optimal"
    d = tool_clearance(out.states, WALLS, 0.10)
    assert np.all(d >= 0.007 - TOL)
    assert np.linalg.norm(out.states[-1, :2] - path[-1]) < 0.02


def test_recorded_starts_in_a_wall_are_infeasible(recorded):
    """The fixture's starts whose tool already touches or crosses a wall (shapely distance
    below MIN_START_CLEARANCE_M; recorded before the loop chose touch-down headings) have no
    safe refinement: each is reported infeasible with the marked fallback, never optimal.
    There are 17 of 217, so no honest solver reaches 95 % on this fixture (ceiling 92.2 %)."""
    touching = []
    for rec in recorded:
        s = rec.settings
        if not rec.free_heading:
            d0 = tool_clearance(rec.start[None, :], rec.walls, s.tool_length_m)[0]
            if d0 < MIN_START_CLEARANCE_M:
                touching.append(rec)
    assert len(touching) == 17
    assert 1 - len(touching) / len(recorded) < TARGET_OPTIMAL
    refiner = MPCRefiner(LOOPLIKE)
    for rec in touching:
        out = refiner.refine(**replay_kwargs(rec))
        assert out.status == "infeasible" and out.fallback and out.iterations == 0
