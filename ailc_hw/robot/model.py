"""The robot description: a thin numpy-facing API over the scalar kernels.

The methods allocate their results (they serve the reference generator, the bounds, tests and third
parties); the control cycle and the plant call the kernels directly with preallocated buffers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..schema import load_model
from . import kernels as K
from .config import RobotConfig
from .geometry import RobotGeometry
from .ik import SphericalWristIK, has_spherical_wrist


@dataclass(frozen=True)
class LinkInertia:
    mass: float
    com: np.ndarray  # (3,) in DH frame i [m]
    inertia: np.ndarray  # (3, 3) about the COM, DH frame i [kg m^2]


class IKError(RuntimeError):
    pass


# a seed this close to the pose is on its branch: Newton alone (1-2 steps) instead of the closed form
NEAR_M, NEAR_RAD = 0.01, 0.05


def _inertia_matrix(v) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = v
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], float)


def rotation_error(R_desired: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (base frame) of R_desired R^T: the rotation still to go."""
    E = R_desired @ R.T
    cos_angle = np.clip((np.trace(E) - 1.0) / 2.0, -1.0, 1.0)
    axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    s = np.linalg.norm(axis) / 2.0
    angle = np.arctan2(s, cos_angle)
    if s < 1e-12:
        if cos_angle > 0:
            return axis / 2.0  # small-angle limit
        # angle ~ pi: axis from the symmetric part
        B = (E + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(B)))
        ax = B[:, k] / np.sqrt(max(B[k, k], 1e-300))
        return np.pi * ax
    return axis / (2.0 * s) * angle


class Robot(RobotGeometry):
    """A serial revolute arm built from a validated RobotConfig: its geometry (RobotGeometry,
    numpy alone) and the compiled kinematics and dynamics."""

    def __init__(self, config: RobotConfig, source: str = "<config>"):
        super().__init__(config, source)  # config, source, n, dh, tau_max
        self.links = tuple(
            LinkInertia(l.mass_kg, np.array(l.com_m, float), _inertia_matrix(l.inertia_kg_m2))
            for l in config.links)
        self.armature = np.array(config.armature_kg_m2, float)
        self.gravity_vector = np.array(config.gravity_m_s2, float)
        lim = config.limits
        self.q_min = np.radians([p[0] for p in lim.position_deg])
        self.q_max = np.radians([p[1] for p in lim.position_deg])
        self.qd_max = np.radians(lim.speed_deg_s)
        self.qdd_max = np.radians(lim.acceleration_deg_s2)
        d = config.drive
        self.gear_ratio = np.array(d.gear_ratio, float)
        self.counts_per_rev = np.array(d.encoder_counts_per_rev, np.int64)
        self.encoder_direction = np.array(d.encoder_direction, np.int64)
        self.torque_per_volt = np.array(d.torque_per_volt_nm, float)
        self.back_emf_damping = (self.gear_ratio ** 2 * np.array(d.motor_kt_nm_a)
                                 * np.array(d.motor_ke_v_s_rad) / np.array(d.motor_resistance_ohm))
        f = config.friction
        self.viscous = np.array(f.viscous_nm_s_rad, float)
        self.coulomb = np.array(f.coulomb_nm, float)
        self.coulomb_smoothing = float(f.coulomb_smoothing_rad_s)
        self.P = self.packed()
        self._S = K.make_scratch(self.n)
        self._closed_form = SphericalWristIK(self) if has_spherical_wrist(self.dh) else None

    def packed(self, mass_scale: float = 1.0, armature_scale: float = 1.0) -> np.ndarray:
        """The flat parameter vector of the kernels; scale factors make an off-nominal plant."""
        return K.pack_params(
            self.dh,
            [l.mass * mass_scale for l in self.links],
            [l.com for l in self.links],
            [l.inertia * mass_scale for l in self.links],
            self.armature * armature_scale,
            self.gravity_vector,
        )

    # --- kinematics -------------------------------------------------------------------------------
    def frames(self, q) -> np.ndarray:
        """(n+1, 4, 4) poses of DH frames 0..n in the mounting-plate frame."""
        K.frames(self.P, self.n, np.asarray(q, float), self._S)
        R, o = self._S[:9 * (self.n + 1)].reshape(-1, 3, 3), self._S[
            9 * (self.n + 1):12 * (self.n + 1)].reshape(-1, 3)
        T = np.zeros((self.n + 1, 4, 4))
        T[:, :3, :3] = R
        T[:, :3, 3] = o
        T[:, 3, 3] = 1.0
        return T

    def fk(self, q) -> np.ndarray:
        """4x4 flange pose in the mounting-plate frame."""
        return self.frames(q)[-1]

    def jacobian(self, q) -> np.ndarray:
        """6 x n geometric Jacobian of the flange (rows: v, omega), base frame."""
        J = np.empty((6, self.n))
        K.jacobian_into(self.P, self.n, np.asarray(q, float), self._S, J)
        return J

    def jacobian_dot_qd(self, q, qd) -> np.ndarray:
        out = np.empty(6)
        K.jacobian_dot_qd_into(self.P, self.n, np.asarray(q, float), np.asarray(qd, float),
                               self._S, out)
        return out

    def ik(self, pose, q_seed, tol: float = 1e-12, max_iter: int = 60) -> np.ndarray:
        """Flange pose -> joint angles on the branch of q_seed.

        Newton from the seed when the seed is near the pose (along a path: the previous sample),
        whose bounded steps stay on the seed's branch. From a far seed, with a spherical wrist
        (ailc_hw.robot.ik), the closed-form solution nearest the seed, unwrapped next to it, then
        Newton to tol (round-off). Raises IKError when the pose is out of reach or Newton does not
        converge.
        """
        pose = np.asarray(pose, float)
        q = np.array(q_seed, float)
        T = self.fk(q)
        err = np.concatenate([pose[:3, 3] - T[:3, 3], rotation_error(pose[:3, :3], T[:3, :3])])
        if self._closed_form is not None and (np.linalg.norm(err[:3]) > NEAR_M
                                              or np.linalg.norm(err[3:]) > NEAR_RAD):
            q = self._closed_form.nearest(pose, q)
            if q is None:
                raise IKError(f"pose out of reach: flange at {np.round(pose[:3, 3], 4)} m")
        for _ in range(max_iter):
            T = self.fk(q)
            err = np.concatenate([pose[:3, 3] - T[:3, 3], rotation_error(pose[:3, :3], T[:3, :3])])
            if np.linalg.norm(err) < tol:
                return q
            J = self.jacobian(q)
            step = np.linalg.lstsq(J, err, rcond=None)[0]
            big = np.max(np.abs(step))
            q += step if big < 0.3 else step * (0.3 / big)  # bounded steps keep the branch
        raise IKError(f"inverse kinematics did not converge to {tol:g} from seed {np.round(q_seed, 4)}")

    def ik_solutions(self, pose, q_seed=None) -> list[np.ndarray]:
        """Every closed-form solution (up to 8, wrapped to [-pi, pi)); needs a spherical wrist."""
        if self._closed_form is None:
            raise IKError("no closed form: the DH table is not an elbow arm with a spherical wrist")
        seed = np.zeros(self.n) if q_seed is None else np.asarray(q_seed, float)
        return self._closed_form.solutions(np.asarray(pose, float), seed)

    # --- dynamics -----------------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        M = np.empty((self.n, self.n))
        K.mass_matrix_into(self.P, self.n, np.asarray(q, float), self._S, M)
        return M

    def coriolis(self, q, qd) -> np.ndarray:
        """Coriolis matrix C(q, qd) built from Christoffel symbols (M' - 2C skew-symmetric)."""
        C = np.empty((self.n, self.n))
        K.coriolis_into(self.P, self.n, np.asarray(q, float), np.asarray(qd, float), self._S,
                        np.empty(4 * self.n), C)
        return C

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        tau = np.empty(self.n)
        K.rnea(self.P, self.n, np.asarray(q, float), np.asarray(qd, float),
               np.asarray(qdd, float), 1.0, self._S, tau)
        return tau

    def gravity(self, q) -> np.ndarray:
        z = np.zeros(self.n)
        tau = np.empty(self.n)
        K.rnea(self.P, self.n, np.asarray(q, float), z, z, 1.0, self._S, tau)
        return tau

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        qdd = np.empty(self.n)
        K.forward_dynamics_into(self.P, self.n, np.asarray(q, float), np.asarray(qd, float),
                                np.asarray(tau, float), self._S, qdd)
        return qdd

    def potential_energy(self, q) -> float:
        return float(K.potential_energy(self.P, self.n, np.asarray(q, float), self._S))

    def kinetic_energy(self, q, qd) -> float:
        qd = np.asarray(qd, float)
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    # --- units -------------------------------------------------------------------------------------
    @property
    def rad_per_count(self) -> np.ndarray:
        """Joint radians per encoder count, signed by the encoder direction."""
        return self.encoder_direction * (2.0 * np.pi / self.counts_per_rev)

    def counts_to_rad(self, counts, zero_offset_counts=0) -> np.ndarray:
        return (np.asarray(counts, np.int64) - zero_offset_counts) * self.rad_per_count

    def rad_to_counts(self, q, zero_offset_counts=0) -> np.ndarray:
        c = np.rint(np.asarray(q) * self.counts_per_rev / (2.0 * np.pi)) * self.encoder_direction
        return c.astype(np.int64) + zero_offset_counts


def load(path: str | Path) -> Robot:
    """Load and validate a robot description file (e.g. configs/a465.yaml)."""
    return Robot(load_model(RobotConfig, path), str(path))
