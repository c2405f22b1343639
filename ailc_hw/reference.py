"""The Section 4 reference: a horizontal ellipse at constant tool orientation, mapped to
q_d, q_d', q_d'' on the loop's sample grid with analytic derivatives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config.experiment import Reference as ReferenceConfig
from .robot import Robot


class ReferenceError(ValueError):
    """The reference cannot be tracked safely (limits, speed, singularity); nothing has moved."""


@dataclass(frozen=True)
class JointReference:
    t: np.ndarray  # (N+1,)
    q: np.ndarray  # (N+1, n)
    qd: np.ndarray
    qdd: np.ndarray
    x: np.ndarray  # (N+1, 3) desired flange position
    rotation: np.ndarray  # (3, 3) constant flange orientation
    min_singular_value: float
    min_limit_margin_rad: float

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def ellipse(t, cfg: ReferenceConfig):
    """Flange position, velocity, acceleration of the paper's ellipse (Section 4), task frame moved
    to cfg.start_m: x = X0 (1 - cos wt), y = Y0 sin wt, z = const."""
    w = 2.0 * np.pi * cfg.frequency_hz
    t = np.asarray(t, float)
    c, s = np.cos(w * t), np.sin(w * t)
    z = np.zeros_like(t)
    p = np.stack([cfg.x0_m * (1 - c), cfg.y0_m * s, z], axis=-1) + np.asarray(cfg.start_m)
    v = np.stack([cfg.x0_m * w * s, cfg.y0_m * w * c, z], axis=-1)
    a = np.stack([cfg.x0_m * w * w * c, -cfg.y0_m * w * w * s, z], axis=-1)
    return p, v, a


def task_rows(n: int) -> slice:
    """The task coordinates a robot of n joints tracks: the whole pose (position, orientation)
    with 6 or more joints (the redundant ones by the minimum-norm solution), the position alone
    with 3 to 5 (the orientation is then free)."""
    if n >= 6:
        return slice(0, 6)
    if n >= 3:
        return slice(0, 3)
    raise ReferenceError(f"the robot has {n} joints: the Section 4 ellipse needs at least 3 (the "
                         "flange position)")


def _ik(robot: Robot, pose: np.ndarray, seed: np.ndarray, rows: slice) -> np.ndarray:
    if rows.stop == 6:
        return robot.ik(pose, seed)
    q = np.array(seed, float)  # position only: Gauss-Newton on the position rows
    for _ in range(60):
        err = pose[:3, 3] - robot.fk(q)[:3, 3]
        if np.linalg.norm(err) < 1e-12:
            return q
        q = q + np.linalg.lstsq(robot.jacobian(q)[:3], err, rcond=None)[0]
    raise ReferenceError(f"flange position {np.round(pose[:3, 3], 4)} m out of reach")


def _solve(J: np.ndarray, x: np.ndarray) -> np.ndarray:
    """J^-1 x for a square J (bit for bit the six-joint reference), else the minimum-norm J^+ x."""
    if J.shape[0] == J.shape[1]:
        return np.linalg.solve(J, x)
    return np.linalg.lstsq(J, x, rcond=None)[0]


def generate(robot: Robot, cfg: ReferenceConfig, dt: float, duration: float) -> JointReference:
    """q_d by inverse kinematics continuous from the seed; q_d' = J^+ x'; q_d'' = J^+ (x'' - J' q_d')
    (J^+ = J^-1 for the six-joint A465; the task rows by task_rows for other arms).

    Checked before anything runs: joint-limit margin, speed and acceleration limits, and the
    distance from singularity (smallest singular value of J)."""
    n_samples = int(round(duration / dt)) + 1
    t = np.arange(n_samples) * dt
    p, v, a = ellipse(t, cfg)
    if not np.all(np.isfinite(p)):
        raise ReferenceError("reference.start_m, x0_m or y0_m is not finite")
    R = np.asarray(cfg.tool_rotation, float)
    if not np.all(np.isfinite(R)) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) \
            or np.linalg.det(R) < 0:
        raise ReferenceError("reference.tool_rotation is not a rotation matrix")
    n = robot.n
    rows = task_rows(n)
    q = np.empty((n_samples, n))
    qd = np.empty((n_samples, n))
    qdd = np.empty((n_samples, n))
    pose = np.eye(4)
    pose[:3, :3] = R
    seed = np.radians(cfg.ik_seed_deg)
    smin = np.inf
    zero3 = np.zeros(3)
    for i in range(n_samples):
        pose[:3, 3] = p[i]
        q[i] = _ik(robot, pose, seed, rows)
        J = robot.jacobian(q[i])[rows]
        smin = min(smin, float(np.linalg.svd(J, compute_uv=False)[-1]))
        xd = np.concatenate([v[i], zero3])[rows]
        qd[i] = _solve(J, xd)
        xdd = (np.concatenate([a[i], zero3]) - robot.jacobian_dot_qd(q[i], qd[i]))[rows]
        qdd[i] = _solve(J, xdd)
        seed = q[i] + qd[i] * dt  # predictor keeps the next solve on this branch
    margin = float(np.min(np.minimum(q - robot.q_min, robot.q_max - q)))
    ref = JointReference(t, q, qd, qdd, p, R, smin, margin)
    check(robot, cfg, ref)
    return ref


def cached(robot: Robot, cfg: ReferenceConfig, dt: float, duration: float) -> JointReference:
    """generate(), kept on disk: its inverse kinematics over every sample is most of a run's
    start-up (~8 s for the paper's 20 s at 1 kHz). The key is everything the arrays depend on: the
    project's sources (any edit gives a fresh key), the robot and reference sections, dt, the
    duration and numpy's version. A cached reference is checked again (check() is cheap), so it is
    refused exactly as a fresh one; an unreadable file is generated again."""
    import zipfile

    from ._numba_cache import keyed_path, store

    path = keyed_path("reference", {
        "robot": robot.config.model_dump(mode="json"), "reference": cfg.model_dump(mode="json"),
        "dt": repr(float(dt)), "duration": repr(float(duration)), "numpy": np.__version__}, ".npz")
    try:
        with np.load(path) as z:
            ref = JointReference(z["t"], z["q"], z["qd"], z["qdd"], z["x"], z["rotation"],
                                 float(z["smin"]), float(z["margin"]))
        check(robot, cfg, ref)
        return ref
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        pass  # not cached yet, or unreadable: generate it
    ref = generate(robot, cfg, dt, duration)
    store(path, lambda tmp: np.savez(tmp, t=ref.t, q=ref.q, qd=ref.qd, qdd=ref.qdd, x=ref.x,
                                     rotation=ref.rotation, smin=ref.min_singular_value,
                                     margin=ref.min_limit_margin_rad))
    return ref


def check(robot: Robot, cfg: ReferenceConfig, ref: JointReference) -> None:
    problems = []
    need = np.radians(cfg.limit_margin_deg)
    if ref.min_limit_margin_rad < need:
        lo = np.min(ref.q - robot.q_min, axis=0)
        hi = np.min(robot.q_max - ref.q, axis=0)
        j = int(np.argmin(np.minimum(lo, hi)))
        problems.append(f"joint {j + 1} comes within {np.degrees(ref.min_limit_margin_rad):.1f} deg "
                        f"of its limit (reference.limit_margin_deg = {cfg.limit_margin_deg})")
    speed = np.max(np.abs(ref.qd), axis=0)
    for j in np.flatnonzero(speed > robot.qd_max):
        problems.append(f"joint {j + 1} speed {np.degrees(speed[j]):.1f} deg/s exceeds "
                        f"{np.degrees(robot.qd_max[j]):.1f} deg/s")
    acc = np.max(np.abs(ref.qdd), axis=0)
    for j in np.flatnonzero(acc > robot.qdd_max):
        problems.append(f"joint {j + 1} acceleration {np.degrees(acc[j]):.1f} deg/s^2 exceeds "
                        f"{np.degrees(robot.qdd_max[j]):.1f} deg/s^2")
    if ref.min_singular_value < cfg.min_singular_value:
        problems.append(f"smallest Jacobian singular value {ref.min_singular_value:.4f} is below "
                        f"reference.min_singular_value = {cfg.min_singular_value}")
    if problems:
        raise ReferenceError("reference rejected before anything moves:\n  " + "\n  ".join(problems))
