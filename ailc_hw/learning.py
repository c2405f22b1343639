"""Learning laws (4)-(9) of Polushin & Tayebi (2005): L1, L2, the window sup, the switching rule.

All functions work on the sample grid t_i = i dt, i = 0..N, of one trial; theta and W are (N+1,).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d

L1, L2 = "L1", "L2"


def w_measure(w: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. (6): W(s) = |w(s)|^2 + |w(s)|^2 / max(sigma, |w(s)|), per sample of w (N+1, n)."""
    norm = np.linalg.norm(np.atleast_2d(w), axis=1)
    sq = norm * norm
    return sq + sq / np.maximum(sigma, norm)


def window_steps(tau: float, dt: float) -> int:
    steps = tau / dt
    if abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"window {tau} s is not a whole number of periods of {dt} s")
    return int(round(steps))


def window_sup(W: np.ndarray, back: int, forward: int) -> np.ndarray:
    """sup of W over [t_i - back dt, t_i + forward dt] intersected with [0, T], exact on the grid.

    A sliding maximum (scipy's O(N) van Herk / Gil-Werman filter). Padding with the edge values is
    exact for the clipped window: an edge sample lies in every window that reaches past it."""
    size = back + forward + 1
    return maximum_filter1d(np.asarray(W, float), size=size, origin=back - size // 2,
                            mode="nearest")


def l1(theta_prev, w, dt, gamma, sigma, theta_star, tau_b, tau_f) -> np.ndarray:
    """Eq. (4), L1: theta_k = max(theta_{k-1}, min(theta_{k-1}, theta*) + gamma sup_window W_{k-1})."""
    sup = window_sup(w_measure(w, sigma), window_steps(tau_b, dt), window_steps(tau_f, dt))
    theta_prev = np.asarray(theta_prev, float)
    return np.maximum(theta_prev, np.minimum(theta_prev, theta_star) + gamma * sup)


def l1_cases(theta_prev, sup_window_W, gamma, theta_star) -> np.ndarray:
    """Eq. (4) in the three-case form of Remark 1 (given the window sup of W)."""
    theta_prev = np.asarray(theta_prev, float)
    step = gamma * np.asarray(sup_window_W, float)
    out = np.empty_like(theta_prev)
    case_i = theta_prev <= theta_star
    case_iii = theta_prev >= theta_star + step
    case_ii = ~case_i & ~case_iii
    out[case_i] = theta_prev[case_i] + step[case_i]
    out[case_ii] = theta_star + step[case_ii]
    out[case_iii] = theta_prev[case_iii]
    return out


def l2(theta_prev) -> np.ndarray:
    """Eq. (5), L2: learning frozen, theta_k = theta_{k-1}."""
    return np.array(theta_prev, float, copy=True)


def choose_law(sup_w_history, v0: float) -> str:
    """Eq. (9): C_k = L1 while min_{j<k} sup_t |w_j(t)| > v0 / 2, else L2.

    sup_w_history holds sup_t |w_j(t)| for j = 0..k-1."""
    if len(sup_w_history) == 0:
        raise ValueError("rule (9) needs at least one finished trial")
    return L1 if min(sup_w_history) > v0 / 2.0 else L2


def sup_norm(w: np.ndarray) -> float:
    """sup_t |w(t)|, the Euclidean norm per sample, as used by (9)."""
    return float(np.max(np.linalg.norm(np.atleast_2d(w), axis=1)))
