"""The HAL over the analytic plant: one read/write pair advances the plant by one control period."""

from __future__ import annotations

import numpy as np

from ailc_hw.config.experiment import Plant
from ailc_hw.hal import Backend, HALError
from ailc_hw.robot import Robot
from ailc_hw.robot import kernels as K

from . import plant as pl

_DIST = {"none": pl.DIST_NONE, "constant": pl.DIST_CONSTANT, "sinusoid": pl.DIST_SINUSOID}


class SimBackend(Backend):
    """Simulated A465: sensors (encoder quantisation, seeded noise), actuators (saturation,
    current- or voltage-mode amplifier), and the rigid-body plant with friction and d(t)."""

    name = "sim"

    def __init__(self, robot: Robot, plant: Plant, dt: float):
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
        self.S = K.make_scratch(n)
        self.W = np.zeros(pl.work_size(n))
        self.x = np.zeros(2 * n)
        self.t = 0.0
        self.cycle = 0
        self.clamp_count = 0
        self._cpr = robot.counts_per_rev.astype(np.float64)
        self._dir = robot.encoder_direction.astype(np.float64)
        self._rng = np.random.default_rng(plant.seed)
        self._noise = np.zeros((1, n))
        self._zero_noise = np.zeros(n)

    # --- simulation-only controls ---------------------------------------------------------------
    def set_state(self, q, qd) -> None:
        """Place the simulated arm (the exact or perturbed reset of a trial)."""
        n = self.n_joints
        self.x[:n] = q
        self.x[n:] = qd
        self.cycle = 0

    def prepare_noise(self, cycles: int) -> None:
        """Draw a trial's measurement noise before the trial, so the cycle draws nothing."""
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
        pass

    def _read(self, q_out: np.ndarray) -> float:
        noise = self._noise
        row = noise[self.cycle] if self.cycle < noise.shape[0] else self._zero_noise
        if noise.shape[0] == 1:
            row = noise[0]
        pl.measure(self.x, self.n_joints, self._cpr, self._dir, self.cfg.encoder_quantisation,
                   row, q_out, self.counts)
        return self.t

    def _write(self, tau: np.ndarray) -> None:
        clamped = pl.step(self.P, self.F, self.n_joints, self.S, self.W, self.x, tau, self.t,
                          self.dt, self.cfg.substeps)
        if clamped < 0:
            raise HALError("non-finite torque command refused")
        self.clamp_count += clamped
        self.t += self.dt
        self.cycle += 1

    def advance_unpowered(self, cycles: int = 1) -> None:
        """Let the arm move with zero torque (what a disabled arm without brakes does)."""
        z = self._zero
        for _ in range(cycles):
            pl.step(self.P, self.F, self.n_joints, self.S, self.W, self.x, z, self.t, self.dt,
                    self.cfg.substeps)
            self.t += self.dt

    def _disable(self) -> None:
        pass

    def _close(self) -> None:
        pass
