"""The arm's geometry without the compiled kernels: the DH table, the limits and the flange's
position, in numpy alone, for what reads logs (the report draws Fig. 2/3 from the logged q).

The report used to build the whole Robot, whose kernels cost numba's import and their cache
(~1.3 s of CPU here, on the two cores the report's figure workers need). The chain is the same
as kernels.frames, T_i = Tz(d) Rz(q + offset) Tx(a) Rx(alpha), batched over samples; a test
holds it to Robot.fk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..schema import load_model
from .config import RobotConfig


def dh_table(config: RobotConfig) -> np.ndarray:
    """n x 4: d [m], a [m], alpha [rad], offset [rad] per joint."""
    return np.array([[r.d, r.a, np.radians(r.alpha_deg), np.radians(r.offset_deg)]
                     for r in config.dh])


def flange_positions(dh: np.ndarray, qs: np.ndarray) -> np.ndarray:
    """(m, 3) flange origins in the mounting-plate frame for joint angles qs (m, n)."""
    qs = np.atleast_2d(np.asarray(qs, float))
    m = qs.shape[0]
    R = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
    o = np.zeros((m, 3))
    for i, (d, a, alpha, offset) in enumerate(dh):
        th = qs[:, i] + offset
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(alpha), np.sin(alpha)
        A = np.zeros((m, 3, 3))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2] = ct, -st * ca, st * sa
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2] = st, ct * ca, -ct * sa
        A[:, 2, 1], A[:, 2, 2] = sa, ca
        p = np.stack([a * ct, a * st, np.full(m, d)], axis=1)
        o = o + np.einsum("mij,mj->mi", R, p)
        R = R @ A
    return o


class RobotGeometry:
    """What a log reader needs of the robot file: its config, the torque limits and the flange."""

    def __init__(self, config: RobotConfig, source: str = "<config>"):
        self.config = config
        self.source = source
        self.n = len(config.dh)
        self.dh = dh_table(config)
        self.tau_max = np.array(config.limits.torque_nm, float)

    def flange_positions(self, qs: np.ndarray) -> np.ndarray:
        return flange_positions(self.dh, qs)


def load_geometry(path: str | Path) -> RobotGeometry:
    """A robot file, validated as Robot's is, without the kernels."""
    return RobotGeometry(load_model(RobotConfig, path), str(path))
