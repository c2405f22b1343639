"""Where the loop and the wall-clock simulator get their time.

``HOST_CLOCK`` is the host's CLOCK_MONOTONIC (``perf_counter_ns``) and its sleep: what runs an arm.
``SimulatedHostClock`` is a host in simulation: time moves only when the code reads it, sleeps or
busy-waits, so a timing test (an injected slow cycle, a deadline-policy abort) gives the same cycle
indices on any machine, however loaded. A shared CI host stalls for tens of ms at a time; a test
that must see exactly one injected 4.5 ms overrun cannot run on that clock."""

from __future__ import annotations

import time


class HostClock:
    """The host's monotonic clock, in ns, and its sleep, in s."""

    def __init__(self):
        self.now_ns = time.perf_counter_ns
        self.sleep = time.sleep

    def busy_wait(self, seconds: float) -> None:
        """Hold the CPU for ``seconds`` (an injected slow cycle)."""
        end = self.now_ns() + int(seconds * 1e9)
        while self.now_ns() < end:
            pass


HOST_CLOCK = HostClock()


class SimulatedHostClock:
    """A host clock that advances by ``tick_ns`` at every reading (the host's own work between two
    readings), by exactly the requested time in sleep and busy_wait, and by ``stall`` (a host
    stall, injected by a test). Starts at ``start_ns``."""

    def __init__(self, tick_ns: int = 1_000, start_ns: int = 1_000_000_000):
        if tick_ns < 1:
            raise ValueError("tick_ns must be >= 1, or a spin on this clock never ends")
        self.tick_ns = int(tick_ns)
        self._now = int(start_ns)

    def now_ns(self) -> int:
        self._now += self.tick_ns
        return self._now

    def sleep(self, seconds: float) -> None:
        self._now += max(0, int(seconds * 1e9))

    def busy_wait(self, seconds: float) -> None:
        self.sleep(seconds)

    def stall(self, seconds: float) -> None:
        """The host stops the process for ``seconds`` (a VM steal, a page fault storm)."""
        self.sleep(seconds)
