"""Scalar, allocation-free rigid-body kernels for a serial arm with revolute joints (standard DH).

Every kernel takes the robot packed into one flat float64 vector ``P`` (layout below, built by
:func:`pack_params`) and one flat scratch vector ``S`` (:func:`make_scratch`), so that a call from
Python unboxes few arguments and nothing is allocated inside: array views of ``P`` and ``S`` live on
the stack. Everything is computed in the base (mounting-plate) frame: joint ``i`` (0-based) turns
about ``z_i`` through ``o_i`` of DH frame ``i`` and moves links ``i..n-1``; link ``i`` is attached to
DH frame ``i + 1``.

Layout of ``P`` for ``n`` joints:
    dh[n, 5] (d, a, cos alpha, sin alpha, offset) | mass[n] | com[n, 3] (in link frame) |
    inertia[n, 3, 3] (about the COM, link frame) | armature[n] | gravity[3] (base frame, m/s^2)
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.lib.stride_tricks import as_strided

N_JOINTS = 6


def param_size(n: int = N_JOINTS) -> int:
    return 5 * n + n + 3 * n + 9 * n + n + 3


def pack_params(dh, mass, com, inertia, armature, gravity) -> np.ndarray:
    """Pack the robot description into the flat vector the kernels read."""
    n = len(mass)
    dh = np.asarray(dh, float).reshape(n, 4)
    dh5 = np.column_stack([dh[:, 0], dh[:, 1], np.cos(dh[:, 2]), np.sin(dh[:, 2]), dh[:, 3]])
    parts = [
        dh5.reshape(n * 5),
        np.asarray(mass, float).reshape(n),
        np.asarray(com, float).reshape(n * 3),
        np.asarray(inertia, float).reshape(n * 9),
        np.asarray(armature, float).reshape(n),
        np.asarray(gravity, float).reshape(3),
    ]
    return np.ascontiguousarray(np.concatenate(parts))


def scratch_size(n: int = N_JOINTS) -> int:
    # R[n+1,3,3] o[n+1,3] c[n,3] Iw[n,3,3] w[n+1,3] wd[n+1,3] a[n+1,3] f[n+1,3] m[n+1,3]
    # Jc[n,3,3] hc[n,3] mc[n] Mat[n,n] bias[n] y[n]
    return (
        9 * (n + 1) + 3 * (n + 1) + 3 * n + 9 * n + 5 * 3 * (n + 1)
        + 9 * n + 3 * n + n + n * n + 2 * n
    )


def make_scratch(n: int = N_JOINTS) -> np.ndarray:
    return np.zeros(scratch_size(n))


@njit(cache=True, inline="always")
def _mat(a, start, rows, cols):
    """rows x cols C-ordered view of a[start:]. as_strided, not reshape: numba's reshape calls a
    C helper (~20 ns a view, ~0.6 us a kernel call for the ~15 views here); this builds a struct."""
    w = a.itemsize
    return as_strided(a[start:], shape=(rows, cols), strides=(cols * w, w))


@njit(cache=True, inline="always")
def _mat3(a, start, depth, rows, cols):
    """depth x rows x cols C-ordered view of a[start:] (as _mat)."""
    w = a.itemsize
    return as_strided(a[start:], shape=(depth, rows, cols), strides=(rows * cols * w, cols * w, w))


@njit(cache=True, inline="always")
def _unpack(P, n):
    k = 0
    dh = _mat(P, k, n, 5)
    k += 5 * n
    mass = P[k:k + n]
    k += n
    com = _mat(P, k, n, 3)
    k += 3 * n
    inertia = _mat3(P, k, n, 3, 3)
    k += 9 * n
    armature = P[k:k + n]
    k += n
    gravity = P[k:k + 3]
    return dh, mass, com, inertia, armature, gravity


@njit(cache=True, inline="always")
def _frames_views(S, n):
    k = 0
    R = _mat3(S, k, n + 1, 3, 3)
    k += 9 * (n + 1)
    o = _mat(S, k, n + 1, 3)
    return R, o


@njit(cache=True, inline="always")
def _dyn_views(S, n):
    k = 9 * (n + 1) + 3 * (n + 1)
    c = _mat(S, k, n, 3)
    k += 3 * n
    Iw = _mat3(S, k, n, 3, 3)
    k += 9 * n
    w = _mat(S, k, n + 1, 3)
    k += 3 * (n + 1)
    wd = _mat(S, k, n + 1, 3)
    k += 3 * (n + 1)
    a = _mat(S, k, n + 1, 3)
    k += 3 * (n + 1)
    f = _mat(S, k, n + 1, 3)
    k += 3 * (n + 1)
    m = _mat(S, k, n + 1, 3)
    k += 3 * (n + 1)
    Jc = _mat3(S, k, n, 3, 3)
    k += 9 * n
    hc = _mat(S, k, n, 3)
    k += 3 * n
    mc = S[k:k + n]
    k += n
    Mat = _mat(S, k, n, n)
    k += n * n
    bias = S[k:k + n]
    k += n
    y = S[k:k + n]
    return c, Iw, w, wd, a, f, m, Jc, hc, mc, Mat, bias, y


@njit(cache=True)
def frames(P, n, q, S):
    """Base-frame rotation R[i] and origin o[i] of DH frames 0..n (frame 0 = base) into S."""
    dh, _, _, _, _, _ = _unpack(P, n)
    R, o = _frames_views(S, n)
    for r in range(3):
        for s in range(3):
            R[0, r, s] = 1.0 if r == s else 0.0
        o[0, r] = 0.0
    for i in range(n):
        d, a_len, ca, sa = dh[i, 0], dh[i, 1], dh[i, 2], dh[i, 3]
        th = q[i] + dh[i, 4]
        ct, st = np.cos(th), np.sin(th)
        # local A = Tz(d) Rz(th) Tx(a) Rx(alpha)
        A00, A01, A02 = ct, -st * ca, st * sa
        A10, A11, A12 = st, ct * ca, -ct * sa
        A20, A21, A22 = 0.0, sa, ca
        px, py, pz = a_len * ct, a_len * st, d
        for r in range(3):
            r0, r1, r2 = R[i, r, 0], R[i, r, 1], R[i, r, 2]
            R[i + 1, r, 0] = r0 * A00 + r1 * A10 + r2 * A20
            R[i + 1, r, 1] = r0 * A01 + r1 * A11 + r2 * A21
            R[i + 1, r, 2] = r0 * A02 + r1 * A12 + r2 * A22
            o[i + 1, r] = o[i, r] + r0 * px + r1 * py + r2 * pz


@njit(cache=True)
def jacobian_into(P, n, q, S, J):
    """Geometric Jacobian of the flange (rows: linear velocity, angular velocity), base frame."""
    frames(P, n, q, S)
    R, o = _frames_views(S, n)
    for j in range(n):
        zx, zy, zz = R[j, 0, 2], R[j, 1, 2], R[j, 2, 2]
        dx, dy, dz = o[n, 0] - o[j, 0], o[n, 1] - o[j, 1], o[n, 2] - o[j, 2]
        J[0, j] = zy * dz - zz * dy
        J[1, j] = zz * dx - zx * dz
        J[2, j] = zx * dy - zy * dx
        J[3, j] = zx
        J[4, j] = zy
        J[5, j] = zz


@njit(cache=True)
def jacobian_dot_qd_into(P, n, q, qd, S, out):
    """Jdot(q, qd) qd of the flange: the spatial acceleration at qdd = 0 (rows: linear, angular)."""
    frames(P, n, q, S)
    R, o = _frames_views(S, n)
    # angular velocity and (qdd = 0) accelerations of frame j, accumulated outward
    wx = wy = wz = 0.0
    ax = ay = az = 0.0  # linear acceleration of o_j at qdd = 0
    alx = aly = alz = 0.0  # angular acceleration at qdd = 0
    for j in range(n):
        zx, zy, zz = R[j, 0, 2], R[j, 1, 2], R[j, 2, 2]
        # joint j adds angular rate; its axis turns with w_j (before the joint)
        alx += (wy * zz - wz * zy) * qd[j]
        aly += (wz * zx - wx * zz) * qd[j]
        alz += (wx * zy - wy * zx) * qd[j]
        wx += zx * qd[j]
        wy += zy * qd[j]
        wz += zz * qd[j]
        # move from o_j to o_{j+1} on link j: a += al x r + w x (w x r), v += w x r
        rx, ry, rz = o[j + 1, 0] - o[j, 0], o[j + 1, 1] - o[j, 1], o[j + 1, 2] - o[j, 2]
        wrx, wry, wrz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        ax += (aly * rz - alz * ry) + (wy * wrz - wz * wry)
        ay += (alz * rx - alx * rz) + (wz * wrx - wx * wrz)
        az += (alx * ry - aly * rx) + (wx * wry - wy * wrx)
    out[0], out[1], out[2] = ax, ay, az
    out[3], out[4], out[5] = alx, aly, alz


@njit(cache=True)
def _link_world_inertia(P, n, S):
    """COM positions c[i] and inertia tensors Iw[i] = R I R^T of every link in the base frame."""
    _, _, com, inertia, _, _ = _unpack(P, n)
    R, o = _frames_views(S, n)
    c, Iw, _, _, _, _, _, _, _, _, _, _, _ = _dyn_views(S, n)
    for i in range(n):
        Ri = R[i + 1]
        for r in range(3):
            c[i, r] = o[i + 1, r] + Ri[r, 0] * com[i, 0] + Ri[r, 1] * com[i, 1] + Ri[r, 2] * com[i, 2]
        # Iw = R I R^T: T = I R^T once, then the upper triangle of R T (Iw is symmetric)
        I = inertia[i]
        t00 = I[0, 0] * Ri[0, 0] + I[0, 1] * Ri[0, 1] + I[0, 2] * Ri[0, 2]
        t10 = I[1, 0] * Ri[0, 0] + I[1, 1] * Ri[0, 1] + I[1, 2] * Ri[0, 2]
        t20 = I[2, 0] * Ri[0, 0] + I[2, 1] * Ri[0, 1] + I[2, 2] * Ri[0, 2]
        t01 = I[0, 0] * Ri[1, 0] + I[0, 1] * Ri[1, 1] + I[0, 2] * Ri[1, 2]
        t11 = I[1, 0] * Ri[1, 0] + I[1, 1] * Ri[1, 1] + I[1, 2] * Ri[1, 2]
        t21 = I[2, 0] * Ri[1, 0] + I[2, 1] * Ri[1, 1] + I[2, 2] * Ri[1, 2]
        t02 = I[0, 0] * Ri[2, 0] + I[0, 1] * Ri[2, 1] + I[0, 2] * Ri[2, 2]
        t12 = I[1, 0] * Ri[2, 0] + I[1, 1] * Ri[2, 1] + I[1, 2] * Ri[2, 2]
        t22 = I[2, 0] * Ri[2, 0] + I[2, 1] * Ri[2, 1] + I[2, 2] * Ri[2, 2]
        for r in range(3):
            r0, r1, r2 = Ri[r, 0], Ri[r, 1], Ri[r, 2]
            if r == 0:
                Iw[i, 0, 0] = r0 * t00 + r1 * t10 + r2 * t20
            if r <= 1:
                Iw[i, r, 1] = r0 * t01 + r1 * t11 + r2 * t21
            Iw[i, r, 2] = r0 * t02 + r1 * t12 + r2 * t22
        Iw[i, 1, 0] = Iw[i, 0, 1]
        Iw[i, 2, 0] = Iw[i, 0, 2]
        Iw[i, 2, 1] = Iw[i, 1, 2]


@njit(cache=True)
def _rnea_prepared(P, n, qd, qdd, gscale, S, tau):
    """Newton-Euler recursion in the base frame; frames and link inertias already in S."""
    _, mass, _, _, armature, gravity = _unpack(P, n)
    R, o = _frames_views(S, n)
    c, Iw, w, wd, a, f, m, _, _, _, _, _, _ = _dyn_views(S, n)
    for r in range(3):
        w[0, r] = 0.0
        wd[0, r] = 0.0
        a[0, r] = -gravity[r] * gscale  # base accelerates upward: gravity as an inertial force
    for i in range(n):
        zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        w0x, w0y, w0z = w[i, 0], w[i, 1], w[i, 2]
        w[i + 1, 0] = w0x + zx * qd[i]
        w[i + 1, 1] = w0y + zy * qd[i]
        w[i + 1, 2] = w0z + zz * qd[i]
        wd[i + 1, 0] = wd[i, 0] + zx * qdd[i] + (w0y * zz - w0z * zy) * qd[i]
        wd[i + 1, 1] = wd[i, 1] + zy * qdd[i] + (w0z * zx - w0x * zz) * qd[i]
        wd[i + 1, 2] = wd[i, 2] + zz * qdd[i] + (w0x * zy - w0y * zx) * qd[i]
        wx, wy, wz = w[i + 1, 0], w[i + 1, 1], w[i + 1, 2]
        ux, uy, uz = wd[i + 1, 0], wd[i + 1, 1], wd[i + 1, 2]
        rx, ry, rz = o[i + 1, 0] - o[i, 0], o[i + 1, 1] - o[i, 1], o[i + 1, 2] - o[i, 2]
        wrx, wry, wrz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        a[i + 1, 0] = a[i, 0] + (uy * rz - uz * ry) + (wy * wrz - wz * wry)
        a[i + 1, 1] = a[i, 1] + (uz * rx - ux * rz) + (wz * wrx - wx * wrz)
        a[i + 1, 2] = a[i, 2] + (ux * ry - uy * rx) + (wx * wry - wy * wrx)
    for r in range(3):
        f[n, r] = 0.0
        m[n, r] = 0.0
    for i in range(n - 1, -1, -1):
        wx, wy, wz = w[i + 1, 0], w[i + 1, 1], w[i + 1, 2]
        ux, uy, uz = wd[i + 1, 0], wd[i + 1, 1], wd[i + 1, 2]
        # acceleration of the COM, from the acceleration of o_{i+1}
        sx, sy, sz = c[i, 0] - o[i + 1, 0], c[i, 1] - o[i + 1, 1], c[i, 2] - o[i + 1, 2]
        wsx, wsy, wsz = wy * sz - wz * sy, wz * sx - wx * sz, wx * sy - wy * sx
        acx = a[i + 1, 0] + (uy * sz - uz * sy) + (wy * wsz - wz * wsy)
        acy = a[i + 1, 1] + (uz * sx - ux * sz) + (wz * wsx - wx * wsz)
        acz = a[i + 1, 2] + (ux * sy - uy * sx) + (wx * wsy - wy * wsx)
        Fx, Fy, Fz = mass[i] * acx, mass[i] * acy, mass[i] * acz
        I = Iw[i]
        Iwx = I[0, 0] * wx + I[0, 1] * wy + I[0, 2] * wz
        Iwy = I[1, 0] * wx + I[1, 1] * wy + I[1, 2] * wz
        Iwz = I[2, 0] * wx + I[2, 1] * wy + I[2, 2] * wz
        Nx = I[0, 0] * ux + I[0, 1] * uy + I[0, 2] * uz + (wy * Iwz - wz * Iwy)
        Ny = I[1, 0] * ux + I[1, 1] * uy + I[1, 2] * uz + (wz * Iwx - wx * Iwz)
        Nz = I[2, 0] * ux + I[2, 1] * uy + I[2, 2] * uz + (wx * Iwy - wy * Iwx)
        # force and moment about o_i exerted on link i by link i-1
        fox, foy, foz = f[i + 1, 0], f[i + 1, 1], f[i + 1, 2]
        rx, ry, rz = o[i + 1, 0] - o[i, 0], o[i + 1, 1] - o[i, 1], o[i + 1, 2] - o[i, 2]
        px, py, pz = c[i, 0] - o[i, 0], c[i, 1] - o[i, 1], c[i, 2] - o[i, 2]
        f[i, 0] = fox + Fx
        f[i, 1] = foy + Fy
        f[i, 2] = foz + Fz
        m[i, 0] = m[i + 1, 0] + (ry * foz - rz * foy) + (py * Fz - pz * Fy) + Nx
        m[i, 1] = m[i + 1, 1] + (rz * fox - rx * foz) + (pz * Fx - px * Fz) + Ny
        m[i, 2] = m[i + 1, 2] + (rx * foy - ry * fox) + (px * Fy - py * Fx) + Nz
        tau[i] = R[i, 0, 2] * m[i, 0] + R[i, 1, 2] * m[i, 1] + R[i, 2, 2] * m[i, 2] + armature[i] * qdd[i]


@njit(cache=True)
def rnea(P, n, q, qd, qdd, gscale, S, tau):
    """Inverse dynamics tau = M(q) qdd + C(q, qd) qd + gscale * G(q) (armature included)."""
    frames(P, n, q, S)
    _link_world_inertia(P, n, S)
    _rnea_prepared(P, n, qd, qdd, gscale, S, tau)


@njit(cache=True)
def _crba_prepared(P, n, S, M):
    """Composite-rigid-body mass matrix in the base frame; frames and link inertias already in S."""
    _, mass, _, _, armature, _ = _unpack(P, n)
    R, o = _frames_views(S, n)
    c, Iw, _, _, _, _, _, Jc, hc, mc, _, _, _ = _dyn_views(S, n)
    # composite of links j..n-1: mass mc, first moment hc, inertia Jc about the base origin
    for j in range(n - 1, -1, -1):
        cx, cy, cz = c[j, 0], c[j, 1], c[j, 2]
        mj = mass[j]
        cc = cx * cx + cy * cy + cz * cz
        for r in range(3):
            for s in range(3):
                par = mj * ((cc if r == s else 0.0) - c[j, r] * c[j, s])
                Jc[j, r, s] = Iw[j, r, s] + par + (Jc[j + 1, r, s] if j + 1 < n else 0.0)
            hc[j, r] = mj * c[j, r] + (hc[j + 1, r] if j + 1 < n else 0.0)
        mc[j] = mj + (mc[j + 1] if j + 1 < n else 0.0)
    for j in range(n):
        # unit rate of joint j: omega = z_j, velocity of the base origin v0 = o_j x z_j
        zx, zy, zz = R[j, 0, 2], R[j, 1, 2], R[j, 2, 2]
        ox, oy, oz = o[j, 0], o[j, 1], o[j, 2]
        v0x, v0y, v0z = oy * zz - oz * zy, oz * zx - ox * zz, ox * zy - oy * zx
        hx, hy, hz = hc[j, 0], hc[j, 1], hc[j, 2]
        # momentum of the composite: L = m v0 + omega x h ; H (about base origin) = J omega + h x v0
        Lx = mc[j] * v0x + (zy * hz - zz * hy)
        Ly = mc[j] * v0y + (zz * hx - zx * hz)
        Lz = mc[j] * v0z + (zx * hy - zy * hx)
        Hx = Jc[j, 0, 0] * zx + Jc[j, 0, 1] * zy + Jc[j, 0, 2] * zz + (hy * v0z - hz * v0y)
        Hy = Jc[j, 1, 0] * zx + Jc[j, 1, 1] * zy + Jc[j, 1, 2] * zz + (hz * v0x - hx * v0z)
        Hz = Jc[j, 2, 0] * zx + Jc[j, 2, 1] * zy + Jc[j, 2, 2] * zz + (hx * v0y - hy * v0x)
        for i in range(j + 1):
            # generalized force on joint i: its axis . (H - o_i x L)
            px, py, pz = o[i, 0], o[i, 1], o[i, 2]
            mx = Hx - (py * Lz - pz * Ly)
            my = Hy - (pz * Lx - px * Lz)
            mz = Hz - (px * Ly - py * Lx)
            val = R[i, 0, 2] * mx + R[i, 1, 2] * my + R[i, 2, 2] * mz
            M[i, j] = val
            M[j, i] = val
        M[j, j] += armature[j]


@njit(cache=True)
def mass_matrix_into(P, n, q, S, M):
    frames(P, n, q, S)
    _link_world_inertia(P, n, S)
    _crba_prepared(P, n, S, M)


@njit(cache=True)
def _cholesky_solve(A, b, y, x, n):
    """Solve A x = b for symmetric positive definite A; A is overwritten by its Cholesky factor."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        ljj = np.sqrt(s)
        A[j, j] = ljj
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= A[i, k] * A[j, k]
            A[i, j] = t / ljj
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= A[i, k] * y[k]
        y[i] = t / A[i, i]
    for i in range(n - 1, -1, -1):
        t = y[i]
        for k in range(i + 1, n):
            t -= A[k, i] * x[k]
        x[i] = t / A[i, i]


@njit(cache=True)
def forward_dynamics_into(P, n, q, qd, tau, S, qdd):
    """qdd = M(q)^-1 (tau - C(q, qd) qd - G(q)), rigid body plus armature, no friction."""
    frames(P, n, q, S)
    _link_world_inertia(P, n, S)
    _, _, _, _, _, _, _, _, _, _, Mat, bias, y = _dyn_views(S, n)
    for i in range(n):
        qdd[i] = 0.0
    _rnea_prepared(P, n, qd, qdd, 1.0, S, bias)
    _crba_prepared(P, n, S, Mat)
    for i in range(n):
        bias[i] = tau[i] - bias[i]
    _cholesky_solve(Mat, bias, y, qdd, n)


@njit(cache=True)
def coriolis_into(P, n, q, qd, S, work, C):
    """Coriolis matrix from Christoffel symbols, column by column.

    With h(x, y) the symmetric bilinear velocity term (h(qd, qd) = C qd), the Christoffel matrix is
    C(q, qd) y = h(qd, y); polarisation h(x, y) = (h(x+y, x+y) - h(x-y, x-y)) / 4 makes each column
    exact from two gravity-free, acceleration-free Newton-Euler passes.
    """
    frames(P, n, q, S)
    _link_world_inertia(P, n, S)
    zero = work[0:n]
    v = work[n:2 * n]
    tp = work[2 * n:3 * n]
    tm = work[3 * n:4 * n]
    for i in range(n):
        zero[i] = 0.0
    for j in range(n):
        for i in range(n):
            v[i] = qd[i]
        v[j] += 1.0
        _rnea_prepared(P, n, v, zero, 0.0, S, tp)
        v[j] -= 2.0
        _rnea_prepared(P, n, v, zero, 0.0, S, tm)
        for i in range(n):
            C[i, j] = 0.25 * (tp[i] - tm[i])


@njit(cache=True)
def potential_energy(P, n, q, S):
    _, mass, _, _, _, gravity = _unpack(P, n)
    frames(P, n, q, S)
    _link_world_inertia(P, n, S)
    c, _, _, _, _, _, _, _, _, _, _, _, _ = _dyn_views(S, n)
    e = 0.0
    for i in range(n):
        e -= mass[i] * (gravity[0] * c[i, 0] + gravity[1] * c[i, 1] + gravity[2] * c[i, 2])
    return e
