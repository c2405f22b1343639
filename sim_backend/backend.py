"""The HAL over the analytic plant: one read/write pair advances the plant by one control period."""

from __future__ import annotations

import time

import numpy as np

from ailc_hw.config.experiment import Plant
from ailc_hw.hal import Backend, HALError, HALTimeout
from ailc_hw.robot import Robot

from . import plant as pl
from .faults import FaultSchedule

_DIST = {"none": pl.DIST_NONE, "constant": pl.DIST_CONSTANT, "sinusoid": pl.DIST_SINUSOID}


class SimBackend(Backend):
    """Simulated A465: sensors (encoder quantisation, seeded noise), actuators (saturation,
    current- or voltage-mode amplifier), the rigid-body plant with friction and d(t), and the
    faults of plant.faults.

    hardware_clock=True makes read_encoders block until the next period of the wall clock, like a
    Quanser board's hardware timer: the loop then runs hardware-paced."""

    name = "sim"

    def __init__(self, robot: Robot, plant: Plant, dt: float, hardware_clock: bool = False):
        super().__init__(robot.n)
        self.robot = robot
        self.cfg = plant
        self.dt = float(dt)
        n = robot.n
        me = plant.model_error
        self.P = robot.packed(mass_scale=me.mass, armature_scale=me.armature)
        emf = robot.back_emf_damping if plant.amplifier == "voltage" else np.zeros(n)
        dist = plant.disturbance
        amp = np.array(dist.amplitude_nm if dist.kind != "none" else np.zeros(n), float)
        self.F = pl.pack_plant(robot.viscous * me.friction, robot.coulomb * me.friction,
                               robot.coulomb_smoothing, emf, robot.tau_max, _DIST[dist.kind],
                               amp, dist.frequency_hz)
        from ailc_hw.robot import kernels as K

        self.S = K.make_scratch(n)
        self.W = np.zeros(pl.work_size(n))
        self.x = np.zeros(2 * n)
        self.t = 0.0
        self.cycle = 0
        self.clamp_count = 0
        self.commands_received = 0
        self.last_received = np.zeros(n)  # what the amplifiers hold now [N m]
        self.enabled_amplifiers = False
        self.hardware_paced = hardware_clock
        self._clock_next = 0
        self._period_ns = int(round(dt * 1e9))
        self._cpr = robot.counts_per_rev.astype(np.float64)
        self._dir = robot.encoder_direction.astype(np.float64)
        self._rng = np.random.default_rng(plant.seed)
        self._noise = np.zeros((1, n))
        self._ext = np.zeros(n)
        self.faults = FaultSchedule(plant.faults)

    # --- simulation-only controls ---------------------------------------------------------------
    def set_state(self, q, qd) -> None:
        """Place the simulated arm (the exact or perturbed reset of a trial)."""
        n = self.n_joints
        self.x[:n] = q
        self.x[n:] = qd

    def start_trial(self, k: int, cycles: int) -> None:
        """Trial k begins: cycle count, the trial's measurement noise and faults."""
        self.cycle = 0
        self.faults.start_trial(k)
        std = self.cfg.noise_std_rad
        if std > 0.0:
            self._noise = self._rng.normal(0.0, std, (cycles, self.n_joints))
        else:
            self._noise = np.zeros((1, self.n_joints))

    @property
    def q_true(self) -> np.ndarray:
        return self.x[: self.n_joints].copy()

    @property
    def qd_true(self) -> np.ndarray:
        return self.x[self.n_joints:].copy()

    # --- HAL --------------------------------------------------------------------------------------
    def _open(self) -> None:
        self.clamp_count = 0

    def _enable(self) -> None:
        self.enabled_amplifiers = True
        self._clock_next = time.perf_counter_ns()

    def _read(self, q_out: np.ndarray) -> float:
        if self.hardware_paced:  # block until the next tick of the "board clock"
            self._clock_next += self._period_ns
            while time.perf_counter_ns() < self._clock_next:
                pass
        noise = self._noise
        row = noise[0] if noise.shape[0] == 1 else noise[min(self.cycle, noise.shape[0] - 1)]
        pl.measure(self.x, self.n_joints, self._cpr, self._dir, self.cfg.encoder_quantisation,
                   row, q_out, self.counts)
        if self.faults.faults and self.faults.on_read(self.cycle, q_out, self.counts, self._cpr):
            raise HALTimeout(f"no encoder sample within {self.robot.config.safety.read_timeout_ms} ms"
                             f" (injected at cycle {self.cycle})")
        return self.t

    def _write(self, tau: np.ndarray) -> None:
        if self.faults.faults:
            self.faults.on_write(self.cycle, self._ext)
        clamped = pl.step(self.P, self.F, self.n_joints, self.S, self.W, self.x, tau, self._ext,
                          self.t, self.dt, self.cfg.substeps)
        if clamped < 0:
            raise HALError("non-finite torque command refused")
        self.clamp_count += clamped
        self.last_received[:] = tau
        self.commands_received += 1
        self.t += self.dt
        self.cycle += 1

    def _disable(self) -> None:
        self.last_received[:] = 0.0
        self.enabled_amplifiers = False

    def _close(self) -> None:
        pass
