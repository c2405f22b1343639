"""Closed-form inverse kinematics of an elbow arm with a spherical wrist (the A465, the PUMA 560).

The structure it needs (standard DH, checked by :func:`has_spherical_wrist`): the shoulder axis z1
meets and is normal to z0 (a1 = 0, alpha1 = +-90 deg), q2 and q3 turn about parallel axes with no
lateral offsets (alpha2 = 0, d2 = d3 = a3 = 0, alpha3 = +-90 deg), and the last three axes meet in
the wrist centre (a4 = a5 = a6 = d5 = 0, alpha4 = +-90 deg = -alpha5). Then:

- the wrist centre is the flange minus d6 along z5;
- q1 puts the wrist centre in the arm plane (normal z1): two solutions, pi apart;
- |wrist centre - shoulder| depends on q3 alone, as A + B cos q3 + C sin q3: two elbows;
- q2 turns the elbow-to-wrist vector onto the target about z1;
- R3^T R6 Rx(alpha6)^T = Rz(theta4) Ry(-sin(alpha4) theta5) Rz(theta6): ZYZ Euler, two wrists.

Up to 8 solutions. The DH offsets and signs are not derived by hand: A, B, C, the arm plane and
q2's zero are read off the model's own forward kinematics, so the solver follows the DH table."""

from __future__ import annotations

import numpy as np


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def has_spherical_wrist(dh: np.ndarray, tol: float = 1e-9) -> bool:
    """The DH structure the closed form needs (rows d, a, alpha, offset)."""
    if dh.shape[0] != 6:
        return False
    d, a, alpha = dh[:, 0], dh[:, 1], dh[:, 2]
    zero = lambda *v: all(abs(x) < tol for x in v)  # noqa: E731
    right = lambda x: abs(abs(np.sin(x)) - 1.0) < tol  # noqa: E731
    return (zero(a[0], d[1], d[2], a[2], a[3], a[4], a[5], d[4], np.sin(alpha[1]))
            and right(alpha[0]) and right(alpha[2]) and right(alpha[3])
            and abs(np.sin(alpha[3]) + np.sin(alpha[4])) < tol)


class SphericalWristIK:
    """All closed-form solutions for one robot; the constants come from its forward kinematics."""

    def __init__(self, robot):
        self.robot = robot
        dh = robot.dh
        self.d6 = dh[5, 0]
        self.off = dh[:, 3]
        self.s4 = float(np.sign(np.sin(dh[3, 2])))
        self.rx6_t = _rx(dh[5, 2]).T
        z = np.zeros(6)
        F0 = robot.frames(z)
        self.o1 = F0[1][:3, 3].copy()
        # arm plane: its normal z1 turns with q1; z1 at q1 = 0 has azimuth phi
        z1 = F0[1][:3, 2]
        self.phi = float(np.arctan2(z1[1], z1[0]))
        # |o4 - o1|^2 = A + B cos q3 + C sin q3, read at q3 = 0, pi/2, pi
        r2 = [float(np.sum((robot.frames(np.array([0, 0, t, 0, 0, 0.0]))[4][:3, 3] - self.o1) ** 2))
              for t in (0.0, np.pi / 2, np.pi)]
        self.A = (r2[0] + r2[2]) / 2.0
        self.B = (r2[0] - r2[2]) / 2.0
        self.C = r2[1] - self.A

    def solutions(self, pose: np.ndarray, q_seed: np.ndarray) -> list[np.ndarray]:
        """Every solution that reproduces pose; at a singularity the seed fixes the free angle."""
        pose = np.asarray(pose, float)
        R6, p = pose[:3, :3], pose[:3, 3]
        pw = p - self.d6 * (R6 @ self.rx6_t[:, 2])  # minus d6 along z5 = R6 Rx(alpha6)^T e_z
        out = []
        horizontal = np.hypot(pw[0], pw[1])
        base = np.arctan2(pw[1], pw[0]) - self.phi
        q1s = [q_seed[0]] if horizontal < 1e-12 else [base + np.pi / 2, base - np.pi / 2]
        rho = np.hypot(self.B, self.C)
        cos_el = (float(np.sum((pw - self.o1) ** 2)) - self.A) / rho
        if abs(cos_el) > 1.0 + 1e-12:
            return out  # out of reach
        gamma = np.arctan2(self.C, self.B)
        el = np.arccos(np.clip(cos_el, -1.0, 1.0))
        for q1 in q1s:
            for q3 in (gamma + el, gamma - el):
                q = np.array([q1, 0.0, q3, 0.0, 0.0, 0.0])
                F = self.robot.frames(q)
                z1 = F[1][:3, 2]
                v0, vt = F[4][:3, 3] - self.o1, pw - self.o1
                q[1] = np.arctan2(z1 @ np.cross(v0, vt), v0 @ vt)
                R3 = self.robot.frames(q)[3][:3, :3]
                for wrist in self._wrists(R3.T @ R6 @ self.rx6_t, q_seed):
                    q[3:] = wrist
                    out.append(_wrap(q.copy()))
        return out

    def _wrists(self, N: np.ndarray, q_seed: np.ndarray):
        """theta4, theta5, theta6 of N = Rz(theta4) Ry(b) Rz(theta6), b = -s4 theta5 -> q4..q6."""
        sb_abs = np.hypot(N[0, 2], N[1, 2])
        off = self.off[3:]
        if sb_abs < 1e-9:  # wrist singular: only theta4 + theta6 (or their difference) is fixed
            a = q_seed[3] + off[0]
            b = 0.0 if N[2, 2] > 0 else np.pi
            c = np.arctan2(N[1, 0], N[0, 0]) - a if b == 0.0 else a - np.arctan2(-N[1, 0], -N[0, 0])
            yield np.array([a - off[0], -self.s4 * b - off[1], c - off[2]])
            return
        for sb in (sb_abs, -sb_abs):
            b = np.arctan2(sb, N[2, 2])
            a = np.arctan2(N[1, 2] / sb, N[0, 2] / sb)
            c = np.arctan2(N[2, 1] / sb, -N[2, 0] / sb)
            yield np.array([a - off[0], -self.s4 * b - off[1], c - off[2]])

    def nearest(self, pose: np.ndarray, q_seed: np.ndarray) -> np.ndarray | None:
        """The solution closest to the seed, unwrapped next to it (continuity along a path)."""
        q_seed = np.asarray(q_seed, float)
        best, best_d = None, np.inf
        for q in self.solutions(pose, q_seed):
            q = q_seed + _wrap(q - q_seed)
            d = float(np.max(np.abs(q - q_seed)))
            if d < best_d:
                best, best_d = q, d
        return best
