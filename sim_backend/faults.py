"""Fault injection for the simulated arm: what goes wrong on real hardware, on purpose."""

from __future__ import annotations

import numpy as np

from ailc_hw.clock import HOST_CLOCK

KINDS = ("slow_cycle", "read_timeout", "nan_encoder", "stuck_encoder", "saturation_storm",
         "encoder_jump")


def parse_inject(spec: str) -> dict:
    """--inject KIND:TRIAL:CYCLE[:DURATION[:JOINT[:VALUE]]] -> a plant.faults entry."""
    parts = spec.split(":")
    if len(parts) < 3 or parts[0] not in KINDS:
        raise ValueError(f"--inject {spec!r}: expected KIND:TRIAL:CYCLE[:DURATION[:JOINT[:VALUE]]] "
                         f"with KIND one of {', '.join(KINDS)}")
    defaults = ["", "0", "0", "1", "1", "0"]
    parts = parts + defaults[len(parts):]
    try:
        return {"kind": parts[0], "trial": int(parts[1]), "cycle": int(parts[2]),
                "duration_cycles": int(parts[3]), "joint": int(parts[4]), "value": float(parts[5])}
    except ValueError:
        raise ValueError(f"--inject {spec!r}: TRIAL, CYCLE, DURATION, JOINT are integers, VALUE a "
                         "number") from None


class FaultSchedule:
    """Which faults are active at (trial, cycle); evaluated before the cycle, outside the kernels."""

    def __init__(self, faults, clock=HOST_CLOCK):
        self.faults = list(faults)
        self.clock = clock  # a slow cycle holds this clock's CPU
        self.trial = None  # faults hit trials only (not the reset move between them)
        self.frozen = {}
        self.counts = {k: 0 for k in KINDS}

    def start_trial(self, k: int) -> None:
        self.trial = k
        self.frozen.clear()

    def end_trial(self) -> None:
        self.trial = None

    def active(self, cycle: int):
        if self.trial is None:
            return
        for f in self.faults:
            if f.trial in (-1, self.trial) and f.cycle <= cycle < f.cycle + f.duration_cycles:
                yield f

    def on_read(self, cycle: int, q_out: np.ndarray, counts: np.ndarray, cpr) -> bool:
        """Corrupt a reading in place; returns True when the read must time out."""
        for f in self.active(cycle):
            j = f.joint - 1
            self.counts[f.kind] += 1
            if f.kind == "read_timeout":
                return True
            if f.kind == "nan_encoder":
                q_out[j] = np.nan
            elif f.kind == "stuck_encoder":
                q_out[j] = self.frozen.setdefault(f, float(q_out[j]))
            elif f.kind == "encoder_jump":
                counts[j] += int(f.value)
                q_out[j] += f.value * 2.0 * np.pi / cpr[j]
        return False

    def on_write(self, cycle: int, disturbance: np.ndarray) -> None:
        disturbance[:] = 0.0
        for f in self.active(cycle):
            if f.kind == "slow_cycle":
                self.counts[f.kind] += 1
                self.clock.busy_wait(f.value * 1e-3)
            elif f.kind == "saturation_storm":
                self.counts[f.kind] += 1
                disturbance[f.joint - 1] += f.value
