"""Velocity-error estimates: the dirty derivative (13)-(14) on-line for nu, and off-line
estimators for w (Remark 2)."""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.signal import savgol_filter


@njit(cache=True)
def dirty_derivative_step(state, u, decay, rho, out):
    """One sample of T_f(s) = rho s / (s + rho), eq. (13), exact under a zero-order-hold input.

    Realisation x' = rho (u - x), y = rho (u - x); over one period dt with u held,
    x <- e^{-rho dt} x + (1 - e^{-rho dt}) u. decay = e^{-rho dt}."""
    for j in range(u.shape[0]):
        out[j] = rho * (u[j] - state[j])
        state[j] = decay * state[j] + (1.0 - decay) * u[j]


class DirtyDerivative:
    """On-line filter (13)-(14) for n channels. reset() gives the zero initial state of the paper;
    reset(u0) seeds the state so that the first output is zero for input u0 (no jump when a trial
    starts off the reference)."""

    def __init__(self, rho: float, dt: float, n: int):
        if rho <= 0 or dt <= 0:
            raise ValueError("rho and dt must be positive")
        self.rho = float(rho)
        self.dt = float(dt)
        self.decay = float(np.exp(-rho * dt))
        self.state = np.zeros(n)
        self._out = np.zeros(n)

    def reset(self, initial_input=None) -> None:
        if initial_input is None:
            self.state[:] = 0.0
        else:
            self.state[:] = initial_input

    def step(self, x) -> np.ndarray:
        """Filter one sample; returns the estimate (a view reused by the next call)."""
        dirty_derivative_step(self.state, np.asarray(x, float), self.decay, self.rho, self._out)
        return self._out


@njit(cache=True)
def _filter_record(record, decay, rho, out):
    state = np.zeros(record.shape[1])
    for i in range(record.shape[0]):
        dirty_derivative_step(state, record[i], decay, rho, out[i])


def dirty_derivative_offline(record: np.ndarray, rho: float, dt: float) -> np.ndarray:
    """The paper's w: the filter (13) with rho_w run over a whole trial's qbar, zero initial state."""
    record = np.ascontiguousarray(record, float)
    out = np.empty_like(record)
    _filter_record(record, float(np.exp(-rho * dt)), float(rho), out)
    return out


def smoother_derivative(record: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    """Zero-phase estimate of d/dt record: a Savitzky-Golay derivative (quadratic fit) over
    window_s, symmetric in time, so no lag (allowed off-line by Remark 2)."""
    win = max(5, int(round(window_s / dt)) | 1)
    win = min(win, record.shape[0] - (1 - record.shape[0] % 2))
    return savgol_filter(record, win, 2, deriv=1, delta=dt, axis=0, mode="interp")
