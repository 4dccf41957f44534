"""The refiner's cheaper steps keep its answers: the cold guess's heading wrap, the start's
clearance measured once, and HPIPM's barrier start (``planner.mpc.solver.HPIPM_MU0``).

Independent numbers: numpy's complex wrap ``np.angle(np.exp(1j a))`` (what the cold guess
used before), the recorded fixture's problems and a closed-form start against a wall.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.mpc.solver as mpc_solver
from planner.mpc import MPCRefiner, MPCSettings
from planner.mpc.record import current_solver, load_problems, replay_kwargs, sequences
from planner.mpc.reference import _wrap

FIXTURE = Path(__file__).parent / "data" / "mpc_problems.jsonl"
WALL = np.array([[[0.0, 0.0], [0.0, 0.3]]])  # a wall on the y axis, 0.3 m long


@settings(max_examples=2000, deadline=None)
@given(st.floats(min_value=-50.0, max_value=50.0, allow_nan=False))
def test_wrap_is_numpys_complex_wrap_bit_for_bit(a):
    w = _wrap(a)
    assert w == float(np.angle(np.exp(1j * a)))  # exactly, not approximately
    assert -math.pi <= w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)


@pytest.mark.parametrize("a", [0.0, math.pi, -math.pi, 3 * math.pi, 1e-300, -2.5])
def test_wrap_edge_values(a):
    assert _wrap(a) == float(np.angle(np.exp(1j * a)))


def test_start_touching_a_wall_measured_once_still_refused():
    # heading +x: the tooltip and both crossbar ends (0.05 m either side along y) are all
    # 0.1 mm from the wall x = 0, below MIN_START_CLEARANCE_M: refused without a solve
    refiner = MPCRefiner(MPCSettings(fallback_solver=None))
    out = refiner.refine([[0.05, 0.25]], [0.0001, 0.15, 0.0], WALL)
    assert out.status == "infeasible" and out.fallback and out.iterations == 0
    assert out.states[0] == pytest.approx([0.0001, 0.15, 0.0])


@pytest.fixture(scope="module")
def recorded():
    return [rec for seq in sequences(load_problems(FIXTURE)) for rec in seq]


def _solve(rec, **overrides):
    refiner = MPCRefiner(replace(current_solver(rec.settings), deadline_s=30.0, **overrides))
    return refiner.refine(**replay_kwargs(rec))


@pytest.mark.slow
def test_barrier_start_solves_a_recorded_push_the_default_leaves(recorded, monkeypatch):
    """arms_s4-measured call 2: with HPIPM's default barrier start the SQP's QP steps lead
    nowhere in 4 iterations; from ``HPIPM_MU0`` the same 4 iterations converge."""
    rec = next(r for r in recorded if r.sequence == "arms_s4-measured" and r.index == 2)
    assert mpc_solver.HPIPM_MU0 == 1.0
    out = _solve(rec)
    assert out.status == "optimal"
    assert out.iterations == 4
    real = mpc_solver.qp_options

    def casadi_default(problem):
        opts = real(problem)
        opts["hpipm"] = {k: v for k, v in opts["hpipm"].items() if k != "mu0"}
        return opts

    monkeypatch.setattr(mpc_solver, "qp_options", casadi_default)
    before = _solve(rec)
    assert before.status == "infeasible" and before.iterations == 4


def test_hpipm_options_carry_the_barrier_start():
    problem = MPCRefiner(MPCSettings()).problem
    hp = mpc_solver.qp_options(problem)["hpipm"]
    assert hp["mu0"] == mpc_solver.HPIPM_MU0 and hp["mode"] == "speed"
