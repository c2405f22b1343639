"""The one place where the paper's controller units meet SI at the joint.

The laws (3)-(9) run in *controller units*: q_c = position_scale * q (joint rad -> controller
position) and tau = torque_scale * u (controller output -> joint N m), per joint.

- ``joint_si``: the literal reading, q_c = q [rad], u = tau [N m].
- ``motor_volts``: the Quanser open-architecture reading. The encoders sit on the motors, so
  q_c = G q [motor rad]; the command is amplifier volts, so the joint torque is G kt ka u.
  K_P, K_D, sigma, theta, v0 and w are then in volts and motor rad(/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ControllerUnits:
    reading: str
    position_scale: np.ndarray  # controller position per joint rad
    torque_scale: np.ndarray  # joint N m per controller output unit

    @property
    def robust_gain_scale(self) -> float:
        """Joint N m that one unit of theta produces through the bounded term nu / max(sigma, |nu|)
        of (3), for the weakest joint: the factor between theta* in N m and in controller units."""
        return float(np.min(self.torque_scale))

    def small_signal_gain(self) -> np.ndarray:
        """Joint-side N m per joint-side rad (or rad/s) of a unit controller gain, per joint."""
        return self.torque_scale * self.position_scale


def controller_units(robot, reading: str) -> ControllerUnits:
    n = robot.n
    if reading == "joint_si":
        return ControllerUnits(reading, np.ones(n), np.ones(n))
    if reading == "motor_volts":
        G = robot.gear_ratio
        return ControllerUnits(reading, G.copy(), G * robot.torque_per_volt)
    raise ValueError(f"unknown unit reading {reading!r}: joint_si or motor_volts")
