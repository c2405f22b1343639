"""The per-cycle arithmetic of the frames, compiled: six torques into the two command frames, the
three feedback frames into six counts, the counts into radians.

The same layout as protocol.py (CMD "<hhhBB", FB "<HbHbBB", little-endian two's complement) and
the same rounding as protocol.torque_to_raw (round half to even, saturated to +-32767); tests
compare them value by value. In Python these were a third of the driver's own time per cycle
(issue 22.7: round() on six floats, two struct calls, six numpy item writes, four small numpy
operations); one compiled call each is about 1 us. Each has its one signature, so the kernels
are compiled (or loaded from numba's cache) at import, and an array of another type is refused
(TypeError) rather than compiled for in the cycle.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba import types as t

from .protocol import INT16_MAX, TORQUE_LSB_NM

# C-contiguous arrays (a little cheaper to pass than any layout), but for q_out, the caller's;
# a frame is a numpy view of its can.Message's data (bytearray), cheaper to pass than the bytearray
_BYTES, _F64, _I64, _ANY_F64 = t.uint8[::1], t.float64[::1], t.int64[::1], t.float64[:]


@njit(t.boolean(_F64, t.int64, t.int64, _BYTES, _BYTES), cache=True)
def pack_command(tau, seq, ctrl, data_a, data_b):
    """tau [N m] (6) -> CMD_A (joints 1-3) and CMD_B (joints 4-6) data, in place, with seq and
    ctrl in bytes 6-7. False, and nothing written, when a torque is not finite."""
    for i in range(6):
        if not np.isfinite(tau[i]):
            return False
    for i in range(6):
        x = tau[i] / TORQUE_LSB_NM
        if x > INT16_MAX:  # saturated before the cast: a float past int64 has no int
            x = INT16_MAX
        elif x < -INT16_MAX:
            x = -INT16_MAX
        word = int(np.rint(x)) & 0xFFFF  # rint: half to even, as Python's round
        data = data_a if i < 3 else data_b
        j = 2 * (i % 3)
        data[j] = word & 0xFF
        data[j + 1] = word >> 8
    data_a[6] = seq
    data_a[7] = ctrl
    data_b[6] = seq
    data_b[7] = ctrl
    return True


@njit(t.void(_BYTES, _I64), cache=True)
def feedback_counts(fb, pos):
    """FB_A/B/C data, 8 bytes each in one buffer (24) -> the six int24 counts, in place."""
    for k in range(3):
        for half in range(2):
            b = 8 * k + 3 * half
            hi = np.int64(fb[b + 2])
            if hi >= 128:  # the high byte is signed
                hi -= 256
            pos[2 * k + half] = (hi << 16) | (np.int64(fb[b]) | (np.int64(fb[b + 1]) << 8))


@njit(t.void(_I64, _I64, _F64, _I64, _ANY_F64, _F64), cache=True)
def counts_to_rad(pos, offset, scale, counts, q_out, q_last):
    """(pos - offset) * scale [rad] into q_out and q_last; pos into counts."""
    for i in range(pos.shape[0]):
        counts[i] = pos[i]
        q = (pos[i] - offset[i]) * scale[i]
        q_out[i] = q
        q_last[i] = q

