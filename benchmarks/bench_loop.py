"""Issue 4 benchmark: paced 1 kHz trials on the sim backend (wall clock), through the real trial
cycle (estimator + controller (3) + supervisor): lateness p50 / p99 / p99.9 / max, miss ratio, and
the cycle's compute time, for each scheduling mode, measured in one run.

The last row is the host's own floor: a ten-line spin loop on the same 1 kHz grid, with no
ailc_hw code, no plant and no cycle, counting misses the same way. Where it misses, no user-space
policy of the loop can do better; compare the rows as ratios measured in one run.

Run: python benchmarks/bench_loop.py [--seconds 60]"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def measure(seconds: float, spin_us: float, fifo: int):
    from ailc_hw.config.experiment import load_experiment
    from ailc_hw.loop import TrialTiming, run_cycles
    from ailc_hw.realtime import gc_frozen, harden, scheduler_name
    from ailc_hw.reference import generate
    from ailc_hw.safety import Supervisor
    from ailc_hw.trial import TrialController
    from ailc_hw.units import controller_units
    from ailc_hw.sim import SimBackend

    exp, robot = load_experiment(ROOT / "configs" / "paper.yaml")
    rt = exp.realtime.model_copy(update={"sched_fifo_priority": fifo, "spin_us": spin_us})
    msgs = harden(rt)
    dt = 1.0 / exp.rate_hz
    ref = generate(robot, exp.reference, dt, exp.trial_duration_s)
    units = controller_units(robot, exp.units)
    c = exp.controller
    sup = Supervisor(robot, dt)
    ctl = TrialController(ref.q, ref.qd, units, c.kp, c.kd, c.sigma, exp.estimator.rho_nu, dt, sup)
    ctl.warm_up()
    sim = SimBackend(robot, exp.plant, dt, clock="wall")
    sim.open()
    sim.warm_up()
    q, tau = np.zeros(6), np.zeros(6)
    from ailc_hw.safety import REASONS

    import time

    lat, comp, misses, slots, trips = [], [], 0, 0, []
    remaining = seconds
    cpu0, wall0 = time.process_time(), time.perf_counter()
    while remaining > 1e-9:
        n = min(ctl.slots, int(round(remaining / dt)))
        sim.set_state(ref.q[0], ref.qd[0])
        sim.start_trial(0, n)
        sim.enable()
        ctl.begin(ctl.theta, ctl.u_ff, sim.last_command)
        timing = TrialTiming.allocate(n)
        with gc_frozen(True):
            code = run_cycles(sim, ctl.cycle, n, dt, "realtime", timing, q, tau, spin_us)
        sim.disable()
        if code:
            trips.append(REASONS.get(code, str(code)))
        lat.append(timing.lateness_ns[timing.ran] / 1e3)
        comp.append(timing.compute_ns[timing.ran] / 1e3)
        misses += timing.misses
        slots += timing.last_slot + 1
        remaining -= n * dt
    cpu = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    sim.close()
    sched = scheduler_name()
    if fifo:  # back to SCHED_OTHER for whatever runs next
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    lat, comp = np.concatenate(lat), np.concatenate(comp)
    return sched, msgs, lat, comp, misses, slots, trips, cpu


def host_floor(seconds: float):
    """Spin to each deadline of a 1 kHz grid and do nothing: lateness and skipped slots."""
    import time

    period, slots = 1_000_000, int(seconds * 1000)
    lat = np.zeros(slots)
    t0 = time.perf_counter_ns() + period
    i = misses = ran = 0
    while i < slots:
        deadline = t0 + i * period
        while (now := time.perf_counter_ns()) < deadline:
            pass
        lat[ran] = (now - deadline) / 1e3
        ran += 1
        late = time.perf_counter_ns() - (deadline + period)
        skipped = int(late // period + 1) if late > 0 else 0
        misses += skipped
        i += 1 + skipped
    return lat[:ran], misses, slots


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0, help="paced seconds per mode")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()},"
          f" kernel {platform.release()}")
    # the spin window is where the sleep's overshoot goes: the rows show what each width buys,
    # and what it costs in CPU (the loop's own process time over wall time)
    modes = [("SCHED_OTHER, sleep + spin 200 us", 200.0, 0),
             ("SCHED_OTHER, sleep + spin 500 us", 500.0, 0),
             ("SCHED_OTHER, pure spin", 1e6, 0),
             ("SCHED_FIFO 80, sleep + spin 200 us", 200.0, 80)]
    print(f"{'mode':<38} {'lateness p50/p99/p99.9/max [us]':>36} {'miss ratio':>11} "
          f"{'compute p50/p99 [us]':>21} {'CPU':>5}  trips")
    for name, spin, fifo in modes:
        sched, msgs, lat, comp, misses, slots, trips, cpu = measure(args.seconds, spin, fifo)
        if fifo and sched != "SCHED_FIFO":
            name += f" (refused: ran {sched})"
        p = np.percentile(lat, [50, 99, 99.9])
        cp = np.percentile(comp, [50, 99])
        print(f"{name:<38} {p[0]:8.1f} {p[1]:8.1f} {p[2]:8.1f} {lat.max():9.0f} "
              f"{misses / max(slots, 1):10.4%} {cp[0]:10.2f} {cp[1]:10.2f} {cpu:5.0%}  {len(trips)} "
              f"{sorted(set(trips)) if trips else ''}")
    lat, misses, slots = host_floor(args.seconds)
    p = np.percentile(lat, [50, 99, 99.9])
    print(f"{'host floor: bare spin, nothing in it':<38} {p[0]:8.1f} {p[1]:8.1f} {p[2]:8.1f} "
          f"{lat.max():9.0f} {misses / slots:10.4%}")


if __name__ == "__main__":
    main()
