# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""A plain plant behind the peer bridge: six joints, each J q'' + b q' = tau (no gravity, no coupling).

It only has to make the encoder counts move plausibly under the applied torque; the project's own
models are deliberately not used (the peer must not share their reading). A caller that wants a
richer arm passes `dynamics(q, dq, tau, dt) -> (q, dq)` instead.

Encoder counts per joint revolution and directions default to configs/a465.yaml, which cites
ctu_crs `crs_robot.py` (x4 quadrature of 1000/500-line motor encoders through gears 100/101):
400 000 counts/rev on joints 1-3, 202 000 / 200 000 / 202 000 on joints 4-6, directions
1, 1, -1, -1, -1, -1 (configs/a465.yaml, which cites them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

N_JOINTS = 6
COUNTS_PER_REV = (400000, 400000, 400000, 202000, 200000, 202000)
DIRECTIONS = (1, 1, -1, -1, -1, -1)
# ASSUMPTION: link-side inertia [kg m^2] and viscous friction [N m s/rad]; plausible magnitudes only.
INERTIA = (2.0, 2.0, 1.0, 0.1, 0.1, 0.05)
DAMPING = (20.0, 20.0, 10.0, 1.0, 1.0, 0.5)

Dynamics = Callable[[list, list, list, float], tuple]


def advance_damped_joint(q: float, dq: float, tau: float, inertia: float, damping: float,
                         dt: float) -> tuple[float, float]:
    """Exact solution of J q'' + b q' = tau over dt with tau held: no step-size error, whatever
    the wall-clock gap between two samples."""
    v_inf = tau / damping
    decay = math.exp(-damping * dt / inertia)
    dq_new = v_inf + (dq - v_inf) * decay
    q_new = q + v_inf * dt + (dq - v_inf) * (inertia / damping) * (1.0 - decay)
    return q_new, dq_new


class Plant:
    """Joint angles [rad] driven by the torque the bridge applies, and the counts its encoders see."""

    def __init__(self, q0_rad: Sequence[float] = (0.0,) * N_JOINTS,
                 counts_per_rev: Sequence[int] = COUNTS_PER_REV,
                 directions: Sequence[int] = DIRECTIONS,
                 dynamics: Dynamics | None = None,
                 inertia: Sequence[float] = INERTIA, damping: Sequence[float] = DAMPING):
        self.q = [float(v) for v in q0_rad]
        self.dq = [0.0] * N_JOINTS
        self.tau = [0.0] * N_JOINTS
        self.counts_per_rev = tuple(int(c) for c in counts_per_rev)
        self.directions = tuple(int(d) for d in directions)
        self.inertia = tuple(inertia)
        self.damping = tuple(damping)
        self.dynamics = dynamics
        self.time: float | None = None

    def advance_to(self, now: float) -> None:
        """Integrate from the last update to `now` with the torque held since then."""
        if self.time is None or now <= self.time:
            self.time = now if self.time is None else self.time
            return
        dt = now - self.time
        self.time = now
        if self.dynamics is not None:
            q, dq = self.dynamics(list(self.q), list(self.dq), list(self.tau), dt)
            self.q, self.dq = [float(v) for v in q], [float(v) for v in dq]
            return
        for i in range(N_JOINTS):
            self.q[i], self.dq[i] = advance_damped_joint(
                self.q[i], self.dq[i], self.tau[i], self.inertia[i], self.damping[i], dt)

    def apply(self, now: float, torques_nm: Sequence[float]) -> None:
        """The amplifiers take a new torque at `now` (integrating the old one up to then first)."""
        # docs/bridge-protocol.md, "One cycle": the pair's torques are applied on CMD_B's arrival
        self.advance_to(now)
        self.tau = [float(t) for t in torques_nm]

    # docs/bridge-protocol.md, "Frames": FB pos fields are the raw int24 encoder counts
    def encoder_counts(self, joint: int) -> int:
        """The motor encoder's count as the joint angle maps onto it (direction included): what an
        incremental counter would read, relative to the angle zero."""
        return round(self.directions[joint] * self.q[joint] * self.counts_per_rev[joint]
                     / (2.0 * math.pi))
