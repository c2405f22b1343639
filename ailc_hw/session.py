"""Trials: reset -> check (10) -> trial -> learn (4)-(9) -> persist -> next. The only place that
knows the iteration index k.

Numbering: trial k runs with theta_k (theta_0 = 0), k = 0..K-1. After trial k the off-line w_k
gives theta_{k+1} by the law C_{k+1} of rule (9). The "law" of iteration k is C_k, the law that
produced theta_k ("-" for k = 0).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import learning
from .config.experiment import ExperimentConfig, TrialSet
from .estimators import dirty_derivative_offline, smoother_derivative
from .loop import TrialTiming, run_cycles
from .reference import JointReference
from .robot import Robot
from .trial import TrialController, fill_skipped
from .units import ControllerUnits


class ResetConditionError(RuntimeError):
    """Condition (10) does not hold at the start of a trial: the trial is refused."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1, default=_json_default) + "\n").encode())


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def save_theta(path: Path, theta: np.ndarray) -> None:
    import io

    buf = io.BytesIO()
    np.save(buf, theta)
    atomic_write_bytes(path, buf.getvalue())


def e_sum(q_tilde: np.ndarray) -> float:
    """The paper's convergence measure: e_sum_k = sup_t sum_i |qtilde_k^i(t)| (Section 4)."""
    return float(np.max(np.sum(np.abs(q_tilde), axis=1)))


def reset_condition(q_tilde0: np.ndarray, q_tilde_dot0: np.ndarray, delta_q: float) -> float:
    """Left side of (10): max(|qtilde(0)|, |qtilde'(0)|); the trial may start if <= delta_q."""
    return max(float(np.linalg.norm(q_tilde0)), float(np.linalg.norm(q_tilde_dot0)))


@dataclass
class SetResult:
    name: str
    tau_b: float
    tau_f: float
    iterations: list = field(default_factory=list)
    frozen_at: int | None = None  # first k whose theta was produced by L2
    ended: str = "running"

    def as_dict(self) -> dict:
        return {"name": self.name, "tau_b": self.tau_b, "tau_f": self.tau_f,
                "frozen_at": self.frozen_at, "ended": self.ended, "iterations": self.iterations}


class Session:
    """Runs the trial sets of one experiment on one backend and writes DIR/summary.json."""

    def __init__(self, exp: ExperimentConfig, robot: Robot, backend, ref: JointReference,
                 units: ControllerUnits, theta_star: float, out_dir: Path, pacing: str = "none",
                 report=None, extra_summary: dict | None = None):
        self.exp, self.robot, self.backend, self.ref, self.units = exp, robot, backend, ref, units
        self.theta_star = float(theta_star)
        self.out_dir = Path(out_dir)
        self.pacing = pacing
        self.report = report or (lambda kind, **kw: None)
        self.dt = 1.0 / exp.rate_hz
        self.sets: list[SetResult] = []
        self.ended = "running"
        self.summary_extra = extra_summary or {}
        self._rng = np.random.default_rng(exp.reset.seed)
        self.out_dir.mkdir(parents=True, exist_ok=True)

    # --- persistence --------------------------------------------------------------------------------
    def summary(self) -> dict:
        return {"ended": self.ended, "theta_star": self.theta_star, "units": self.exp.units,
                "dt": self.dt, "sets": [s.as_dict() for s in self.sets],
                **self.summary_extra, "config": self.exp.model_dump()}

    def write_summary(self) -> None:
        atomic_write_json(self.out_dir / "summary.json", self.summary())

    # --- one trial ----------------------------------------------------------------------------------
    def _start_state(self) -> tuple[np.ndarray, np.ndarray]:
        q0 = self.ref.q[0].copy()
        qd0 = self.ref.qd[0].copy()
        r = self.exp.reset
        if r.mode == "perturbed" and r.perturbation_rad > 0:
            d = self._rng.normal(size=q0.shape)
            q0 += d / np.linalg.norm(d) * r.perturbation_rad * self._rng.uniform() ** (1 / q0.size)
        return q0, qd0

    def _reset(self, k: int, q_meas: np.ndarray) -> None:
        q0, qd0 = self._start_state()
        self.backend.set_state(q0, qd0)
        if hasattr(self.backend, "prepare_noise"):
            self.backend.prepare_noise(self.ref.q.shape[0])
        self.backend.read_encoders(q_meas)
        # the simulated start velocity is placed exactly; a real backend measures it (reset move)
        lhs = reset_condition(self.ref.q[0] - q_meas, self.ref.qd[0] - qd0, self.exp.reset.delta_q)
        if lhs > self.exp.reset.delta_q:
            raise ResetConditionError(
                f"trial k={k} refused: condition (10) max(|qtilde(0)|, |qtilde'(0)|) = {lhs:.4g} "
                f"> delta_q = {self.exp.reset.delta_q} (reset.delta_q); bring the arm closer to "
                f"q_d(0) or relax reset.delta_q")

    def _estimate_w(self, qbar: np.ndarray) -> np.ndarray:
        lcfg = self.exp.learning
        if lcfg.w_estimator == "dirty_derivative":
            return dirty_derivative_offline(qbar, lcfg.rho_w, self.dt)
        return smoother_derivative(qbar, self.dt, lcfg.smoother_window_s)

    def run_set(self, tset: TrialSet) -> SetResult:
        exp = self.exp
        c, lcfg = exp.controller, exp.learning
        res = SetResult(tset.name, tset.tau_b_s, tset.tau_f_s)
        self.sets.append(res)
        set_dir = self.out_dir / tset.name
        set_dir.mkdir(parents=True, exist_ok=True)
        ctl = TrialController(self.ref.q, self.units, c.kp, c.kd, c.sigma, exp.estimator.rho_nu,
                              self.dt)
        timing = TrialTiming.allocate(ctl.slots)
        q = np.zeros(self.robot.n)
        tau = np.zeros(self.robot.n)
        theta = np.zeros(ctl.slots)
        save_theta(set_dir / "theta_00.npy", theta)
        sup_w_history: list[float] = []
        law = "-"
        for k in range(exp.iterations):
            self._reset(k, q)
            ctl.begin(theta, q)
            timing.reset()
            self.backend.enable()
            wall = time.perf_counter()
            try:
                code = run_cycles(self.backend, ctl.cycle, ctl.slots, self.dt, self.pacing, timing,
                                  q, tau)
            finally:
                self.backend.disable()
            wall = time.perf_counter() - wall
            if code:
                raise RuntimeError(f"trial k={k} ended with code {code}")
            # --- between trials: measure, learn, persist -----------------------------------------
            q_log = fill_skipped(ctl.q_log, timing.ran)
            qbar = fill_skipped(ctl.qbar_log, timing.ran)
            q_tilde = self.ref.q - q_log
            q_tilde_dot = smoother_derivative(q_tilde, self.dt, lcfg.smoother_window_s)
            w = self._estimate_w(qbar)
            sup_w = learning.sup_norm(w)
            sup_w_history.append(sup_w)
            record = {"k": k, "e_sum": e_sum(q_tilde),
                      "sup_qtilde": np.max(np.abs(q_tilde), axis=0).tolist(),
                      "sup_qtilde_dot": np.max(np.abs(q_tilde_dot), axis=0).tolist(),
                      "sup_w": sup_w, "law": law, "theta_max": float(theta.max()),
                      "torque_clamps": int(getattr(self.backend, "clamp_count", 0)),
                      "wall_s": round(wall, 4), **timing.statistics()}
            res.iterations.append(record)
            next_law = learning.choose_law(sup_w_history, lcfg.v0)
            if next_law == learning.L1:
                theta = learning.l1(theta, w, self.dt, lcfg.gamma, c.sigma, self.theta_star,
                                    tset.tau_b_s, tset.tau_f_s)
            else:
                theta = learning.l2(theta)
                if res.frozen_at is None:
                    res.frozen_at = k + 1
            law = next_law
            save_theta(set_dir / f"theta_{k + 1:02d}.npy", theta)
            atomic_write_json(set_dir / "learned.json", {
                "k_next": k + 1, "law_next": next_law, "sup_w_history": sup_w_history,
                "theta_file": f"theta_{k + 1:02d}.npy", "theta_star": self.theta_star})
            self.write_summary()
            self.report("iteration", set=tset.name, record=record)
        res.ended = "completed"
        return res

    def run(self, sets=None) -> dict:
        """Run every set; whatever ends the session, the backend is closed (zero torque, disabled)
        and summary.json says why."""
        try:
            self.backend.open()
            for tset in sets or self.exp.sets:
                self.report("set", set=tset.name, tau_b=tset.tau_b_s, tau_f=tset.tau_f_s)
                self.run_set(tset)
            self.ended = "completed"
        except BaseException as exc:  # noqa: BLE001 - recorded, then re-raised
            self.ended = f"{type(exc).__name__}: {exc}"
            if self.sets and self.sets[-1].ended == "running":
                self.sets[-1].ended = self.ended
            raise
        finally:
            self.backend.close()
            self.write_summary()
        return self.summary()
