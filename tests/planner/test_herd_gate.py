"""The herd strategy's herd that would end at the gate point is planned as a push."""

import numpy as np
import pytest

from planner.action_tree import TreeSettings
from planner.errors import PlannerError
from planner.mpc import MPCRefiner, MPCSettings
from planner.scene import scene_from_particles
from planner.strategies.base import MotionRequest, StrategyContext
from planner.strategies.herd import HerdStrategy, herd_ends_at_gate
from planner.workspace import default_workspace

WS = default_workspace()
R = WS.particle_radius_m
TREE = TreeSettings(max_spacing_m=WS.tool_length_m)

# Development seed 9 (arms, 137 candies), before its action 40: the last two candies on the
# table. The herd of the far one ran straight to the gate point and left it on the lip of the
# opening at (0.2032, -0.0165), z 5.2 mm: beyond the table's edge, not in the box.
SEED9_LAST_TWO = np.array([[0.0280, 0.1974], [0.1962, 0.0647]])


@pytest.fixture(scope="module")
def refiner():
    return MPCRefiner(MPCSettings(deadline_s=30.0))  # generous: the machine is shared


def ctx(refiner, **params):
    return StrategyContext(WS, refiner, TREE, params)


def request(points, kind="herd"):
    scene = scene_from_particles(points, R, min_particles=1)
    far = max(scene.groups, key=lambda g: np.linalg.norm(g.centroid - WS.gate))
    return MotionRequest(kind, "left", scene, far)


def spread(n, gap):
    """n particles on a line at x = -0.1, ``gap`` apart (metres)."""
    return np.column_stack([np.full(n, -0.1), (np.arange(n) - (n - 1) / 2) * gap])


def patch(n, gap=0.013):
    """An n x n square of touching particles centred at (-0.1, 0)."""
    g = (np.arange(n) - (n - 1) / 2) * gap
    return np.array([[-0.1 + a, b] for a in g for b in g])


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        (spread(1, 0.0), True),  # one particle: one farthest point
        (spread(3, 0.12), True),  # farther apart than the crossbar (0.10 m): one point
        (patch(3), False),  # a chain of points: the herd ends at a centroid
        (patch(5), False),
    ],
)
def test_herd_ends_at_gate_iff_one_farthest_point(refiner, points, expected):
    scene = scene_from_particles(points, R, min_particles=1)
    group = max(scene.groups, key=lambda g: g.particles.shape[0])
    req = MotionRequest("herd", "left", scene, group)
    assert herd_ends_at_gate(req, ctx(refiner)) is expected


def test_seed9_last_candy_is_pushed_through_the_opening(refiner):
    req = request(SEED9_LAST_TWO)
    assert req.group.particles.shape[0] == 1
    motion = HerdStrategy(ctx(refiner)).plan(req)
    assert motion.kind == "push"
    # carried through: the path ends beyond the gate plane, within the opening
    end = np.asarray(motion.path)[-1]
    assert end[0] > WS.gate_x + 2 * R
    assert abs(end[1]) < WS.gate_opening_m / 2


def test_seed9_old_herd_stops_at_the_gate_plane(refiner):
    motion = HerdStrategy(ctx(refiner, herd_to_gate="herd")).plan(request(SEED9_LAST_TWO))
    assert motion.kind == "herd"
    assert np.asarray(motion.path)[:, 0].max() <= WS.gate_x + 1e-3


def test_a_herd_to_a_centroid_stays_a_herd(refiner):
    motion = HerdStrategy(ctx(refiner)).plan(request(patch(4)))
    assert motion.kind == "herd"


def test_bad_herd_to_gate_is_a_planner_error(refiner):
    with pytest.raises(PlannerError, match="herd_to_gate"):
        HerdStrategy(ctx(refiner, herd_to_gate="fly")).plan(request(SEED9_LAST_TWO))


def test_herd_select_params_are_checked(refiner):
    req = request(patch(5))
    for params in (
        {"herd_select": "best"},
        {"herd_select": "cohesion", "herd_select_margin": -0.1},
    ):
        with pytest.raises(PlannerError):
            HerdStrategy(ctx(refiner, **params)).plan(req)


def test_herd_select_cohesion_follows_the_prediction(refiner):
    from planner.strategies.cohesive_pick import pick_by_cohesion

    req = request(patch(5))
    motion = HerdStrategy(ctx(refiner, herd_select="cohesion", edge_margin_m=0)).plan(req)
    cands = list(motion.candidates)
    rule = HerdStrategy(ctx(refiner, edge_margin_m=0)).plan(req).selected
    want, _ = pick_by_cohesion(cands, rule, np.asarray(req.group.particles), WS, path_rule=None)
    assert motion.selected == want
