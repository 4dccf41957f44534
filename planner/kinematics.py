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


def dh_batch(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """:func:`dh` for many angles: transforms (..., 4, 4) for ``theta`` (...)."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros((*theta.shape, 4, 4))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2], out[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2], out[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = sa, ca, d
    out[..., 3, 3] = 1.0
    return out


def _inv_batch(T: np.ndarray) -> np.ndarray:
    R = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = R
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", R, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def fk_batch(kin: UR3Kinematics, q: np.ndarray) -> np.ndarray:
    """Flange poses (..., 4, 4) of ``kin`` for joint angles q (..., 6)."""
    q = np.asarray(q, dtype=float)
    T = dh_batch(q[..., 0], *kin.table[0])
    for j in range(1, 6):
        T = T @ dh_batch(q[..., j], *kin.table[j])
    return T


def ik_batch(
    kin: UR3Kinematics, T: np.ndarray, tol_m: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`UR3Kinematics.ik` for many flange targets at once.

    Args:
        kin: the arm's kinematics.
        T: targets ``T_base_flange`` (n, 4, 4).
        tol_m: FK agreement every returned solution satisfies (as ``ik``).

    Returns:
        (solutions (n, k, 6), valid (n, k)): per target the valid solutions first, in
        ``ik``'s order (shoulder, wrist, elbow branches), then NaN; k = 8, or more when a
        target lies at a wrist singularity (``sin theta5`` ~ 0): those are solved by ``ik``
        itself, which samples joint 6 there.
    """
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    n = T.shape[0]
    d1, a2, a3, d4, d5, d6 = kin.d1, kin.a2, kin.a3, kin.d4, kin.d5, kin.d6
    p06 = T[:, :3, 3]
    p05 = p06 - d6 * T[:, :3, 2]
    r = np.hypot(p05[:, 0], p05[:, 1])
    ok_r = r >= abs(d4) + 1e-12
    psi = np.arctan2(p05[:, 1], p05[:, 0])
    phi = np.arccos(np.clip(d4 / np.where(ok_r, r, 1.0), -1, 1))
    t1 = np.stack([psi + phi + np.pi / 2, psi - phi + np.pi / 2], axis=1)  # (n, 2)
    s1, c1 = np.sin(t1), np.cos(t1)
    c5 = (p06[:, None, 0] * s1 - p06[:, None, 1] * c1 - d4) / d6
    ok_5 = ok_r[:, None] & (np.abs(c5) <= 1 + 1e-9)
    a5 = np.arccos(np.clip(c5, -1, 1))
    t5 = np.stack([a5, -a5], axis=2)  # (n, 2, 2)
    s5 = np.sin(t5)
    singular = np.any(ok_5[:, :, None] & (np.abs(s5) < 1e-7), axis=(1, 2))
    s5_safe = np.where(np.abs(s5) < 1e-7, 1.0, s5)
    X, Y = T[:, :3, 0], T[:, :3, 1]
    s1e, c1e = s1[:, :, None], c1[:, :, None]
    t6 = np.arctan2(
        (-Y[:, None, None, 0] * s1e + Y[:, None, None, 1] * c1e) / s5_safe,
        (X[:, None, None, 0] * s1e - X[:, None, None, 1] * c1e) / s5_safe,
    )
    t1e = np.broadcast_to(t1[:, :, None], t5.shape)
    T14 = (
        _inv_batch(dh_batch(t1e, d1, 0, np.pi / 2))
        @ T[:, None, None]
        @ _inv_batch(dh_batch(t5, d5, 0, -np.pi / 2) @ dh_batch(t6, d6, 0, 0))
    )  # (n, 2, 2, 4, 4)
    p13 = T14 @ np.array([0.0, -d4, 0.0, 1.0])
    c3 = (p13[..., 0] ** 2 + p13[..., 1] ** 2 - a2**2 - a3**2) / (2 * a2 * a3)
    ok_3 = ok_5[:, :, None] & (np.abs(c3) <= 1 + 1e-9)
    a3c = np.arccos(np.clip(c3, -1, 1))
    t3 = np.stack([a3c, -a3c], axis=3)  # (n, 2, 2, 2)
    t2 = np.arctan2(p13[..., 1], p13[..., 0])[..., None] - np.arctan2(
        a3 * np.sin(t3), a2 + a3 * np.cos(t3)
    )
    T34 = _inv_batch(dh_batch(t2, 0, a2, 0) @ dh_batch(t3, 0, a3, 0)) @ T14[:, :, :, None]
    t4 = np.arctan2(T34[..., 1, 0], T34[..., 0, 0])
    shape = t3.shape
    q = np.stack(
        [
            np.broadcast_to(t1[:, :, None, None], shape),
            t2,
            t3,
            t4,
            np.broadcast_to(t5[..., None], shape),
            np.broadcast_to(t6[..., None], shape),
        ],
        axis=-1,
    )
    q = ((q + np.pi) % (2 * np.pi) - np.pi).reshape(n, 8, 6)
    F = fk_batch(kin, q)
    Tt = T[:, None]
    pos_ok = np.linalg.norm(F[..., :3, 3] - Tt[..., :3, 3], axis=-1) < tol_m
    rot_ok = np.all(
        np.abs(F[..., :3, :3] - Tt[..., :3, :3]) <= 1e-6 + 1e-5 * np.abs(Tt[..., :3, :3]),
        axis=(-1, -2),
    )
    valid = np.broadcast_to(ok_3[..., None], shape).reshape(n, 8) & pos_ok & rot_ok
    # keep ik's order of the valid solutions, compacted to the front
    order = np.argsort(~valid, axis=1, kind="stable")
    q = np.take_along_axis(q, order[:, :, None], axis=1)
    valid = np.take_along_axis(valid, order, axis=1)
    extra = {int(i): kin.ik(T[i]) for i in np.flatnonzero(singular)}
    k = max([8, *(len(s) for s in extra.values())])
    if k > 8:
        q = np.concatenate([q, np.full((n, k - 8, 6), np.nan)], axis=1)
        valid = np.concatenate([valid, np.zeros((n, k - 8), dtype=bool)], axis=1)
    for i, sols in extra.items():
        q[i], valid[i] = np.nan, False
        q[i, : len(sols)], valid[i, : len(sols)] = sols, True
    q[~valid] = np.nan
    return q, valid


def nearest_chain(
    sols: np.ndarray, valid: np.ndarray, q0: np.ndarray, limit: float = JOINT_LIMIT_RAD
) -> tuple[np.ndarray | None, int]:
    """Joints (n, 6) through solution sets, each the one nearest the previous joints (as
    :meth:`UR3Kinematics.ik_nearest`, starting from ``q0``), or (None, index of the first
    set with no solution within ``limit``).

    The same joints, to the bit, as choosing set by set (``_nearest_each``), at a fraction
    of its cost: which solution each set takes depends on the previous choice only modulo
    2 pi (the rule compares wrapped angle differences), so the choices are found for every
    set at once against the previous set's raw solution, sweep after sweep until none
    changes (a path on one IK branch needs two or three); the chosen angles are then
    unwrapped set by set in plain floats with ``ik_nearest``'s own operations; one sweep
    against those exact previous joints confirms every choice. Where it does not (a choice
    that the joint limits' shift changed), the chain goes on set by set from there.

    Args:
        sols, valid: (n, k, 6) and (n, k), e.g. from :func:`ik_batch`.
        q0: (6,) the joints before the first set.
        limit: joint limit (rad) every chosen solution respects.
    """
    q0 = np.asarray(q0, dtype=float)
    n = sols.shape[0]
    empty = ~np.any(valid, axis=1)
    e = int(np.argmax(empty)) if bool(np.any(empty)) else n  # first set without a solution
    out = np.empty((n, 6))
    if e > 0:
        S, V = sols[:e], valid[:e]
        rows = np.arange(e)
        j = _choice(S, V, np.broadcast_to(q0, (e, 6)))
        for _ in range(MAX_SWEEPS):
            j_new = _choice(S, V, np.vstack([q0[None], S[rows[:-1], j[:-1]]]))
            if np.array_equal(j_new, j):
                break
            j = j_new
        out[:e] = _unwrap(q0, S[rows, j])
        prev = np.vstack([q0[None], out[: e - 1]])
        j_exact = _choice(S, V, prev)
        wrong = j_exact != j
        if bool(np.any(wrong)):  # exact up to the first wrong choice: set by set from there
            first = int(np.argmax(wrong))
            ref = q0 if first == 0 else out[first - 1]
            out[first:e] = _nearest_each(S[first:], V[first:], ref)
        over = np.any(np.abs(out[:e]) > limit, axis=1)
        if bool(np.any(over)):
            return None, int(np.argmax(over))
    if e < n:
        return None, e
    return out, -1


MAX_SWEEPS = 8
"""Sweeps of :func:`nearest_chain`'s choices before it unwraps and checks them."""
_CHAIN_WEIGHTS = np.array([3, 3, 2, 1, 1, 1.0])
_PI = float(np.pi)
_TWO_PI = 2 * _PI


def _shifted(S: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``ik_nearest``'s rule: each angle of the solutions ``S`` (m, k, 6) shifted by
    multiples of 2 pi to be nearest ``ref`` (m, 1, 6) within +-2 pi."""
    shifted = ref + (S - ref + np.pi) % (2 * np.pi) - np.pi
    over = np.abs(shifted) > JOINT_LIMIT_RAD
    return np.where(over, shifted - np.sign(shifted) * 2 * np.pi, shifted)


def _choice(S: np.ndarray, V: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """Per set i the index (m,) of the valid solution of ``S[i]`` (k, 6) nearest
    ``prev[i]`` (6,) (``ik_nearest``'s weighted cost; ties go to the first), for ``S``
    (m, k, 6), ``V`` (m, k) and ``prev`` (m, 6)."""
    ref = prev[:, None, :]
    cost = np.sum((_shifted(S, ref) - ref) ** 2 * _CHAIN_WEIGHTS, axis=2)
    return np.argmin(np.where(V, cost, np.inf), axis=1)


def _unwrap(q0: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """The chosen solutions (m, 6) shifted by ``_shifted``'s rule each against the previous
    result (the first against ``q0``): the same float operations, one set after another."""
    ref = q0.tolist()
    out = []
    for row in chosen.tolist():
        now = []
        for c, r in zip(row, ref, strict=True):
            s = r + (c - r + _PI) % _TWO_PI - _PI
            if abs(s) > JOINT_LIMIT_RAD:
                s = s - _TWO_PI if s > 0 else s + _TWO_PI
            now.append(s)
        out.append(now)
        ref = now
    return np.array(out).reshape(-1, 6)


def _nearest_each(S: np.ndarray, V: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """The chain of nearest valid solutions (m, 6) through ``S`` (m, k, 6), ``V`` (m, k) from
    ``q0``, one set at a time (every set has a valid solution)."""
    out = np.empty((len(S), 6))
    ref = np.asarray(q0, dtype=float)
    for i in range(len(S)):
        cand = S[i][V[i]]
        shifted = ref + (cand - ref + np.pi) % (2 * np.pi) - np.pi
        over = np.abs(shifted) > JOINT_LIMIT_RAD
        shifted = np.where(over, shifted - np.sign(shifted) * 2 * np.pi, shifted)
        ref = out[i] = shifted[
            int(np.argmin(np.sum((shifted - ref) ** 2 * _CHAIN_WEIGHTS, axis=1)))
        ]
    return out
