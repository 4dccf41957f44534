"""Warm starts of the MPC: the last solution, shifted one stage for a receding-horizon step.

Both the primal variables and the multipliers are shifted (NOTES.md: unshifted duals pulled
ipopt's path 2.3 cm off the reference). Multipliers are only reused by the solver that made
them (qrqp started from ipopt's multipliers once spent 40 s in one QP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.mpc.problem import NX, MPCProblem


@dataclass
class WarmStart:
    """The last solution of one refiner, kept to warm-start its next call."""

    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    states: np.ndarray
    walls: np.ndarray
    solver: str


def shifted_start(
    prob: MPCProblem, warm: WarmStart, shift: int
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The last solution as a start point, shifted by ``shift`` (0 or 1) stages."""
    if shift == 0:
        return warm.w, warm.lam_g, warm.lam_x
    X, U = prob.unpack(warm.w)
    w = prob.pack(np.vstack([X[1:], X[-1:]]), np.vstack([U[1:], U[-1:]]))
    LX, LU = prob.unpack(warm.lam_x)
    lam_x = prob.pack(np.vstack([LX[1:], LX[-1:]]), np.vstack([LU[1:], LU[-1:]]))
    return w, shift_constraint_duals(prob, warm.lam_g), lam_x


def shift_constraint_duals(prob: MPCProblem, lam_g: np.ndarray) -> np.ndarray:
    """Shift the constraint multipliers one stage forward (stage k gets stage k+1's).

    Layout (see ``mpc_problem``): stage 0 = dynamics_0 (3) + start (3); stages 1..H-1 =
    dynamics (3) + walls; stage H = walls only. The last stage's multipliers are repeated.
    """
    H = prob.settings.horizon
    gps = prob.g_per_stage
    if H == 1:
        return lam_g.copy()
    mid = lam_g[2 * NX : 2 * NX + gps * (H - 1)].reshape(H - 1, gps)
    fin = lam_g[2 * NX + gps * (H - 1) :]
    new_mid = np.vstack([mid[1:], np.concatenate([mid[-1, :NX], fin])[None]])
    head = np.concatenate([mid[0, :NX], lam_g[NX : 2 * NX]])
    return np.concatenate([head, new_mid.reshape(-1), fin])


def same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two poses [x, y, theta] agree within 0.1 mm and 1 mrad."""
    return bool(
        np.linalg.norm(a[:2] - b[:2]) < 1e-4
        and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < 1e-3
    )
