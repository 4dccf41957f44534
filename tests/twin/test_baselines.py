"""The baseline strategies: waypoint rules against hand-computed geometry, paths the twin
accepts, and short episodes that move particles toward the gate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.action_tree import TreeSettings
from planner.errors import InvalidInput, PlannerError
from planner.mpc import MPCRefiner, MPCSettings
from planner.scene import scene_from_particles
from planner.strategies import make_strategy
from planner.strategies.base import MotionRequest, StrategyContext
from planner.strategies.landmark import feasible_angles, initial_tau, orbit_path
from planner.strategies.mpc_direct import (
    StallGuard,
    clear_of_walls,
    compact_radius,
    push_start,
    straight_push,
    wall_side,
    wall_sweep,
)
from planner.strategies.strombom import collect_threshold, drive_offset, strombom_waypoint
from planner.stroke import plan_stroke
from planner.workspace import default_workspace
from twin.motion import MotionSettings, validate_path

WS = default_workspace()
R = WS.particle_radius_m  # 0.0065 m
BASELINES = ("mpc-direct", "landmark", "strombom")


@pytest.fixture(scope="module")
def refiner() -> MPCRefiner:
    return MPCRefiner(MPCSettings(tool_length_m=WS.tool_length_m))


def _ctx(refiner: MPCRefiner, **params: object) -> StrategyContext:
    tree = TreeSettings(k=5, max_spacing_m=WS.tool_length_m)
    return StrategyContext(WS, refiner, tree, params)


# ---- strombom: f_N, collect and drive ----------------------------------------------------
def test_strombom_constants_are_the_papers_formulas() -> None:
    assert collect_threshold(8, 0.013) == pytest.approx(0.013 * 4.0)  # 8^(2/3) = 4
    assert collect_threshold(27, 1.0) == pytest.approx(9.0)
    assert drive_offset(16, 0.013) == pytest.approx(0.052)


def _cluster_with_outlier(offset_y: float) -> np.ndarray:
    core = np.array([[-0.10, 0.0]] * 7) + 1e-4 * np.arange(7)[:, None]
    return np.vstack([core, [[-0.10, offset_y]]])


def test_strombom_collects_an_outlier_beyond_f_n() -> None:
    pts = _cluster_with_outlier(0.2)  # N = 8, r_a = 1 diameter = 0.013 m -> f_N = 0.052 m
    c = pts.mean(axis=0)
    assert np.linalg.norm(pts[-1] - c) > 0.052
    wp = strombom_waypoint(pts, WS, R, r_a_diameters=1.0, behind_m=0.02)
    assert wp.mode == "collect" and wp.kind == "herd"
    # behind the outlier seen from the centre: straight up (+y) from (-0.1, 0.2)
    away = (pts[-1] - c) / np.linalg.norm(pts[-1] - c)
    np.testing.assert_allclose(wp.path[0], pts[-1] + (R + 0.02) * away, atol=1e-9)
    # ... and pushed to the edge of a compact pile around the centre
    np.testing.assert_allclose(wp.path[-1], c + R * math.sqrt(8 / 0.8) * away, atol=1e-9)


def test_strombom_drives_when_everyone_is_within_f_n() -> None:
    c = np.array([-0.20, 0.0])
    pts = c + np.array([[0.005, 0.005], [-0.005, 0.005], [0.005, -0.005], [-0.005, -0.005]])
    # f_N = 0.013 * 4^(2/3) = 0.0328 m > 0.00707 m: drive.
    wp = strombom_waypoint(pts, WS, R, r_a_diameters=1.0, drive_stride_m=0.12, behind_m=0.02)
    assert wp.mode == "drive" and wp.kind == "herd"
    # drive offset r_a sqrt(4) = 0.026 m is inside the group's reach (0.005 + r + 0.02 = 0.0315)
    np.testing.assert_allclose(wp.path[0], [-0.2315, 0.0], atol=1e-9)
    np.testing.assert_allclose(wp.path[-1], [-0.08, 0.0], atol=1e-9)
    far = strombom_waypoint(pts, WS, R, r_a_diameters=5.0, drive_stride_m=0.12)
    np.testing.assert_allclose(far.path[0], [-0.2 - 0.065 * 2, 0.0], atol=1e-9)  # 5 d sqrt(4)


def test_strombom_drive_goes_through_the_gate_when_close() -> None:
    pts = np.array([[0.08, 0.0], [0.09, 0.0], [0.085, 0.008]])
    wp = strombom_waypoint(pts, WS, R, r_a_diameters=1.0, drive_stride_m=0.12)
    assert wp.kind == "push"
    np.testing.assert_allclose(wp.path[-1], [WS.gate_x + 0.02, 0.0])


def test_strombom_collects_a_particle_against_the_wall_by_a_wall_sweep(refiner) -> None:
    core = np.array([[-0.10, 0.0], [-0.11, 0.0], [-0.10, 0.011], [-0.11, 0.011]])
    wall = np.array([[0.188, -0.09], [0.188, -0.103], [0.175, -0.096]])
    scene = scene_from_particles(np.vstack([core, wall]), R)
    strategy = make_strategy("strombom", _ctx(refiner))
    motion = strategy.plan(MotionRequest("herd", "right", scene, scene.groups[0]))
    stroke = plan_stroke(motion, scene, None, WS)
    path = stroke.path
    assert stroke.name == "push"
    assert path[0, 1] < -0.103 - R and np.all(path[:2, 0] < WS.gate_x - 0.04)  # along the wall
    np.testing.assert_allclose(path[-1], [WS.gate_x + 0.02, 0.0], atol=1e-9)


def test_strombom_rejects_bad_input() -> None:
    with pytest.raises(InvalidInput, match="points"):
        strombom_waypoint(np.zeros((0, 2)), WS, R)
    with pytest.raises(InvalidInput, match="r_a_diameters"):
        strombom_waypoint(np.zeros((3, 2)), WS, R, r_a_diameters=0.0)


# ---- mpc-direct: where a pass starts ------------------------------------------------------
def test_mpc_direct_compact_pass_starts_behind_the_far_edge() -> None:
    pts = np.array([[-0.20, 0.0], [-0.21, 0.0], [-0.19, 0.0], [-0.20, 0.01], [-0.20, -0.01]])
    start, mode = push_start(pts, WS, R, spread_factor=1.5, behind_m=0.02, pre_gate_m=0.05)
    assert mode == "compact"
    # aim (0.15, 0), centroid (-0.2, 0): behind = -x; far edge at -0.21 -> -0.21 - r - 0.02
    np.testing.assert_allclose(start, [-0.21 - R - 0.02, 0.0], atol=1e-9)


def test_mpc_direct_spread_pass_starts_behind_the_farthest_particle() -> None:
    pts = np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01], [-0.25, 0.0]])
    assert np.linalg.norm(pts[-1] - pts.mean(0)) > 1.5 * compact_radius(4, R)
    start, mode = push_start(pts, WS, R, spread_factor=1.5, behind_m=0.02, pre_gate_m=0.05)
    assert mode == "spread"
    np.testing.assert_allclose(start, [-0.25 - R - 0.02, 0.0], atol=1e-9)


def test_straight_push_is_aligned_and_ends_past_the_gate() -> None:
    path = straight_push(np.array([-0.3, 0.2]), WS, 0.05, 0.02)
    np.testing.assert_allclose(path, [[-0.3, 0.2], [0.15, 0.0], [0.22, 0.0]])
    validate_path(path, None, WS, MotionSettings())


def test_touch_down_keeps_the_crossbar_out_of_the_wall() -> None:
    p = clear_of_walls(np.array([0.195, 0.2]), np.array([0.0, 0.0]), WS, clearance_m=0.015)
    d = -p / np.linalg.norm(p)
    ends = p + 0.05 * np.array([[-d[1], d[0]], [d[1], -d[0]]])
    assert ends[:, 0].max() <= WS.gate_x - 0.015 + 1e-6
    in_front = clear_of_walls(np.array([0.19, 0.0]), np.array([0.3, 0.0]), WS)
    np.testing.assert_allclose(in_front, [0.19, 0.0])  # the opening needs no retreat


@pytest.mark.parametrize("side", [1, -1])
def test_wall_sweep_keeps_the_crossbar_off_the_wall(side: int) -> None:
    pts = np.array([[0.185, 0.09], [0.18, 0.11], [0.17, 0.095]]) * np.array([1, side])
    assert wall_side(pts, WS) == side
    assert wall_side(np.array([[0.185, 0.0], [0.18, 0.01], [0.17, -0.01]]), WS) == 0
    assert wall_side(np.array([[-0.1, 0.09], [-0.1, 0.11], [-0.11, 0.1]]), WS) == 0
    path, headings = wall_sweep(pts, side, WS, R, plough_deg=45.0, clearance_m=0.01)
    assert side * path[0, 1] > 0.11 + R  # lands beyond the outermost particle
    np.testing.assert_allclose(path[-1], [WS.gate_x + 0.02, 0.0])
    for p, h in zip(path, headings, strict=True):
        bar = 0.05 * np.array([-math.sin(h), math.cos(h)])
        for end in (p + bar, p - bar):
            if abs(end[1]) > WS.gate_opening_m / 2:
                assert end[0] <= WS.gate_x - 0.01 + 1e-9
    # the bar's leading end (nearest the opening) clears the particles at touch-down
    lower = path[0] - side * 0.05 * np.array([math.sin(math.pi / 4), math.cos(math.pi / 4)])
    assert side * lower[1] > 0.11 + R
    validate_path(path, headings, WS, MotionSettings())


def test_stall_guard_leaves_out_a_target_that_did_not_move() -> None:
    guard = StallGuard(tol_m=0.005)
    pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    assert not guard.stalled(pts[2])
    assert not guard.stalled(pts[1])  # another target: no stall
    assert guard.stalled(pts[1] + 0.001)  # the same one, 1 mm away: stuck
    np.testing.assert_allclose(guard.usable(pts), pts[[0, 2]])
    np.testing.assert_allclose(guard.usable(pts[1:2]), pts[1:2])  # never left with nothing


# ---- landmark: orbits about the gate -----------------------------------------------------
def test_feasible_angles_keep_the_wall_gap() -> None:
    lo, hi = feasible_angles(0.14, WS, 0.07)  # arccos(0.5) = pi / 3
    assert lo == pytest.approx(math.pi - math.pi / 3)
    assert hi == pytest.approx(math.pi + math.pi / 3)
    with pytest.raises(InvalidInput, match="orbit radius"):
        feasible_angles(0.05, WS, 0.07)


@pytest.mark.parametrize("clockwise", [False, True])
def test_orbit_follows_the_iso_contour_and_ploughs_inward(clockwise: bool) -> None:
    pts = WS.gate + 0.3 * np.array([[math.cos(a), math.sin(a)] for a in (2.7, 3.0, 3.4)])
    tau = 0.25
    orbit = orbit_path(pts, WS, tau, clockwise, plough_deg=45.0, wall_gap_m=0.07)
    r_tip = tau + 0.05 * math.cos(math.radians(45))
    np.testing.assert_allclose(np.linalg.norm(orbit.path - WS.gate, axis=1), r_tip, atol=1e-9)
    a0, a1 = sorted(orbit.angles)
    assert a0 < 2.7 and a1 > 3.4  # the sweep covers the particles' angular extent
    assert np.all(orbit.path[:, 0] <= WS.gate_x - 0.07 + 1e-9)
    heading = np.column_stack([np.cos(orbit.headings), np.sin(orbit.headings)])
    inward = (WS.gate - orbit.path) / np.linalg.norm(WS.gate - orbit.path, axis=1)[:, None]
    np.testing.assert_allclose(np.sum(heading * inward, axis=1), math.sin(math.radians(45)))
    travel = np.diff(orbit.path, axis=0)
    cross = travel[:, 0] * inward[:-1, 1] - travel[:, 1] * inward[:-1, 0]
    assert np.all(cross < 0) if clockwise else np.all(cross > 0)
    validate_path(orbit.path, orbit.headings, WS, MotionSettings())


@pytest.mark.parametrize("clockwise", [False, True])
def test_orbits_never_take_the_plough_over_the_table_edge(clockwise: bool) -> None:
    corners = np.array([[-0.33, 0.25], [-0.32, 0.24], [-0.33, -0.25], [-0.1, 0.26]])
    for tau in (0.25, 0.35, 0.42):
        orbit = orbit_path(corners, WS, tau, clockwise)
        edge = 0.05 + R
        assert np.all(orbit.path[:, 0] >= WS.table_x[0] + edge - 1e-9)
        assert np.all(np.abs(orbit.path[:, 1]) <= WS.table_y[1] - edge + 1e-9)
        validate_path(orbit.path, orbit.headings, WS, MotionSettings())
    with pytest.raises(InvalidInput, match="fits the table"):
        orbit_path(np.array([[-0.34, 0.27], [-0.34, 0.26], [-0.33, 0.27]]), WS, 0.66, clockwise)


def test_orbit_touches_down_clear_of_the_particles() -> None:
    from shapely.geometry import LineString, Point

    # a crowd where the arc would start: the tool must land beyond it
    pts = WS.gate + np.array([[0.30 * math.cos(a), 0.30 * math.sin(a)] for a in (2.2, 2.25, 3.0)])
    orbit = orbit_path(pts, WS, 0.28, clockwise=False)
    h = orbit.headings[0]
    d = np.array([math.cos(h), math.sin(h)])
    centre = orbit.path[0] - MotionSettings().back_off_m * d
    bar = LineString(
        [centre - 0.05 * np.array([-d[1], d[0]]), centre + 0.05 * np.array([-d[1], d[0]])]
    )
    assert min(bar.distance(Point(p)) for p in pts) > R


def test_initial_tau_reaches_the_farthest_particle() -> None:
    pts = np.array([[-0.1, 0.0], [-0.2, 0.0]])  # farthest 0.4 m from the gate
    reach = 0.1 * math.cos(math.radians(45))
    assert initial_tau(pts, WS, 45.0) == pytest.approx(0.4 - reach + R)


# ---- every baseline: motions the twin accepts -----------------------------------------------
clouds = st.lists(
    st.tuples(st.floats(-0.33, 0.17), st.floats(-0.25, 0.25)), min_size=3, max_size=40
).map(np.array)


@settings(max_examples=12, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(clouds, st.sampled_from(BASELINES))
def test_every_motion_stays_on_the_table_or_in_the_opening(
    refiner: MPCRefiner, pts: np.ndarray, name: str
) -> None:
    scene = scene_from_particles(pts, R)
    strategy = make_strategy(name, _ctx(refiner))
    for step in range(2):
        motion = strategy.plan(MotionRequest("herd", "right", scene, scene.groups[0], None, step))
        stroke = plan_stroke(motion, scene, None, WS)
        assert stroke.name in ("herd", "push")
        validate_path(stroke.path, stroke.headings, WS, MotionSettings())
        if motion.refined is not None:
            assert motion.refined.status in ("optimal", "infeasible", "timeout")


def test_bad_parameters_are_planner_errors(refiner: MPCRefiner) -> None:
    scene = scene_from_particles(np.array([[-0.1, 0.0], [-0.09, 0.0], [-0.1, 0.01]]), R)
    for name in BASELINES:
        strategy = make_strategy(name, _ctx(refiner, behind_m="far", plough_deg=float("nan")))
        with pytest.raises(PlannerError, match="must be a finite number"):
            strategy.plan(MotionRequest("herd", "right", scene, scene.groups[0]))


# ---- short episodes in the twin ----------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", BASELINES)
def test_baseline_episode_moves_particles_toward_the_gate(name: str) -> None:
    from twin.episode import EpisodeConfig
    from twin.rollout import EpisodeRunner

    config = EpisodeConfig(seed=1, strategy=name, particles=74, layout="blob",
                           max_actions=7, ground_truth=True, mode="kinematic")  # fmt: skip
    result = EpisodeRunner(config).run()
    obs = result.observations
    first = obs[0].centroid_gate_m
    closest = min(o.centroid_gate_m for o in obs[1:] if np.isfinite(o.centroid_gate_m))
    assert result.row["particles_in_box"] > 0 or closest < first - 0.03
    motions = [a for a in result.actions if a.action in ("herd", "push")]
    assert motions and all(a.path is not None for a in motions)
