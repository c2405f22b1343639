"""The paper's rig without the rig: the quanser backend, unchanged, on the board emulator (the
analytic plant behind a Quanser HIL board in software). ``--board sim``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ailc_hw.clock import HOST_CLOCK, SimulatedHostClock
from ailc_hw.drivers.quanser_hil.backend import QuanserHILBackend

from .hil_emulator import EmulatedBoard

FAULT_KINDS = ("estop", "limit")


class SimulatedQuanserBackend(QuanserHILBackend):
    """The quanser backend plus the simulator's controls (exact resets, per-trial noise), reached
    through the emulated board's plant."""

    name = "quanser (emulated board)"
    simulated = True
    can_place = True

    def __init__(self, robot, cfg, rate_hz, board: EmulatedBoard, calibration_path):
        super().__init__(robot, cfg, rate_hz, board.api(), calibration_path)
        self.board = board
        if isinstance(board.clock, SimulatedHostClock):  # a virtual board: the loop keeps its time
            self.loop_clock = board.clock

    def set_state(self, q, qd) -> None:
        self.board.plant.set_state(q, qd)

    def start_set(self, index: int) -> None:
        self.board.plant.start_set(index)

    def start_trial(self, k: int, cycles: int) -> None:
        self.board.plant.start_trial(k, cycles)

    def warm_up(self) -> None:
        self.board.plant.warm_up()

    def hold_arm_at(self, q) -> None:
        """The operator holds the arm at q (calibration): place it there at rest."""
        self.set_state(q, np.zeros(len(q)))


def parse_board_fault(spec: str, board: EmulatedBoard) -> None:
    """CALL:AFTER:CODE (the call raises HILError(-CODE) after AFTER successful ones), or
    estop:SAMPLE / limit:SAMPLE (that input goes active at the board's sample SAMPLE)."""
    parts = spec.split(":")
    try:
        if parts[0] in FAULT_KINDS and len(parts) == 2:
            board.events.append((int(parts[1]), parts[0]))
            return
        if len(parts) == 3:
            board.inject(parts[0], int(parts[2]), int(parts[1]))
            return
    except ValueError:
        pass
    raise ValueError(f"--board-fault {spec!r}: CALL:AFTER:CODE (e.g. task_read:500:111) or "
                     f"estop:SAMPLE / limit:SAMPLE")


def emulated(request, cfg, clock=None):
    """(backend, board) on a fresh emulated board; the board's clock is ``clock``, or a
    simulated host (virtual: as fast as the host computes) unless --board-clock wall."""
    opts = request.options
    if clock is None:
        clock = HOST_CLOCK if opts.get("board_clock") == "wall" else SimulatedHostClock()
    board = EmulatedBoard(request.robot, request.exp.plant, 1.0 / request.exp.rate_hz, cfg, clock)
    path = Path(opts.get("calibration") or Path(request.out_dir) / "calibration.json")
    backend = SimulatedQuanserBackend(request.robot, cfg, request.exp.rate_hz, board, path)
    return backend, board


def build_emulated(request, cfg):
    """The registry's --board sim: calibrated in-process (the simulated operator holds the arm at
    the calibration pose), closed again for the session to open; faults armed after that."""
    backend, board = emulated(request, cfg)
    backend.open()
    backend.hold_arm_at(np.radians(cfg.calibration_pose_deg))
    backend.calibrate()
    backend.close()
    for spec in request.options.get("board_faults") or []:
        parse_board_fault(spec, board)
    return backend
