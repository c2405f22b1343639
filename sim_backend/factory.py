"""Registry factory of the sim backend (ailc_hw.backends): the clock follows the pacing."""

from __future__ import annotations

from .backend import SimBackend

# unpaced: the plant steps once per read/write pair; realtime: it follows the wall clock;
# hardware: the wall clock, and the read blocks on an emulated board clock
_CLOCK = {None: "virtual", "none": "virtual", "realtime": "wall", "hardware": "hardware"}


def build(request) -> SimBackend:
    exp = request.exp
    return SimBackend(request.robot, exp.plant, 1.0 / exp.rate_hz, clock=_CLOCK[request.pacing],
                      stepping=request.options.get("stepping") or "blocks")
