"""Real-time hardening of the control thread. Each step reports what it did or why it could not,
and the run goes on (ros2_control's policy: warn, do not refuse)."""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import threading

MCL_CURRENT, MCL_FUTURE = 1, 2
PR_SET_TIMERSLACK = 29


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


def harden(cfg) -> list[str]:
    """Apply the realtime section of an experiment; returns one message per step."""
    msgs = []
    if cfg.mlockall:
        try:
            if _libc().mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                err = ctypes.get_errno()
                msgs.append(f"mlockall refused ({os.strerror(err)}); raise 'ulimit -l' or run with "
                            "CAP_IPC_LOCK: page faults may add latency")
            else:
                msgs.append("mlockall: memory locked")
        except (OSError, AttributeError) as exc:
            msgs.append(f"mlockall unavailable ({exc})")
    if cfg.cpu >= 0:
        try:
            os.sched_setaffinity(0, {cfg.cpu})
            msgs.append(f"pinned to CPU {cfg.cpu}")
        except (OSError, AttributeError) as exc:
            msgs.append(f"CPU affinity {cfg.cpu} refused ({exc})")
    if cfg.timer_slack_ns > 0:
        try:
            if _libc().prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(cfg.timer_slack_ns), 0, 0, 0) != 0:
                msgs.append(f"timer slack refused ({os.strerror(ctypes.get_errno())})")
            else:
                msgs.append(f"timer slack {cfg.timer_slack_ns} ns")
        except (OSError, AttributeError) as exc:
            msgs.append(f"timer slack unavailable ({exc})")
    if cfg.sched_fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.sched_fifo_priority))
            msgs.append(f"SCHED_FIFO priority {cfg.sched_fifo_priority}")
        except (OSError, AttributeError) as exc:
            msgs.append(f"SCHED_FIFO {cfg.sched_fifo_priority} refused ({exc}); staying SCHED_OTHER "
                        "(grant CAP_SYS_NICE or an rtprio limit in /etc/security/limits.conf)")
    return msgs


def scheduler_name() -> str:
    try:
        policy = os.sched_getscheduler(0)
    except (OSError, AttributeError):
        return "unknown"
    return {getattr(os, "SCHED_FIFO", -1): "SCHED_FIFO", getattr(os, "SCHED_RR", -2): "SCHED_RR",
            getattr(os, "SCHED_OTHER", -3): "SCHED_OTHER"}.get(policy, str(policy))


_GC_HOLDERS = [0, True]  # trials inside gc_frozen now (sets side by side), gc state before
_GC_LOCK = threading.Lock()


@contextlib.contextmanager
def gc_frozen(enabled: bool = True, collect: bool = True):
    """No collection inside a trial: collect (unless told not to) and freeze before, re-enable
    after. Without the collection the freeze costs nothing, and the trial still never pauses for
    the collector (a full pass over a large process can take longer than a heartbeat period).
    Trials on several threads (sets side by side): the first in freezes, the last out thaws."""
    if not enabled:
        yield
        return
    with _GC_LOCK:
        if _GC_HOLDERS[0] == 0:
            _GC_HOLDERS[1] = gc.isenabled()
            if collect:
                gc.collect()
            gc.freeze()
            gc.disable()
        _GC_HOLDERS[0] += 1
    try:
        yield
    finally:
        with _GC_LOCK:
            _GC_HOLDERS[0] -= 1
            if _GC_HOLDERS[0] == 0:
                gc.unfreeze()
                if _GC_HOLDERS[1]:
                    gc.enable()
