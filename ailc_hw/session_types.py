"""What a session reports: the ways it ends early (as exceptions) and the record of one set."""

from __future__ import annotations

import signal
from dataclasses import dataclass, field

from .safety import Trip


class ResetConditionError(RuntimeError):
    """Condition (10) does not hold at the start of a trial: the trial is refused."""


class TripError(RuntimeError):
    def __init__(self, trip: Trip):
        super().__init__(str(trip))
        self.trip = trip


class Interrupted(Exception):
    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


class LogLost(Exception):
    """The telemetry writer died and the run was not told to go on without logs."""


class SiblingStopped(Exception):
    """Another set running beside this one ended the session (ailc_hw.parallel_sets)."""


STOP_LOG_LOST = 1 << 20  # in Session.stop: not a signal number
STOP_SIBLING = 1 << 21  # in Session.stop: a set beside this one ended the session


@dataclass
class SetResult:
    name: str
    tau_b: float
    tau_f: float
    law: str = "paper"
    iterations: list = field(default_factory=list)
    frozen_at: int | None = None  # first k whose signal came from a frozen law (L2 of (9))
    trips: list = field(default_factory=list)
    ended: str = "running"

    def as_dict(self) -> dict:
        return {"name": self.name, "tau_b": self.tau_b, "tau_f": self.tau_f,
                "law": self.law, "frozen_at": self.frozen_at, "ended": self.ended,
                "trips": self.trips,
                "iterations": self.iterations}
