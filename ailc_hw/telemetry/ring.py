"""The shared-memory ring: rows of float64 the compiled cycle writes, a separate process reads.

The cycle writes a row, then advances head; the reader reads head, then the rows before it, then
advances tail (x86 and ARM64 keep these stores ordered for a single writer / single reader of
aligned words). A full ring never blocks the cycle: the row is dropped and counted."""

from __future__ import annotations

from multiprocessing import shared_memory

import numpy as np
from numba import njit

N_JOINTS = 6
COL_SLOT, COL_T, COL_START_NS, COL_LATENESS_NS, COL_THETA, COL_TRIAL = 0, 1, 2, 3, 4, 5
COL_Q = 6
COL_QD = COL_Q + N_JOINTS
COL_QBAR = COL_QD + N_JOINTS
COL_NU = COL_QBAR + N_JOINTS
COL_TAU = COL_NU + N_JOINTS
N_COLS = COL_TAU + N_JOINTS
HEAD, TAIL, OVERFLOW = 0, 1, 2


class SharedRing:
    def __init__(self, capacity: int, name: str | None = None):
        self.capacity = int(capacity)
        size = 8 * (self.capacity * N_COLS + 4)
        if name is None:
            self.shm = shared_memory.SharedMemory(create=True, size=size)
            self.owner = True
        else:
            self.shm = shared_memory.SharedMemory(name=name)
            self.owner = False
        self.header = np.ndarray((4,), np.int64, self.shm.buf, 0)
        self.rows = np.ndarray((self.capacity, N_COLS), np.float64, self.shm.buf, 32)
        if self.owner:
            self.header[:] = 0

    @property
    def name(self) -> str:
        return self.shm.name

    def close(self) -> None:
        del self.header, self.rows
        self.shm.close()
        if self.owner:
            self.shm.unlink()


@njit(cache=True)
def push_row(rows, header, slot, t, stamp, theta, q, q_d, qbar, nu, tau):
    """One row per cycle, from inside the compiled cycle; returns False when the ring was full.
    stamp = (cycle start [ns], lateness [ns], trial number): the number tells the writer where a
    trial's rows end, whatever order it reads its commands in."""
    cap = rows.shape[0]
    if cap == 0:  # telemetry off
        return True
    head = header[HEAD]
    if head - header[TAIL] >= cap:
        header[OVERFLOW] += 1
        return False
    r = rows[head % cap]
    r[COL_SLOT] = slot
    r[COL_T] = t
    r[COL_START_NS] = stamp[0]
    r[COL_LATENESS_NS] = stamp[1]
    r[COL_THETA] = theta
    r[COL_TRIAL] = stamp[2]
    for j in range(q.shape[0]):
        r[COL_Q + j] = q[j]
        r[COL_QD + j] = q_d[j]
        r[COL_QBAR + j] = qbar[j]
        r[COL_NU + j] = nu[j]
        r[COL_TAU + j] = tau[j]
    header[HEAD] = head + 1
    return True
