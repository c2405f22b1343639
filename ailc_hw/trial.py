"""One trial's control cycle: qbar (2) -> nu (13)-(14) -> tau (3), in controller units, into
preallocated records. The cycle is one compiled call: no allocation, no logging, no I/O."""

from __future__ import annotations

import numpy as np
from numba import njit

from .control import torque_into
from .estimators import dirty_derivative_step, filter_coefficients
from .units import ControllerUnits


@njit(cache=True)
def control_cycle(i, q, q_d, pos_scale, torque_scale, filt, fa, fc, rho, kp, kd, sigma, theta,
                  q_log, qbar_log, nu_log, tau_log, tau_out):
    """Cycle i: measured error (2) in controller units, nu by (13)-(14), tau by (3) -> joint N m."""
    n = q.shape[0]
    qbar = qbar_log[i]
    nu = nu_log[i]
    for j in range(n):
        q_log[i, j] = q[j]
        qbar[j] = (q_d[i, j] - q[j]) * pos_scale[j]
    dirty_derivative_step(filt, qbar, fa, fc, rho, i == 0, nu)
    u = tau_log[i]
    torque_into(qbar, nu, theta[i], kp, kd, sigma, u)
    for j in range(n):
        u[j] *= torque_scale[j]
        tau_out[j] = u[j]
    return 0


class TrialController:
    """Buffers and gains of the trial cycle; reused across trials (allocated once per set)."""

    def __init__(self, q_d: np.ndarray, units: ControllerUnits, kp: float, kd: float,
                 sigma: float, rho_nu: float, dt: float):
        self.q_d = np.ascontiguousarray(q_d)
        slots, n = q_d.shape
        self.slots = slots
        self.units = units
        self.kp = np.full(n, float(kp))
        self.kd = np.full(n, float(kd))
        self.sigma = float(sigma)
        self.rho = float(rho_nu)
        self.fa, self.fc = filter_coefficients(rho_nu, dt)
        self.filt = np.zeros(2 * n)
        self.theta = np.zeros(slots)
        self.q_log = np.zeros((slots, n))
        self.qbar_log = np.zeros((slots, n))
        self.nu_log = np.zeros((slots, n))
        self.tau_log = np.zeros((slots, n))
        self._ps = np.ascontiguousarray(units.position_scale, float)
        self._ts = np.ascontiguousarray(units.torque_scale, float)

    def begin(self, theta: np.ndarray, q0: np.ndarray) -> None:
        """Arm a trial: theta_k on the grid, records cleared, filter at the zero initial state of
        (14) (nu(0) = 0 for an exact start, where qbar(0) = 0)."""
        self.theta[:] = theta
        for a in (self.q_log, self.qbar_log, self.nu_log, self.tau_log):
            a[:] = 0.0
        self.filt[:] = 0.0

    def cycle(self, i: int, q: np.ndarray, tau: np.ndarray) -> int:
        return control_cycle(i, q, self.q_d, self._ps, self._ts, self.filt, self.fa, self.fc, self.rho,
                             self.kp, self.kd, self.sigma, self.theta, self.q_log, self.qbar_log,
                             self.nu_log, self.tau_log, tau)


def fill_skipped(record: np.ndarray, ran: np.ndarray) -> np.ndarray:
    """Hold the last sample over slots the loop skipped (overruns), so that off-line estimates see
    a signal on the whole grid. Returns the record itself."""
    if ran.all():
        return record
    last = None
    for i in range(record.shape[0]):
        if ran[i]:
            last = i
        elif last is not None:
            record[i] = record[last]
    return record
