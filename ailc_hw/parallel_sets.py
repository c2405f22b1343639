"""The experiment's sets side by side, one thread each.

The sets are independent experiments: each trial starts from its own reset, the simulator's noise
and the perturbed starts are drawn from (seed, set, k) alone, and each set starts at plant time 0.
So on a simulator with a core per set they can run at once and give what they give one after the
other, to the bit (tested). Threads rather than processes: the compiled blocks of an unpaced trial
(ailc_hw.sim.lockstep) release the GIL, so the trials overlap, while the imports, the compiled
kernels, the reference and the signal handlers are the process's once (a spawned process would
pay ~2 s of start-up per set on this kind of machine, a set's trials take ~3.6 s).

Each set runs on a runner of its own (ailc_hw.set_runner.SetRunner: its backend, built like the
first, its supervisor, return move, log writer, law and records), on a thread of its own; the stop
flag, the observer, summary.json, index.json and session.log are the session's. A set that ends the session
(a trip, a lost log, an exception) stops the others within one block: the first end is the
session's, and the others record that they were stopped by it."""

from __future__ import annotations

import os
import sys
import threading

from .session_types import STOP_SIBLING, SiblingStopped
from .set_runner import SetRunner


def load_smoother() -> None:
    """Import the smoother's module (scipy.signal); a failure is left to the set that needs it,
    whose own import then raises it."""
    try:
        import scipy.signal  # noqa: F401
    except ImportError:
        pass


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def why_serial(exp, backend, pacing: str, sets: list, dashboard: bool,
               cores: int | None = None) -> str | None:
    """Why these sets must run one after the other, or None if they may run side by side."""
    cores = usable_cores() if cores is None else cores
    if len(sets) < 2:
        return "one set"
    if pacing != "none":
        return f"the loop is paced ({pacing}): each set would take a core from the other's deadlines"
    if exp.reset.mode == "move":
        return "reset.mode = move: each trial starts where the last one ended, on one arm"
    if not backend.sets_side_by_side:
        return (f"backend {backend.name}: one device, or a simulator on the wall clock, with "
                "injected faults or stepping every cycle through the HAL")
    if dashboard:
        return "a live dashboard shows one trial at a time"
    if cores < 2:
        return f"{cores} core for {len(sets)} sets"
    return None


def run_side_by_side(session, sets: list) -> None:
    """Run sets[0] on the session's own runner and sets[i] on a runner of lane i-1 (its backend
    and log writer), one thread each, and wait for all. The first set to end the session re-raises
    its exception here (the session records it as it does serially); the sets it stopped are
    marked so."""
    if len(session.lanes) + 1 != len(sets):
        raise ValueError(f"{len(sets)} sets for {len(session.lanes) + 1} backends")
    session.runners[1:] = [SetRunner(session, b, t) for b, t in session.lanes]
    for b, _ in session.lanes:  # the session opened and warmed its own
        b.open()
        b.warm_up()
    first: list[tuple[str, BaseException]] = []  # (set, how it ended), in the order they ended
    lock = threading.Lock()

    def run(runner, tset) -> None:
        try:
            runner.run_set(tset)
        except SiblingStopped:
            pass  # ended by another set: that set's end is the session's
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            with lock:
                first.append((tset.name, exc))
            if not session.stop[0]:
                session.stop[0] = STOP_SIBLING  # the others end within one block

    for tset in sets:
        session.report.set_started(tset.name, tset.tau_b_s, tset.tau_f_s)
    if "scipy.signal" not in sys.modules:
        # its import (~1.5-2 s) while the first trials run: in a set's warm-up both sets waited
        # on it with a core idle; the compiled blocks release the GIL, so now they overlap
        for runner in session.runners:
            runner.warm_smoother = False
        threading.Thread(target=load_smoother, name="ailc-hw-import-smoother", daemon=True).start()
    threads = [threading.Thread(target=run, args=(runner, tset), name=f"ailc-hw-set-{tset.name}",
                                daemon=True) for runner, tset in zip(session.runners, sets)]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():  # with a timeout: the main thread stays free for the signal handlers
            t.join(0.05)
    order = [s.name for s in sets]
    session.sets.sort(key=lambda r: order.index(r.name) if r.name in order else len(order))
    if first:
        ended = {name for name, _ in first}  # these record their own end (the session's text)
        origin, exc = first[0]
        for r in session.sets:
            if r.ended == "running" and r.name not in ended:
                r.ended = f"stopped: set {origin} ended the session ({type(exc).__name__}: {exc})"
        raise exc
