"""The bounds (7)-(8) from the model and the reference, and a sampled-data stability check.

lambda_max(M), k_c and k_g of Appendix A are sups over a set of configurations; they are estimated
by sampling that set (a neighbourhood of q_d, or the joint limits), so they are lower estimates of
the true sups: the report says over what set and how many samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.linalg import expm

from .config.experiment import ExperimentConfig
from .estimators import filter_coefficients
from .reference import JointReference
from .robot import Robot
from .units import ControllerUnits


@dataclass(frozen=True)
class PaperBounds:
    over: str
    samples: int
    lambda_max_M: float
    k_c: float
    k_g: float
    k_d: float
    qd_max: float
    qdd_max: float
    alpha: float
    beta: float
    theta_star_joint_nm: float  # 2 beta + alpha, N m
    theta_star: float  # the same in controller units (through ControllerUnits.robust_gain_scale)

    def as_dict(self) -> dict:
        return asdict(self)


def alpha_bound(k_c: float, qd_max: float) -> float:
    """Eq. (7): alpha = k_c qd_max."""
    return k_c * qd_max


def beta_bound(lambda_max_M: float, qdd_max: float, k_c: float, qd_max: float, k_g: float,
               k_d: float) -> float:
    """Eq. (8): beta = lambda_max(M) qdd_max + k_c qd_max^2 + k_g + k_d."""
    return lambda_max_M * qdd_max + k_c * qd_max ** 2 + k_g + k_d


def _sample_configurations(robot: Robot, ref: JointReference, over: str, radius: float,
                           samples: int, rng) -> np.ndarray:
    if over == "joint_limits":
        return rng.uniform(robot.q_min, robot.q_max, (samples, robot.n))
    idx = rng.integers(0, ref.q.shape[0], samples)
    return ref.q[idx] + rng.uniform(-radius, radius, (samples, robot.n))


def _coriolis_gain(robot: Robot, q: np.ndarray, rng, directions: int = 16) -> float:
    """max over unit qd of ||C(q, qd)||_2 (C is linear in qd), estimated on sampled directions."""
    n = robot.n
    Cs = np.stack([robot.coriolis(q, e) for e in np.eye(n)])  # C(q, e_i)
    dirs = np.vstack([np.eye(n), rng.normal(size=(directions, n))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return max(np.linalg.norm(np.tensordot(d, Cs, axes=1), 2) for d in dirs)


def paper_bounds(robot: Robot, ref: JointReference, exp: ExperimentConfig,
                 units: ControllerUnits) -> PaperBounds:
    b = exp.bounds
    rng = np.random.default_rng(b.seed)
    qs = _sample_configurations(robot, ref, b.over, b.neighbourhood_rad, b.samples, rng)
    lam = max(float(np.linalg.eigvalsh(robot.mass_matrix(q))[-1]) for q in qs)
    k_g = max(float(np.linalg.norm(robot.gravity(q))) for q in qs)
    k_c = max(_coriolis_gain(robot, q, rng) for q in qs[: max(10, b.samples // 10)])
    dist = exp.plant.disturbance
    k_d = 0.0 if dist.kind == "none" else float(np.linalg.norm(dist.amplitude_nm))
    qd_max = float(np.max(np.linalg.norm(ref.qd, axis=1)))
    if b.friction_in_k_d:  # friction is outside model (1); counted only when asked (paper-reading)
        k_d += float(np.linalg.norm(robot.viscous * np.max(np.abs(ref.qd), axis=0) + robot.coulomb))
    qdd_max = float(np.max(np.linalg.norm(ref.qdd, axis=1)))
    alpha = alpha_bound(k_c, qd_max)
    beta = beta_bound(lam, qdd_max, k_c, qd_max, k_g, k_d)
    star = 2.0 * beta + alpha
    return PaperBounds(b.over, b.samples, lam, k_c, k_g, k_d, qd_max, qdd_max, alpha, beta, star,
                       star / units.robust_gain_scale)


def cached_bounds(robot: Robot, ref: JointReference, exp: ExperimentConfig,
                  units: ControllerUnits) -> PaperBounds:
    """paper_bounds(), kept on disk (its sampled maxima are 0.8 s of every start-up). The key is
    everything they depend on: the project's sources, the robot and the whole experiment (the
    reference is made from both), numpy's version. A file that does not read back is computed
    again; floats go through JSON exactly (repr)."""
    import json

    from ._numba_cache import keyed_path, store

    path = keyed_path("bounds", {"robot": robot.config.model_dump(mode="json"),
                                 "experiment": exp.model_dump(mode="json"),
                                 "numpy": np.__version__}, ".json")
    try:
        return PaperBounds(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        pass  # not cached yet, or unreadable: compute it
    bounds = paper_bounds(robot, ref, exp, units)
    store(path, lambda tmp: tmp.write_text(json.dumps(bounds.as_dict())))
    return bounds


def _closed_loop_radius(m: float, b: float, kp: float, g: float, rho: float, dt: float) -> float:
    """Spectral radius of one joint m e'' = -b e' - tau, tau = kp e + g nu, nu = T_f(e), sampled
    at dt with the torque held over the period (ZOH) and the discrete filter of the estimators."""
    A = np.array([[0.0, 1.0], [0.0, -b / m]])
    B = np.array([[0.0], [1.0 / m]])
    aug = np.zeros((3, 3))
    aug[:2, :2] = A * dt
    aug[:2, 2:] = B * dt
    E = expm(aug)
    Phi, Gam = E[:2, :2], E[:2, 2]
    a, c = filter_coefficients(rho, dt)
    # state z_k = (e_k, e'_k, x_{k-1}, e_{k-1}); x_k = a x_{k-1} + (1-a-c) e_{k-1} + c e_k
    x_row = np.array([c, 0.0, a, 1.0 - a - c])
    nu_row = rho * (np.array([1.0, 0.0, 0.0, 0.0]) - x_row)
    tau_row = kp * np.array([1.0, 0.0, 0.0, 0.0]) + g * nu_row
    cl = np.zeros((4, 4))
    cl[:2, :2] = Phi
    cl[:2, :] -= np.outer(Gam, tau_row)
    cl[2, :] = x_row
    cl[3, 0] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(cl))))


def max_stable_gain(m: float, b: float, kp: float, rho: float, dt: float) -> float:
    """Largest joint-side gain on nu [N m s/rad] the sampled loop tolerates (linearised)."""
    if _closed_loop_radius(m, b, kp, 0.0, rho, dt) >= 1.0:
        return 0.0
    lo, hi = 0.0, 1.0
    while _closed_loop_radius(m, b, kp, hi, rho, dt) < 1.0:
        lo, hi = hi, hi * 2.0
        if hi > 1e12:
            return np.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _closed_loop_radius(m, b, kp, mid, rho, dt) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class GainCheck:
    inertia: np.ndarray  # effective joint inertia used [kg m^2]
    damping: np.ndarray  # viscous + back-EMF [N m s/rad]
    max_gain_joint: np.ndarray  # largest joint-side gain on nu [N m s/rad]
    max_theta: np.ndarray  # the same as theta in controller units (small-signal |nu| < sigma)

    def warnings(self, theta: float) -> list[str]:
        out = []
        for j in np.flatnonzero(theta > self.max_theta):
            out.append(f"theta = {theta:.4g} exceeds the sampled-loop stability limit "
                       f"{self.max_theta[j]:.4g} of joint {j + 1} (inertia {self.inertia[j]:.3g} "
                       f"kg m^2, damping {self.damping[j]:.3g} N m s/rad)")
        return out


def sampled_gain_check(robot: Robot, ref: JointReference, exp: ExperimentConfig,
                       units: ControllerUnits, amplifier: str) -> GainCheck:
    dt = 1.0 / exp.rate_hz
    inertia = np.max([np.diag(robot.mass_matrix(q)) for q in ref.q[:: max(1, len(ref.q) // 50)]],
                     axis=0)
    damping = robot.viscous + (robot.back_emf_damping if amplifier == "voltage" else 0.0)
    scale = units.small_signal_gain()
    c = exp.controller
    gmax = np.array([max_stable_gain(inertia[j], damping[j], c.kp * scale[j],
                                     exp.estimator.rho_nu, dt) for j in range(robot.n)])
    # small signal: the gain on nu of (3) is kd + theta (1 + 1 / sigma)
    theta = (gmax / scale - c.kd) / (1.0 + 1.0 / c.sigma)
    return GainCheck(inertia, damping, gmax, theta)
