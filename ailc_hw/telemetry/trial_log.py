"""What the session tells the telemetry process when a trial ends: learning, events, timing."""

from __future__ import annotations

import numpy as np


def end_of_trial_payload(set_name: str, k: int, law: str, law_switched: bool, theta, w_prev,
                         dt: float, timing, trip) -> dict:
    ran = timing.ran
    events = []
    if law_switched and k > 0:
        events.append({"kind": "law_switch", "slot": 0, "detail": {"law": law}})
    missed = np.flatnonzero(~ran[: timing.last_slot + 1])
    if missed.size:
        events.append({"kind": "deadline_miss", "slot": int(missed[0]),
                       "detail": {"slots": missed.tolist()}})
    if trip is not None:
        events.append({"kind": "trip", "slot": int(timing.last_slot), "detail": trip.as_dict()})
    return {
        # five decimals are what a plot needs (short JSON); numpy arrays cross the queue cheaply
        "learning": {"k": k, "law": law, "dt": dt, "theta": np.round(theta, 5),
                     "w": None if w_prev is None else np.round(w_prev, 5)},
        "events": events,
        "timing": {"slots": np.flatnonzero(ran), "lateness_ns": timing.lateness_ns[ran],
                   "read_ns": timing.read_ns[ran], "compute_ns": timing.compute_ns[ran],
                   "write_ns": timing.write_ns[ran], "misses": timing.misses},
        "set": set_name, "k": k}
