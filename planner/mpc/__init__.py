"""MPC refinement of a waypoint path (the paper's micro-scale shape manipulation).

Modules: ``settings`` (settings and result values), ``problem`` (the parametric NLP),
``reference`` (references, initial guesses, the independent clearance check), ``solver``
(nlpsol construction), ``warm`` (shifted warm starts), ``codegen`` (optional compiled
functions), ``record`` (JSONL recording of refine calls), ``refiner`` (``MPCRefiner``).

Usage::

    from planner.mpc import MPCRefiner, MPCSettings
    out = MPCRefiner(MPCSettings()).refine(waypoints, start=[x, y, theta], walls=ws.walls)
"""

from planner.mpc.distance import min_clearance
from planner.mpc.inputs import check_walls
from planner.mpc.reference import reference_speed
from planner.mpc.refiner import MPCRefiner
from planner.mpc.settings import MPCSettings, RefinedTrajectory
from planner.mpc.warm import shift_constraint_duals

__all__ = [
    "MPCRefiner",
    "MPCSettings",
    "RefinedTrajectory",
    "check_walls",
    "min_clearance",
    "reference_speed",
    "shift_constraint_duals",
]
