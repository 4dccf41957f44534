"""Warm starts of the MPC: the last solution, shifted by whole stages for a receding horizon.

Both the primal variables and the multipliers are shifted (NOTES.md: unshifted duals pulled
ipopt's path 2.3 cm off the reference); the freed last stage repeats the old last one.
Multipliers are only reused by the solver that made them (qrqp started from ipopt's
multipliers once spent 40 s in one QP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.mpc.problem import NU, NZ, MPCProblem


@dataclass
class WarmStart:
    """The last solution of one refiner, kept to warm-start its next call."""

    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    states: np.ndarray
    walls: np.ndarray
    solver: str


def shift_variables(prob: MPCProblem, w: np.ndarray) -> np.ndarray:
    """A decision-sized vector (primal or bound multipliers) moved one stage forward."""
    H = prob.settings.horizon
    body = w[: H * (NZ + NU)].reshape(H, NZ + NU)
    last = w[H * (NZ + NU) :]
    new_body = np.vstack([body[1:], np.concatenate([last, body[-1, NZ:]])[None]])
    return np.concatenate([new_body.reshape(-1), last])


def shift_constraint_duals(prob: MPCProblem, lam_g: np.ndarray) -> np.ndarray:
    """Shift the constraint multipliers one stage forward (stage k gets stage k+1's).

    Layout (see ``planner.mpc.problem``): stage 0 = dynamics (NZ); stages 1..H-1 = dynamics
    (NZ) + walls; stage H = walls only. The new stage H-1 keeps the old stage H-1's dynamics
    multipliers; the last stage's wall multipliers are repeated.
    """
    H = prob.settings.horizon
    gps = prob.g_per_stage
    if H == 1:
        return lam_g.copy()
    mid = lam_g[NZ : NZ + gps * (H - 1)].reshape(H - 1, gps)
    fin = lam_g[NZ + gps * (H - 1) :]
    new_mid = np.vstack([mid[1:], np.concatenate([mid[-1, :NZ], fin])[None]])
    return np.concatenate([mid[0, :NZ], new_mid.reshape(-1), fin])


def shifted_start(
    prob: MPCProblem, warm: WarmStart, shift: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The last solution shifted by ``shift`` >= 0 stages: (w, lam_g, lam_x)."""
    w, lam_g, lam_x = warm.w.copy(), warm.lam_g.copy(), warm.lam_x.copy()
    for _ in range(shift):
        w = shift_variables(prob, w)
        lam_x = shift_variables(prob, lam_x)
        lam_g = shift_constraint_duals(prob, lam_g)
    return w, lam_g, lam_x


def find_shift(states: np.ndarray, start: np.ndarray, max_shift: int) -> int | None:
    """The first stage 0..max_shift of ``states`` at ``start`` (see :func:`same_pose`)."""
    for k in range(min(max_shift, states.shape[0] - 1) + 1):
        if same_pose(states[k], start):
            return k
    return None


def same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two poses [x, y, theta] agree within 0.1 mm and 1 mrad."""
    return bool(
        np.linalg.norm(a[:2] - b[:2]) < 1e-4
        and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < 1e-3
    )
