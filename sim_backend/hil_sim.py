# Sources: Quanser HIL SDK documentation (docs.quanser.com hil_* pages) and the stand-in
# (sim_backend/quanser_standin, each behaviour cited there; docs/quanser-standin.md)
"""The paper's rig without the rig: the quanser backend, unchanged, on the Quanser stand-in
(``ailc_hw.sim.quanser_standin``, reached through ``sdk.load(prefix=STANDIN)``: the same import
statements as the real SDK) with the analytic plant wired to its board (quanser_rig). ``--board sim``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ailc_hw.clock import HOST_CLOCK, SimulatedHostClock
from ailc_hw.drivers.quanser_hil.backend import QuanserHILBackend
from ailc_hw.drivers.quanser_hil.sdk import STANDIN, load

from .quanser_rig import QuanserRig

FAULT_KINDS = ("estop", "limit")


# source: Quanser HIL SDK (docs.quanser.com, hil_* functions), as modelled and cited in quanser_standin/
class SimulatedQuanserBackend(QuanserHILBackend):
    """The quanser backend plus the simulator's controls (exact resets, per-trial noise), reached
    through the rig's plant."""

    name = "quanser (emulated board)"
    simulated = True
    can_place = True

    def __init__(self, robot, cfg, rate_hz, rig: QuanserRig, calibration_path):
        # the SDK as EX's examples import it (`from quanser.hardware import HIL`), under the
        # stand-in's prefix: docs/quanser-standin.md, PKG and EX
        super().__init__(robot, cfg, rate_hz, load(prefix=STANDIN), calibration_path)
        self.rig = rig
        if isinstance(rig.clock, SimulatedHostClock):  # a virtual board: the loop keeps its time
            self.loop_clock = rig.clock

    def set_state(self, q, qd) -> None:
        self.rig.plant.set_state(q, qd)

    def start_set(self, index: int) -> None:
        self.rig.plant.start_set(index)

    def start_trial(self, k: int, cycles: int) -> None:
        self.rig.plant.start_trial(k, cycles)

    def warm_up(self) -> None:
        self.rig.plant.warm_up()

    def hold_arm_at(self, q) -> None:
        """The operator holds the arm at q (calibration): place it there at rest."""
        self.set_state(q, np.zeros(len(q)))

    def release(self) -> None:
        # unplugged: the next rig's board takes its place (PKG: `close()` is a no-op without a card)
        self.rig.detach()


def parse_board_fault(spec: str, rig: QuanserRig) -> None:
    """CALL:AFTER:CODE (the call raises HILError(-CODE) after AFTER successful ones), or
    estop:SAMPLE / limit:SAMPLE (that input goes active at the board's sample SAMPLE)."""
    # a call's HILError(-CODE): Quanser's PKG `HILError(result)` for result < 0, codes from ERR
    # (docs/quanser-standin.md, "short name" table; quanser_errors.h as reproduced there)
    parts = spec.split(":")
    try:
        if parts[0] in FAULT_KINDS and len(parts) == 2:
            rig.at_sample(int(parts[1]), parts[0])
            return
        if len(parts) == 3:
            rig.inject(parts[0], int(parts[2]), int(parts[1]))
            return
    except ValueError:
        pass
    raise ValueError(f"--board-fault {spec!r}: CALL:AFTER:CODE (e.g. task_read:500:111) or "
                     f"estop:SAMPLE / limit:SAMPLE")


def emulated(request, cfg, clock=None, history: bool = False):
    """(backend, rig) on a fresh board; the board's clock is ``clock``, or a simulated host
    (virtual: as fast as the host computes) unless --board-clock wall. ``history`` keeps every
    interval of the board's outputs (tests)."""
    opts = request.options
    if clock is None:
        clock = HOST_CLOCK if opts.get("board_clock") == "wall" else SimulatedHostClock()
    rig = QuanserRig(request.robot, request.exp.plant, 1.0 / request.exp.rate_hz, cfg, clock,
                     history)
    path = Path(opts.get("calibration") or Path(request.out_dir) / "calibration.json")
    backend = SimulatedQuanserBackend(request.robot, cfg, request.exp.rate_hz, rig, path)
    return backend, rig


def build_emulated(request):
    """The registry's --board sim: calibrated in-process (the simulated operator holds the arm at
    the calibration pose), closed again for the session to open; faults armed after that."""
    cfg = request.config
    backend, rig = emulated(request, cfg)
    backend.open()
    backend.hold_arm_at(np.radians(cfg.calibration_pose_deg))
    backend.calibrate()
    backend.close()
    for spec in request.options.get("board_faults") or []:
        parse_board_fault(spec, rig)
    return backend
