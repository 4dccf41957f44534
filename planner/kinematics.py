"""UR3 (CB-series) kinematics: standard-DH forward kinematics and a closed-form inverse.

DH parameters from Universal Robots' published table for the UR3 (CB3):
d1 = 0.1519, a2 = -0.24365, a3 = -0.21325, d4 = 0.11235, d5 = 0.08535, d6 = 0.0819 m,
alpha = (pi/2, 0, 0, pi/2, -pi/2, 0). Frame i is reached from frame i-1 by
``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; frame 6 is the flange (``tool0`` in the URDF).

The inverse follows the geometric derivation for this arm family (K. P. Hawkins, "Analytic
Inverse Kinematics for the Universal Robots UR-5/UR-10 Arms", Georgia Tech, 2013): theta1
from the wrist-2 centre's offset d4 from the arm plane, theta5 from the flange's offset,
theta6 from the base axis z1 seen in the flange frame, then a planar 2R problem for theta2,
theta3 and theta4 from the remaining rotation. Up to 8 solutions; each is checked by FK.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UR3_DH = {"d1": 0.1519, "a2": -0.24365, "a3": -0.21325, "d4": 0.11235, "d5": 0.08535, "d6": 0.0819}
JOINT_LIMIT_RAD = 2 * np.pi
VELOCITY_LIMIT_RADPS = np.array([np.pi, np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
"""UR3 joint speed limits: 180 deg/s base, shoulder, elbow; 360 deg/s wrists."""


def dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard-DH link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (4, 4)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


@dataclass(frozen=True)
class UR3Kinematics:
    """Forward and inverse kinematics of one UR3, in its base frame (metres, radians)."""

    d1: float = UR3_DH["d1"]
    a2: float = UR3_DH["a2"]
    a3: float = UR3_DH["a3"]
    d4: float = UR3_DH["d4"]
    d5: float = UR3_DH["d5"]
    d6: float = UR3_DH["d6"]

    @property
    def table(self) -> list[tuple[float, float, float]]:
        """Per joint (d, a, alpha)."""
        h = np.pi / 2
        return [
            (self.d1, 0.0, h),
            (0.0, self.a2, 0.0),
            (0.0, self.a3, 0.0),
            (self.d4, 0.0, h),
            (self.d5, 0.0, -h),
            (self.d6, 0.0, 0.0),
        ]

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Flange pose ``T_base_flange`` (4, 4) for joint angles q (6,)."""
        T = np.eye(4)
        for theta, (d, a, alpha) in zip(np.asarray(q, dtype=float), self.table, strict=True):
            T = T @ dh(theta, d, a, alpha)
        return T

    def ik(self, T: np.ndarray, tol_m: float = 1e-6) -> np.ndarray:
        """All joint solutions (k, 6), angles in (-pi, pi], whose FK matches T (4, 4).

        At a wrist singularity (sin theta5 ~ 0) joint 6 is free; it is sampled at 24 angles.
        An empty (0, 6) array means T is out of reach.
        """
        T = np.asarray(T, dtype=float)
        d4, d6 = self.d4, self.d6
        p06 = T[:3, 3]
        p05 = p06 - d6 * T[:3, 2]
        r = np.hypot(p05[0], p05[1])
        if r < abs(d4) + 1e-12:
            return np.zeros((0, 6))
        psi = np.arctan2(p05[1], p05[0])
        phi = np.arccos(d4 / r)
        X, Y = T[:3, 0], T[:3, 1]
        sols: list[np.ndarray] = []
        for t1 in (psi + phi + np.pi / 2, psi - phi + np.pi / 2):
            s1, c1 = np.sin(t1), np.cos(t1)
            c5 = (p06[0] * s1 - p06[1] * c1 - d4) / d6
            if abs(c5) > 1 + 1e-9:
                continue
            for t5 in (np.arccos(np.clip(c5, -1, 1)), -np.arccos(np.clip(c5, -1, 1))):
                s5 = np.sin(t5)
                if abs(s5) < 1e-7:
                    t6s = list(np.linspace(-np.pi, np.pi, 24, endpoint=False))
                else:
                    t6s = [np.arctan2((-Y[0] * s1 + Y[1] * c1) / s5, (X[0] * s1 - X[1] * c1) / s5)]
                for t6 in t6s:
                    sols.extend(self._planar(T, t1, t5, t6, tol_m))
        return np.array(sols).reshape(-1, 6)

    def _planar(self, T: np.ndarray, t1: float, t5: float, t6: float, tol_m: float):
        """Solutions for theta2..theta4 (the planar 2R arm plus wrist 1) given t1, t5, t6."""
        d1, a2, a3, d4, d5, d6 = self.d1, self.a2, self.a3, self.d4, self.d5, self.d6
        T14 = (
            _inv(dh(t1, d1, 0, np.pi / 2)) @ T @ _inv(dh(t5, d5, 0, -np.pi / 2) @ dh(t6, d6, 0, 0))
        )
        p13 = T14 @ np.array([0.0, -d4, 0.0, 1.0])
        c3 = (p13[0] ** 2 + p13[1] ** 2 - a2**2 - a3**2) / (2 * a2 * a3)
        if abs(c3) > 1 + 1e-9:
            return []
        out = []
        for t3 in (np.arccos(np.clip(c3, -1, 1)), -np.arccos(np.clip(c3, -1, 1))):
            t2 = np.arctan2(p13[1], p13[0]) - np.arctan2(a3 * np.sin(t3), a2 + a3 * np.cos(t3))
            T34 = _inv(dh(t2, 0, a2, 0) @ dh(t3, 0, a3, 0)) @ T14
            t4 = np.arctan2(T34[1, 0], T34[0, 0])
            q = np.array([t1, t2, t3, t4, t5, t6])
            q = (q + np.pi) % (2 * np.pi) - np.pi
            F = self.fk(q)
            R_err = np.abs(F[:3, :3] - T[:3, :3])
            if np.linalg.norm(F[:3, 3] - T[:3, 3]) < tol_m and np.all(
                R_err <= 1e-6 + 1e-5 * np.abs(T[:3, :3])  # np.allclose(atol=1e-6), inlined
            ):
                out.append(q)
        return out

    def ik_nearest(self, T: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The solution closest to ``q_ref`` (6,), each angle shifted by multiples of 2 pi to
        be nearest q_ref while staying within +-2 pi; None if T is out of reach."""
        sols = self.ik(T)
        if len(sols) == 0:
            return None
        q_ref = np.asarray(q_ref, dtype=float)
        shifted = q_ref + (sols - q_ref + np.pi) % (2 * np.pi) - np.pi
        over = np.abs(shifted) > JOINT_LIMIT_RAD
        shifted = np.where(over, shifted - np.sign(shifted) * 2 * np.pi, shifted)
        cost = np.sum((shifted - q_ref) ** 2 * np.array([3, 3, 2, 1, 1, 1.0]), axis=1)
        return shifted[int(np.argmin(cost))]
