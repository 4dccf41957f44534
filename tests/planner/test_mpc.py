"""MPC refiner: clearance verified by shapely (independent geometry), tracking, honest status.

The tool points are recomputed here from the states (tip and tip +- L/2 (-sin theta, cos theta))
and the walls are shapely LineStrings; every state and every straight piece between states
must keep the requested clearance (1e-4 m slack) whenever the refiner says ``optimal``.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

from planner.errors import InvalidInput
from planner.mpc import MPCRefiner, MPCSettings, shift_constraint_duals
from planner.mpc.problem import NZ, tightened_radii, wall_margins
from planner.workspace import default_workspace

WS = default_workspace()
WALLS = WS.walls
TOL = 1e-4


@pytest.fixture(scope="module")
def refiner() -> MPCRefiner:
    r = MPCRefiner(MPCSettings(deadline_s=30.0))  # generous: the CI machine is shared
    r.warm_up()
    return r


def shapely_clearance(states: np.ndarray, walls: np.ndarray, tool_length: float) -> float:
    """Independent check: min distance of the tip and crossbar-end tracks (states and the
    straight pieces between them) and of the crossbar at every state to the walls."""
    th = states[:, 2]
    normal = np.column_stack([-np.sin(th), np.cos(th)]) * tool_length / 2
    tracks = [states[:, :2], states[:, :2] + normal, states[:, :2] - normal]
    lines = [LineString(w) for w in walls]
    best = math.inf
    for track in tracks:
        geom = LineString(track) if len(track) > 1 else Point(track[0])
        for wall in lines:
            best = min(best, geom.distance(wall))
        for p in track:  # every sample as well (a redundant but explicit check)
            for wall in lines:
                best = min(best, Point(p).distance(wall))
    for left, right in zip(tracks[1], tracks[2], strict=True):  # the whole crossbar
        bar = LineString([left, right])
        for wall in lines:
            best = min(best, bar.distance(wall))
    return best


def assert_honest(out, clearance: float, tool_length: float = 0.10) -> None:
    assert out.states.shape == (51, 3) and out.controls.shape == (50, 2)
    assert np.all(np.isfinite(out.states))
    measured = shapely_clearance(out.states, WALLS, tool_length)
    assert out.min_clearance == pytest.approx(measured, abs=1e-9)
    if out.status == "optimal":
        assert not out.fallback
        assert measured >= clearance - TOL
    else:
        assert out.fallback


def heading(a, b) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def test_through_the_gate_keeps_clearance(refiner):
    path = np.array([[0.0, 0.05], [0.2, 0.0], [0.26, 0.0]])
    out = refiner.refine(path, [0.0, 0.05, heading(path[0], path[1])], WALLS, reference="path")
    assert out.status == "optimal"
    assert out.states[-1, 0] > WS.gate_x  # it did pass the gate
    assert_honest(out, 0.01)


def test_walls_out_of_reach_change_nothing():
    """Walls farther than the tool can travel in the horizon (here 1 km away) get no slot in
    the NLP: the answer equals the one without them, and the problem stays the 2-slot one."""
    path = np.array([[0.0, 0.05], [0.2, 0.0], [0.26, 0.0]])
    start = [0.0, 0.05, heading(path[0], path[1])]
    far = np.array([[[1000.0 + i, 500.0], [1000.0 + i, 501.0]] for i in range(30)])
    plain = MPCRefiner(MPCSettings(deadline_s=30.0, max_walls=64)).refine(path, start, WALLS)
    padded = MPCRefiner(MPCSettings(deadline_s=30.0, max_walls=64))
    out = padded.refine(path, start, np.concatenate([WALLS, far]))
    assert set(padded._built) == {2}
    assert out.status == plain.status == "optimal"
    np.testing.assert_allclose(out.states, plain.states, atol=1e-9)
    assert out.min_clearance == pytest.approx(shapely_clearance(out.states, WALLS, 0.10))


def test_a_start_touching_a_wall_is_infeasible_without_building():
    refiner = MPCRefiner(MPCSettings(deadline_s=30.0))
    out = refiner.refine([[0.3, 0.1]], [0.2, 0.1, 0.0], WALLS)  # the tip on the upper wall
    assert out.status == "infeasible" and out.fallback
    assert refiner._built == {}


def test_a_path_clipping_the_wall_end_is_detoured(refiner):
    # the straight line would take the crossbar's upper end into the wall end at y = 0.075
    path = np.array([[0.05, 0.06], [0.26, 0.06]])
    out = refiner.refine(path, [0.05, 0.06, 0.0], WALLS, clearance_m=0.008, reference="path")
    assert_honest(out, 0.008)
    assert out.status in ("optimal", "infeasible")


def test_the_gate_edge_never_touches_the_crossbar(refiner):
    """Tracked exactly, this diagonal path puts the opening's upper edge (0.2, 0.075) on the
    crossbar between the tooltip (2.5 cm away) and its end, while the three tool points keep
    over 1.5 cm. The bar check in ``assert_honest`` must hold."""
    d = np.array([1.0, -1.0]) / math.sqrt(2)
    tip = np.array([0.2, 0.075]) - 0.025 * np.array([1.0, 1.0]) / math.sqrt(2)
    path = np.array([tip - 0.12 * d, tip + 0.07 * d])
    straight = np.array([[*tip, -math.pi / 4]])
    assert shapely_clearance(straight, WALLS, 0.10) < 1e-9  # the bar passes through the edge
    out = refiner.refine(path, [*path[0], -math.pi / 4], WALLS, reference="path")
    assert out.status in ("optimal", "infeasible")
    assert_honest(out, 0.01)


def test_wall_end_on_the_crossbar_violates_the_constraints(refiner):
    """A pose whose crossbar passes through the opening's edge (0.2, 0.075), 2.5 cm from the
    tooltip, while the tooltip and both crossbar ends are > 1.5 cm off the walls (more than
    the tightened radii): the NLP's wall-end terms must flag it (the three tool points alone
    would not)."""
    import casadi as ca

    prob = refiner.problem
    u = np.array([1.0, 1.0]) / math.sqrt(2)  # crossbar direction; heading -45 deg
    tip = np.array([0.2, 0.075]) - 0.025 * u
    pose = np.array([*tip, -math.pi / 4])
    normal = np.array([-math.sin(pose[2]), math.cos(pose[2])])
    assert np.allclose(normal, u)
    ends = [tip + 0.05 * u, tip - 0.05 * u]
    wall_lines = [LineString(w) for w in WALLS]
    for pt in [tip, *ends]:
        assert min(Point(pt).distance(w) for w in wall_lines) > 0.015
    s = prob.settings
    r_tip, r_end = tightened_radii(s, 0.01)
    x, wall = ca.SX.sym("x", 3), ca.SX.sym("wall", 4)
    margins = ca.Function("m", [x, wall], [ca.vertcat(*wall_margins(x, wall, r_tip, r_end, s))])
    m = np.array(margins(pose, WALLS[0].reshape(-1))).ravel()
    assert np.all(m[:3] > 0)  # tooltip and both ends keep their distance
    assert np.min(m[3:]) < 0  # the wall's end is too close to the bar
    # and the NLP's (merged) row of that wall at state 1 is violated too
    H = s.horizon
    w = prob.pack(np.tile(pose, (H + 1, 1)), np.zeros((H, 2)), np.zeros(2))
    p = prob.pack_params(np.tile(pose, (H, 1)), WALLS, r_tip, r_end)
    g = np.array(ca.Function("g", [prob.nlp["x"], prob.nlp["p"]], [prob.nlp["g"]])(w, p)).ravel()
    stage1 = g[2 * NZ : NZ + prob.g_per_stage].reshape(s.max_walls, -1)  # walls of state 1
    assert np.min(stage1[0]) < 0


@pytest.mark.parametrize(
    "path",
    [
        [[0.1, 0.15], [0.25, 0.15]],  # straight through the upper wall
        [[0.1, -0.2], [0.2, -0.2]],  # ends on the lower wall
        [[0.1, 0.12], [0.2, 0.12], [0.2, 0.2]],  # runs along inside the wall
    ],
)
@pytest.mark.parametrize("mode", ["segment", "path"])
def test_reference_inside_a_wall_is_infeasible_or_safe(refiner, path, mode):
    path = np.array(path)
    out = refiner.refine(path, [*path[0], heading(path[0], path[1])], WALLS, reference=mode)
    assert out.status in ("optimal", "infeasible")
    assert_honest(out, 0.01)
    if out.status == "optimal":  # a safe detour: it stopped short or went round
        assert shapely_clearance(out.states, WALLS, 0.10) >= 0.01 - TOL


@pytest.mark.parametrize("mode", ["segment", "path"])
def test_tracks_the_reference_without_walls(refiner, mode):
    """No walls: a 0.10 m herd segment along +x from rest. Tolerances stated: the end state
    within 3 mm of the goal, every state within 3 mm of the line y = 0.02."""
    path = np.array([[-0.2, 0.02], [-0.1, 0.02]])
    out = refiner.refine(path, [-0.2, 0.02, 0.0], np.zeros((0, 2, 2)), reference=mode)
    assert out.status == "optimal"
    assert np.linalg.norm(out.states[-1, :2] - path[-1]) < 3e-3
    line = LineString(path)
    assert max(line.distance(Point(p)) for p in out.states[:, :2]) < 3e-3


def test_path_reference_follows_a_bent_path(refiner):
    path = np.array([[-0.25, 0.1], [-0.15, 0.1], [-0.1, 0.0]])
    out = refiner.refine(path, [-0.25, 0.1, 0.0], np.zeros((0, 2, 2)), reference="path")
    assert out.status == "optimal"
    line = LineString(path)
    # corner cutting of a unicycle with |omega| <= 1.5 rad/s: within 1.5 cm of the path
    assert max(line.distance(Point(p)) for p in out.states[:, :2]) < 0.015
    assert np.linalg.norm(out.states[-1, :2] - path[-1]) < 5e-3


def test_limits_hold(refiner):
    s = refiner.settings
    path = np.array([[-0.3, -0.1], [0.0, 0.1]])
    out = refiner.refine(path, [-0.3, -0.1, 2.0], WALLS, reference="segment")
    assert out.status == "optimal"
    v, w = out.controls[:, 0], out.controls[:, 1]
    assert np.all(v <= s.v_max_mps + 1e-6) and np.all(v >= s.v_min_mps - 1e-6)
    assert np.all(np.abs(w) <= s.omega_max_rps + 1e-6)
    # the states follow the model (midpoint-heading unicycle) from the given start
    x = out.states
    assert np.allclose(x[0], [-0.3, -0.1, 2.0])
    mid = x[:-1, 2] + 0.5 * s.dt_s * w
    pred = x[:-1, :2] + s.dt_s * v[:, None] * np.column_stack([np.cos(mid), np.sin(mid)])
    assert np.allclose(pred, x[1:, :2], atol=1e-7)


@settings(max_examples=8)
@given(
    x=st.floats(-0.2, 0.12),
    y=st.floats(-0.2, 0.2),
    th=st.floats(-math.pi, math.pi),
    mode=st.sampled_from(["segment", "path"]),
    clearance=st.sampled_from([0.0, 0.005, 0.01]),
)
def test_never_optimal_with_a_collision(refiner, x, y, th, mode, clearance):
    path = np.array([[x, y], [0.2, 0.0], [0.25, 0.0]])
    out = refiner.refine(path, [x, y, th], WALLS, clearance_m=clearance, reference=mode)
    assert_honest(out, clearance)


def test_receding_horizon_warm_starts(refiner):
    path = np.array([[-0.1, 0.08], [0.2, 0.0], [0.26, 0.0]])
    out = refiner.refine(path, [-0.1, 0.08, heading(path[0], path[1])], WALLS, reference="path")
    for _ in range(6):
        out = refiner.refine(path, out.states[1], WALLS, reference="path", u_prev=out.controls[0])
        assert out.status == "optimal"
        assert_honest(out, 0.01)


def test_deadline_gives_timeout_with_marked_fallback():
    r = MPCRefiner(MPCSettings(deadline_s=1e-6))
    path = np.array([[0.0, 0.0], [0.2, 0.0]])
    out = r.refine(path, [0.0, 0.0, 0.0], WALLS)
    assert out.status == "timeout" and out.fallback
    assert np.allclose(out.states[0], [0.0, 0.0, 0.0])
    assert np.allclose(out.states[-1, :2], [0.2, 0.0])
    assert np.all(out.controls == 0)


def test_concurrent_calls_are_serialised(refiner):
    path = np.array([[-0.2, 0.0], [-0.1, 0.0]])
    results: list = []

    def work() -> None:
        results.append(refiner.refine(path, [-0.2, 0.0, 0.0], WALLS))

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 3 and all(r.status == "optimal" for r in results)


def test_dual_shift_moves_stages_forward(refiner):
    prob = refiner.problem
    H, gps = prob.settings.horizon, prob.g_per_stage
    # label every multiplier with its stage; stage 0 = NZ dynamics, last stage = walls only
    lam = np.concatenate([np.zeros(NZ), np.repeat(np.arange(1, H), gps), np.full(gps - NZ, H)])
    assert lam.shape[0] == prob.n_g
    shifted = shift_constraint_duals(prob, lam)
    assert shifted.shape == lam.shape
    assert np.all(shifted[:NZ] == 1)  # dynamics of stage 0 <- stage 1
    mid = shifted[NZ : NZ + gps * (H - 1)].reshape(H - 1, gps)
    assert np.all(mid[:-1] == np.arange(2, H)[:, None])
    assert np.all(mid[-1, NZ:] == H)


def test_bad_input(refiner):
    ok_path = [[0.0, 0.0], [0.1, 0.0]]
    with pytest.raises(InvalidInput, match="NaN"):
        refiner.refine([[0.0, np.nan], [0.1, 0.0]], [0, 0, 0], WALLS)
    with pytest.raises(InvalidInput, match="start"):
        refiner.refine(ok_path, [0, np.nan, 0], WALLS)
    with pytest.raises(InvalidInput, match="start"):
        refiner.refine(ok_path, [0, 0], WALLS)
    with pytest.raises(InvalidInput, match="shape"):
        refiner.refine(ok_path, [0, 0, 0], np.zeros((2, 3)))
    with pytest.raises(InvalidInput, match="at most"):
        refiner.refine(ok_path, [0, 0, 0], np.tile(WALLS, (9, 1, 1)))
    with pytest.raises(InvalidInput, match="length"):
        refiner.refine(ok_path, [0, 0, 0], [[[0.2, 0.1], [0.2, 0.1]]])
    with pytest.raises(InvalidInput, match="clearance"):
        refiner.refine(ok_path, [0, 0, 0], WALLS, clearance_m=-0.01)
    with pytest.raises(InvalidInput, match="reference"):
        refiner.refine(ok_path, [0, 0, 0], WALLS, reference="spline")
    with pytest.raises(InvalidInput, match="coincide"):
        refiner.refine([[0.0, 0.0], [0.0, 0.0]], [0, 0, 0], WALLS)
    with pytest.raises(InvalidInput, match="u_prev"):
        refiner.refine(ok_path, [0, 0, 0], WALLS, u_prev=[np.inf, 0])
    for kwargs in (
        {"horizon": 0},
        {"horizon": 2.5},
        {"tool_length_m": 0.0},
        {"dt_s": -0.1},
        {"v_max_mps": float("nan")},
        {"v_min_mps": 1.0},
        {"solver": "snopt"},
        {"max_walls": 0},
    ):
        with pytest.raises(InvalidInput):
            MPCSettings(**kwargs)


@pytest.mark.slow
def test_codegen_matches_sx_and_is_cached(tmp_path, monkeypatch):
    """Compiles a small (H = 5) problem with gcc into a private cache, then loads it again."""
    from planner.mpc.codegen import library_path

    monkeypatch.setenv("SHEEPDOG_CACHE", str(tmp_path))
    small = {"horizon": 5, "fallback_solver": None, "deadline_s": 60.0}
    path = np.array([[0.1, 0.05], [0.2, 0.0], [0.25, 0.0]])
    start = [0.1, 0.05, heading(path[0], path[1])]
    compiled = MPCRefiner(MPCSettings(codegen=True, **small))
    out_c = compiled.refine(path, start, WALLS, reference="path")
    lib = library_path(compiled.problem)
    assert lib.exists() and lib.parent.parent == tmp_path
    stamp = lib.stat().st_mtime_ns
    again = MPCRefiner(MPCSettings(codegen=True, **small))
    again.warm_up()
    assert lib.stat().st_mtime_ns == stamp  # loaded from the cache, not recompiled
    out_sx = MPCRefiner(MPCSettings(**small)).refine(path, start, WALLS, reference="path")
    assert out_c.status == out_sx.status == "optimal"
    assert np.allclose(out_c.states, out_sx.states, atol=1e-7)
