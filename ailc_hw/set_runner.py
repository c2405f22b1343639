"""The trials of one set: reset -> check (10) -> trial -> learn (the set's law, e.g. (4)-(9)) ->
persist -> next. The only place that knows the iteration index k.

Numbering: trial k runs with the law's signal of iteration k (theta_0 = 0, u_ff,0 = 0), k = 0..K-1.
After trial k the law learns the signal of k+1 from it (the paper's: w_k gives theta_{k+1} by the
law C_{k+1} of rule (9)). The "law" of iteration k is the label of the rule that produced its
signal (C_k for the paper's law; "-" for k = 0).

A SetRunner owns what is one set's: its backend, its supervisor and return move, its log writer,
its law and records. What the sets share (the stop flag, the summary and index, the observer, the
pacing chosen, the resume state) is the session's (ailc_hw.session), read through self.session.
Serially one runner runs every set in turn on the one backend; side by side (ailc_hw.parallel_sets)
each set has a runner of its own on a thread of its own. theta_{k+1} is on disk as soon as trial
k is learned from.
"""

from __future__ import annotations

import json
import logging
import time

import numpy as np

from . import laws, learning
from .config.experiment import TrialSet
from .estimators import dirty_derivative_offline, smoother_derivative
from .hal import HALState
from .loop import TrialTiming, run_blocks, run_cycles
from .measures import e_sum, reset_condition
from .pacing import stall_note
from .persist import save_arrays, save_learned, write_index
from .realtime import gc_frozen
from .reset_move import SETTLED, ReturnMove
from .safe_files import ensure_dir
from .safety import Supervisor, Trip, TripReason
from .session_types import (
    STOP_LOG_LOST,
    STOP_SIBLING,
    Interrupted,
    LogLost,
    ResetConditionError,
    SetResult,
    SiblingStopped,
    TripError,
)
from .telemetry.trial_log import end_of_trial_payload
from .trial import TrialController, fill_skipped

log = logging.getLogger("ailc_hw.session")


class SetRunner:
    """Runs the trials of a set on one backend, for the session that shares the run."""

    def __init__(self, session, backend, telemetry=None):
        self.session = session
        # what the run fixes, the same for every set (never reassigned by the session)
        self.exp, self.robot, self.ref, self.units = session.exp, session.robot, session.ref, \
            session.units
        self.dt, self.theta_star, self.out_dir = session.dt, session.theta_star, session.out_dir
        self.pacing, self.clock, self.policy = session.pacing, session.clock, session.policy
        self.stop = session.stop  # one flag for every set: set by the signal handlers
        self.warm_smoother = True  # _warm_up_between_trials loads scipy's smoother first
        # this set's own
        self.backend = backend
        self.supervisor = Supervisor(self.robot, self.dt)
        self.move = ReturnMove(self.robot, self.exp.reset, self.supervisor, self.dt)
        self.log_lost: str | None = None
        self._set_index = 0
        self._first_start_pending = False  # the first move's start is placed (reset.mode move)
        self._move_note = None
        self.trials_started = 0  # a run that started none may be undone (ailc_hw.run_dir)
        self.made: list = []  # the set folders and first arrays this runner made
        self.attach_telemetry(telemetry)

    # --- between trials -----------------------------------------------------------------------------
    def attach_telemetry(self, telemetry) -> None:
        """The run's log writer (ailc_hw.telemetry.process.Telemetry), or None."""
        self.telemetry = telemetry
        self._telemetry = telemetry  # kept for the final stop after a writer's death
        if telemetry is not None:
            telemetry.on_death = self._on_log_lost  # called from its watcher thread

    def _on_log_lost(self) -> None:
        if not self.session.log_optional:
            self.session._log_lost_why.append(self._telemetry.died)
            self.stop[0] = STOP_LOG_LOST  # the loop ends the trial within one cycle

    def _check_stop(self) -> None:
        if self.stop[0] == STOP_LOG_LOST:
            why = self.session._log_lost_why
            raise LogLost(why[0] if why else self._telemetry.died)
        if self.stop[0] == STOP_SIBLING:
            raise SiblingStopped()
        if self.stop[0]:
            raise Interrupted(int(self.stop[0]))
        if self.telemetry is not None and self.telemetry.died:  # with log_optional: go on
            self.log_lost = self.telemetry.died
            log.warning("%s: going on without logs (--continue-without-log)", self.log_lost)
            self.session.report.log_lost(self.log_lost)
            self.telemetry = None

    def _place(self, k: int, q: np.ndarray) -> np.ndarray:
        """Simulator resets: put the arm on the reference (exact) or near it (perturbed)."""
        q0 = self.ref.q[0].copy()
        qd0 = self.ref.qd[0].copy()
        r = self.exp.reset
        if r.mode == "perturbed" and r.perturbation_rad > 0:
            # drawn from (seed, set, k) alone: the same start alone, resumed or beside other sets
            rng = np.random.default_rng([r.seed, self._set_index, k])
            d = rng.normal(size=q0.shape)
            q0 += d / np.linalg.norm(d) * r.perturbation_rad * rng.uniform() ** (1 / q0.size)
        if not self.backend.can_place:
            raise ResetConditionError(f"reset.mode = {r.mode} needs a simulator; use reset.mode = "
                                      "move on this backend")
        self.backend.set_state(q0, qd0)
        self.backend.read_encoders(q)
        return qd0

    def _return_move(self, k: int, q: np.ndarray, tau: np.ndarray, timing: TrialTiming) -> np.ndarray:
        """Move back to q_d(0) and settle, under the supervisor; returns the estimated q'(0).
        Runs enabled and ends enabled, and the trial's cycles follow at once: nothing here may
        pause between two cycles (a bridge's command watchdog is ~5 ms), so the move's record is
        logged after the trial (self._move_note)."""
        self.backend.read_encoders(q)
        slots = self.move.plan_from(q.copy(), self.ref.q[0])
        move_timing = TrialTiming.allocate(slots)
        self.supervisor.arm(self.backend.last_command)
        code = run_cycles(self.backend, self.move.cycle, slots, self.dt, self.pacing, move_timing,
                          q, tau, self.session.spin_us, self.stop, self.policy,
                          clock=self.clock)
        self._check_stop()
        if code == SETTLED:
            self._move_note = (k, self.move.T, move_timing.cycles)
            return self.move.vel.copy()
        if code == 0:
            code = TripReason.SETTLE_TIMEOUT
            self.supervisor.info[:2] = (0, self.exp.reset.settle_timeout_s)
        raise TripError(self._trip(code, move_timing, "reset move"))

    def _place_first_start(self) -> None:
        """A simulated arm starts off the reference, at rest: the first move is real. Placed just
        before the first enable, not at the session's start: with a wall-clock plant behind a
        disabled bridge the arm would fall through the warm-ups in between (amplifiers off)."""
        if not getattr(self, "_first_start_pending", False):
            return
        self._first_start_pending = False
        draw = self.session._rng.uniform(-1, 1, self.robot.n)
        q0 = self.ref.q[0] + draw * self.exp.reset.perturbation_rad
        self.backend.set_state(q0, np.zeros(self.robot.n))

    def _trip(self, code: int, timing: TrialTiming, phase: str) -> Trip:
        if code == TripReason.TIMING:
            self.supervisor.info[:2] = (0, timing.misses)
        if code in (TripReason.BACKEND, TripReason.READ_TIMEOUT):
            self.supervisor.info[:2] = (0, 0.0)
        why = timing.backend_error
        if code == TripReason.READ_TIMEOUT and self.pacing != "none":
            why += stall_note(self.session.pacing_choice, self.backend.simulated)
        return self.supervisor.trip(code, timing.last_slot, phase, why)

    def _trial_metadata(self, tset: TrialSet, k: int) -> dict:
        return {"config": {"json": json.dumps(self.exp.model_dump())},
                "trial": {"set": tset.name, "k": str(k), "law": tset.law,
                          "tau_b": repr(tset.tau_b_s),
                          "tau_f": repr(tset.tau_f_s), "dt": repr(self.dt),
                          "backend": self.backend.name, "units": self.exp.units,
                          "pacing": str(self.session.pacing),
                          "theta_star": repr(self.theta_star), **self.session._run_meta}}

    def _end_trial_log(self, tset, k, law, law_switched, theta, w_prev, timing, trip,
                       trial_file, ctl) -> None:
        if self.telemetry is None:
            return
        q_tilde = None if trip is not None else self.ref.q - fill_skipped(ctl.q_log, timing.ran)
        self.telemetry.end_trial(end_of_trial_payload(
            tset.name, k, law, law_switched, theta, w_prev, self.dt, timing, trip, q_tilde))
        entry = {"set": tset.name, "k": k, "tau_b": tset.tau_b_s, "tau_f": tset.tau_f_s,
                 "file": str(trial_file.relative_to(self.out_dir))}
        with self.session._lock:  # the sets side by side share the list and the file
            write_index(self.out_dir, self.session.index, entry, [s.name for s in self.exp.sets])

    def _backend_counters(self) -> dict:
        return self.backend.counter_snapshot()

    def _warm_up_between_trials(self, ctl: TrialController) -> None:
        """Load the off-line estimators' compiled code now (seconds, the first time in a process,
        holding the GIL) rather than in the first pause between trials: an emulated bridge on a
        thread of this process would miss its heartbeats there. Sets side by side (unpaced, no
        bridge thread) leave the smoother's import to a thread of its own (warm_smoother False,
        parallel_sets.run_side_by_side) while their first trials run."""
        rows = min(64, ctl.qbar_log.shape[0])
        if self.warm_smoother:
            smoother_derivative(np.zeros_like(ctl.qbar_log[:rows]), self.dt,
                                self.exp.learning.smoother_window_s)
        self._estimate_w(np.zeros_like(ctl.qbar_log[:rows]))

    def _estimate_w(self, qbar: np.ndarray) -> np.ndarray:
        lcfg = self.exp.learning
        if lcfg.w_estimator == "dirty_derivative":
            return dirty_derivative_offline(qbar, lcfg.rho_w, self.dt, output_zero_start=True)
        return smoother_derivative(qbar, self.dt, lcfg.smoother_window_s)

    # --- one trial ----------------------------------------------------------------------------------
    def _run_trial(self, name: str, k: int, ctl: TrialController, law: laws.LearningLaw,
                   q: np.ndarray, tau: np.ndarray, timing: TrialTiming) -> tuple[int, dict]:
        """Bring the arm to the start (move or place), check (10), enable and run the trial's
        cycles; the backend is disabled on every way out. Returns the loop's code and statistics."""
        exp = self.exp
        # from enable to the first cycle, and from the move's last cycle to the trial's first,
        # nothing may pause (a bridge's watchdog is ~5 ms): the collector is frozen first, what
        # the trial needs is made ready before enable (records cleared, timing reset), and only
        # condition (10), the trial's noise and the supervisor's arming happen in between; the
        # move is logged after the trial. Every pause (learning, persisting, logging) is taken
        # disabled. (Unpaced, the full collection first is not worth its time; the freeze still
        # is: an emulated bridge's heartbeat is wall-clock even in lockstep.)
        self._move_note = None
        with gc_frozen(exp.realtime.freeze_gc, collect=self.pacing != "none"):
            try:
                ctl.begin(law.theta, law.u_ff, self.backend.last_command)
                timing.reset()
                if exp.reset.mode == "move":
                    self._place_first_start()
                    self.backend.enable()
                    qd0 = self._return_move(k, q, tau, timing)
                else:
                    qd0 = self._place(k, q)
                lhs = reset_condition(self.ref.q[0] - q, self.ref.qd[0] - qd0)
                if lhs > exp.reset.delta_q:
                    raise ResetConditionError(
                        f"trial k={k} refused: condition (10) max(|qtilde(0)|, |qtilde'(0)|) = "
                        f"{lhs:.4g} > delta_q = {exp.reset.delta_q} (reset.delta_q); bring the "
                        "arm closer to q_d(0) or relax reset.delta_q")
                self.trials_started += 1
                self.backend.start_trial(k, ctl.slots)  # e.g. the simulator's noise and faults
                self.supervisor.arm(self.backend.last_command)  # the move ran on it
                if exp.reset.mode != "move":
                    self.backend.enable()
                counters_before = self._backend_counters()
                wall = time.perf_counter()
                if self.pacing == "none" and self.backend.runs_blocks():
                    code = run_blocks(self.backend, ctl.cycle_args(q, tau), ctl.slots, timing,
                                      tau, self.stop)
                else:
                    code = run_cycles(self.backend, ctl.cycle, ctl.slots, self.dt, self.pacing,
                                      timing, q, tau, self.session.spin_us, self.stop,
                                      self.policy, ctl.stamp, self.clock)
            finally:
                self.backend.disable()
        if self._move_note is not None:
            log.info("trial k=%d: return move %.2f s, settled after %d cycles, peak speed %s rad/s",
                     *self._move_note, np.round(self.move.peak_speed, 3))
        wall = time.perf_counter() - wall
        log.info("set %s trial k=%d: started with condition (10) %.3g <= %.3g", name, k, lhs,
                 exp.reset.delta_q)
        stats = {"backend": self.backend.name, "pacing": self.pacing,  # a resume may change them
                 "cycles": timing.cycles, "deadline_misses": timing.misses,
                 "supervisor_clamps": self.supervisor.clamps,
                 "torque_clamps": int(self.backend.clamp_count),
                 "wall_s": round(wall, 4), **timing.statistics()}
        counters = self._backend_counters()
        if counters:
            stats["backend_counters"] = {key: counters[key] - counters_before.get(key, 0)
                                         for key in counters}
        return code, stats

    def _measure_trial(self, ctl: TrialController, timing: TrialTiming,
                       k: int) -> tuple[dict, laws.FinishedTrial]:
        """Between trials: e_sum and the per-joint sups from the recorded trial, and the trial as
        the laws take it, with w_k, the off-line estimate of qbar'."""
        q_tilde = self.ref.q - fill_skipped(ctl.q_log, timing.ran)
        q_tilde_dot = smoother_derivative(q_tilde, self.dt, self.exp.learning.smoother_window_s)
        qbar = fill_skipped(ctl.qbar_log, timing.ran)
        w = self._estimate_w(qbar)
        measured = {"e_sum": e_sum(q_tilde), "sup_qtilde": np.max(np.abs(q_tilde), axis=0).tolist(),
                    "sup_qtilde_dot": np.max(np.abs(q_tilde_dot), axis=0).tolist(),
                    "sup_w": learning.sup_norm(w)}
        return measured, laws.FinishedTrial(k, qbar, w, measured["sup_w"], measured["e_sum"])

    # --- one set ------------------------------------------------------------------------------------
    def run_set(self, tset: TrialSet) -> SetResult:
        exp = self.exp
        c = exp.controller
        res = SetResult(tset.name, tset.tau_b_s, tset.tau_f_s, tset.law)
        self.session.sets.append(res)
        names = [s.name for s in exp.sets]
        self._set_index = (names.index(tset.name) if tset.name in names
                           else len(self.session.sets) - 1)
        self.backend.start_set(self._set_index)
        set_dir = self.out_dir / tset.name
        if ensure_dir(set_dir):  # a link to a directory is refused, never written into
            self.made.append(set_dir)
        ctl = TrialController(self.ref.q, self.ref.qd, self.units, c.kp, c.kd, c.sigma,
                              exp.estimator.rho_nu, self.dt, self.supervisor)
        timing = TrialTiming.allocate(ctl.slots)
        q = np.zeros(self.robot.n)
        tau = np.zeros(self.robot.n)
        law = laws.build(tset.law, exp, laws.LawContext(self.dt, ctl.slots, self.robot.n,
                                                        tset.tau_b_s, tset.tau_f_s,
                                                        self.theta_star, c.sigma))
        ctl.warm_up()
        self._warm_up_between_trials(ctl)
        if exp.reset.mode == "move":
            self.move.warm_up(self.ref.q[0])
        if self.telemetry is not None:
            ctl.attach_ring(self.telemetry.ring)
        w_prev = None
        prev_label = "-"
        k_first = 0
        st = self.session.resume.get(tset.name)
        if st is not None:  # go on from the learned state of a stopped run (ailc_hw.resume)
            res.iterations, res.frozen_at, res.trips = st.iterations, st.frozen_at, st.trips or []
            if st.law is not None:
                law = st.law
            k_first = st.k_start  # k_next, or past the tripped trials kept after it
            prev_label = res.iterations[-1]["law"] if res.iterations else "-"
            log.info("set %s: resumed at k=%d", tset.name, k_first)
        if k_first == 0:
            made = save_arrays(set_dir, 0, law.state()[0])
            self.made += [set_dir / f"{name}_00.npy" for name in made]
        for k in range(k_first, exp.iterations):
            self._check_stop()
            trial_file = set_dir / f"trial_{k:02d}.mcap"
            if self.trials_started == 0:  # undone if it never starts (ailc_hw.run_dir.undo)
                self.made.append(trial_file)
            if self.telemetry is not None:
                ctl.stamp[2] = self.telemetry.begin_trial(trial_file, self._trial_metadata(tset, k),
                                                          self.session._robot_yaml, ctl.slots)
            # a bar inside the trial only when nothing is paced: its render thread takes the GIL
            ctl.stamp[3] = 0.0
            self.session.report.trial_started(tset.name, k, ctl.slots,
                                      ctl.stamp if self.pacing == "none" else None)
            code, stats = self._run_trial(tset.name, k, ctl, law, q, tau, timing)
            self._check_stop()
            trip = self._trip(code, timing, "trial") if code else None  # one record, logged twice
            label = law.label
            self._end_trial_log(tset, k, label, label != prev_label, law.theta, w_prev, timing,
                                trip, trial_file, ctl)
            prev_label = label
            if trip is not None:
                log.error("set %s trial k=%d: %s", tset.name, k, trip)
                res.trips.append({"k": k, **trip.as_dict()})
                res.iterations.append({"k": k, "tripped": trip.as_dict(), "law": label,
                                       **law.record(), **stats})
                self.session.write_summary()
                self.session.report.trial_tripped(tset.name, k, trip)
                if not exp.safety.continue_after_trip or self.backend.state is HALState.FAULT:
                    raise TripError(trip)  # a faulted device is never re-enabled by the loop
                continue  # the signal stays: nothing is learned from a tripped trial
            # --- between trials: measure, learn, persist ---------------------------------------------
            measured, finished = self._measure_trial(ctl, timing, k)
            w_prev = finished.w
            record = {"k": k, **measured, "law": label, **law.record(), **stats}
            res.iterations.append(record)
            law.learn(finished)
            if law.frozen and res.frozen_at is None:
                res.frozen_at = k + 1
            arrays, meta = law.state()
            save_learned(set_dir, k + 1, tset.law, arrays, meta, record, self.session.write_summary)
            log.info("set %s trial k=%d: e_sum %.6g, sup|w| %.4g, next law %s", tset.name, k,
                     record["e_sum"], measured["sup_w"], law.label)
            self.session.report.trial_learned(tset.name, record)
        res.ended = "completed"
        return res
