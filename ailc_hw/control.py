"""Controller (3) of Polushin & Tayebi (2005), and nothing else."""

from __future__ import annotations

import numpy as np
from numba import njit


def torque(qbar, nu, theta, kp, kd, sigma):
    """Eq. (3): tau = K_P qbar + K_D nu + theta (nu + nu / max(sigma, |nu|)).

    qbar, nu: (n,) measured position error and velocity-error estimate; theta: the learned scalar
    at this instant; kp, kd: scalars (K = k I), (n,) diagonals or (n, n) matrices; sigma > 0.
    |nu| is the Euclidean norm of the whole vector: one theta drives all joints.
    """
    qbar = np.asarray(qbar, float)
    nu = np.asarray(nu, float)

    def gain(k, v):
        k = np.asarray(k, float)
        return k @ v if k.ndim == 2 else k * v

    robust = nu + nu / max(sigma, float(np.linalg.norm(nu)))
    return gain(kp, qbar) + gain(kd, nu) + theta * robust


@njit(cache=True)
def torque_into(qbar, nu, theta, kp, kd, sigma, out):
    """Eq. (3) with diagonal gains (kp, kd: (n,)), allocation-free, for the control cycle."""
    n = qbar.shape[0]
    s = 0.0
    for j in range(n):
        s += nu[j] * nu[j]
    norm = np.sqrt(s)
    den = sigma if sigma > norm else norm
    for j in range(n):
        out[j] = kp[j] * qbar[j] + kd[j] * nu[j] + theta * (nu[j] + nu[j] / den)
