"""The analytic plant (1): rigid body + armature + friction + back-EMF damping + d(t), fixed-step RK4.

    M(q) q'' + C(q, q') q' + G(q) = sat(tau) + d(t) - B q' - F_c tanh(q' / eps) - B_emf q'

One call of :func:`step` advances the state by one control period with the torque held (ZOH),
in ``substeps`` RK4 steps, without allocating.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ailc_hw.robot import kernels as K

DIST_NONE, DIST_CONSTANT, DIST_SINUSOID = 0, 1, 2


def pack_plant(viscous, coulomb, smoothing, emf_damping, tau_max, dist_kind, dist_amp, dist_freq):
    """Flat vector F of the plant's non-rigid-body terms, read by the kernels."""
    n = len(viscous)
    F = np.zeros(5 * n + 3)
    F[0:n] = viscous
    F[n:2 * n] = coulomb
    F[2 * n:3 * n] = emf_damping
    F[3 * n:4 * n] = tau_max
    F[4 * n:5 * n] = dist_amp
    F[5 * n] = smoothing
    F[5 * n + 1] = dist_kind
    F[5 * n + 2] = dist_freq
    return F


def work_size(n: int) -> int:
    return 6 * 2 * n + 2 * n


@njit(cache=True)
def disturbance(F, n, t, i):
    kind = F[5 * n + 1]
    if kind == DIST_CONSTANT:
        return F[4 * n + i]
    if kind == DIST_SINUSOID:
        return F[4 * n + i] * np.sin(2.0 * np.pi * F[5 * n + 2] * t)
    return 0.0


@njit(cache=True)
def _derivative(P, F, n, x, tau_sat, ext, t, S, tau_net, dx):
    eps = F[5 * n]
    for i in range(n):
        v = x[n + i]
        tau_net[i] = (tau_sat[i] + ext[i] + disturbance(F, n, t, i) - F[i] * v
                      - F[n + i] * np.tanh(v / eps) - F[2 * n + i] * v)
        dx[i] = v
    K.forward_dynamics_into(P, n, x[:n], x[n:], tau_net, S, dx[n:])


@njit(cache=True)
def step(P, F, n, S, W, x, tau_cmd, ext, t, dt, substeps):
    """Advance x = (q, q') from t by dt under the saturated torque tau_cmd held constant, plus an
    external joint torque ext (a push, not through the amplifier).

    Returns the number of joints whose command was saturated, or -1 (state untouched) when a
    command is not finite."""
    m = 2 * n
    k1 = W[0:m]
    k2 = W[m:2 * m]
    k3 = W[2 * m:3 * m]
    k4 = W[3 * m:4 * m]
    xt = W[4 * m:5 * m]
    x0 = W[5 * m:6 * m]
    tau_sat = W[6 * m:6 * m + n]
    tau_net = W[6 * m + n:6 * m + 2 * n]
    clamped = 0
    for i in range(n):
        lim = F[3 * n + i]
        v = tau_cmd[i]
        if not np.isfinite(v):
            return -1
        if v > lim:
            v = lim
            clamped += 1
        elif v < -lim:
            v = -lim
            clamped += 1
        tau_sat[i] = v
    h = dt / substeps
    for s in range(substeps):
        ts = t + s * h
        for j in range(m):
            x0[j] = x[j]
        _derivative(P, F, n, x0, tau_sat, ext, ts, S, tau_net, k1)
        for j in range(m):
            xt[j] = x0[j] + 0.5 * h * k1[j]
        _derivative(P, F, n, xt, tau_sat, ext, ts + 0.5 * h, S, tau_net, k2)
        for j in range(m):
            xt[j] = x0[j] + 0.5 * h * k2[j]
        _derivative(P, F, n, xt, tau_sat, ext, ts + 0.5 * h, S, tau_net, k3)
        for j in range(m):
            xt[j] = x0[j] + h * k3[j]
        _derivative(P, F, n, xt, tau_sat, ext, ts + h, S, tau_net, k4)
        for j in range(m):
            x[j] = x0[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return clamped


@njit(cache=True)
def measure(x, n, counts_per_rev, direction, quantise, noise, row, q_out, counts_out):
    """Encoder model: counts = round(direction * q * cpr / 2 pi); q_out from the counts, plus the
    noise of this cycle (noise[row], the last row past the end)."""
    r = min(row, noise.shape[0] - 1)
    for i in range(n):
        scale = counts_per_rev[i] / (2.0 * np.pi)
        c = np.rint(direction[i] * x[i] * scale)
        counts_out[i] = np.int64(c)
        q = direction[i] * c / scale if quantise else x[i]
        q_out[i] = q + noise[r, i]
