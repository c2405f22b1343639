"""The driver's side of calibration: the zero offsets, and the evidence that they still hold
(calibration.py keeps the file and its rules).

The zero offsets are trusted only while the counters are continuous. A reboot (a BOOT heartbeat,
or counts that jumped since the last clean close) or a restart of the counters after an encoder
fault (protocol 1.2: EMCY 0x0000 with detail COUNTERS_RESTARTED) invalidates the calibration file
on disk until `ailc-hw calibrate` runs again, and only a session whose calibration was valid and
that closed without a fault records its last counts.

A mixin of CanBridgeBackend (backend.py): it uses the counts the frame layer keeps (_pos) and its
reboot evidence (rebooted).
"""

from __future__ import annotations

import numpy as np

from ailc_hw.hal import HALState

from ..calibration import Calibration, CalibrationError, from_pose

COUNTERS_RESTARTED = ("the bridge restarted its encoder counters at zero after an encoder fault "
                      "(EMCY 0x0000, detail 0x0001: a position left the int24 field and was lost); "
                      "its counts no longer match the calibration: hold the arm at the reference "
                      "pose and run `ailc-hw calibrate --backend can` again")


class CalibratedCounts:
    # counts to radians through _offset: frame_kernels.counts_to_rad, in the driver's read

    def load_calibration(self) -> None:
        """Refuse unless a calibration exists and the counters have not restarted since."""
        self.calibration = None
        cal = Calibration.load(self.calibration_path, joints=self.robot.n)  # refuses an invalid one
        reason = None
        if self.counters_restarted:
            reason = COUNTERS_RESTARTED
        elif self.rebooted:
            reason = ("the bridge sent a BOOT heartbeat: it rebooted and its counters restarted; "
                      "run `ailc-hw calibrate --backend can` again")
        jump = np.abs(self._pos - np.asarray(cal.last_counts))
        if reason is None and np.any(jump > self.cfg.discontinuity_counts):
            j = int(np.argmax(jump))
            reason = (f"encoder counter discontinuity on joint {j + 1} ({int(jump[j])} counts since "
                      "the last clean close): the bridge rebooted or the arm was moved unpowered; "
                      "hold the arm at the reference pose and run `ailc-hw calibrate --backend can`"
                      " again")
        if reason is not None:
            cal.invalidate(reason, self.calibration_path)  # stays invalid: no later run heals it
            raise CalibrationError(reason)
        self.calibration = cal
        self._offset[:] = cal.zero_offset_counts

    def _void_calibration(self) -> None:
        """The counters restarted since the calibration was checked: its file is marked invalid
        (it stays so until `ailc-hw calibrate`), whatever the next open's counts look like."""
        self._calibration_error = COUNTERS_RESTARTED
        self.calibration = None
        try:
            Calibration.load(self.calibration_path).invalidate(COUNTERS_RESTARTED,
                                                               self.calibration_path)
        except CalibrationError:
            pass  # none, or already invalid

    def _save_last_counts(self) -> None:
        """At close: the counts this session trusted, for the next open's continuity check (none
        after the counters restarted: the calibration is voided instead)."""
        if self.counters_restarted:
            self._void_calibration()
        clean = (self.calibration is not None and self._calibration_error is None
                 and not self.rebooted and self.state is not HALState.FAULT)
        if clean and self._bus is not None:
            self.calibration.last_counts = [int(v) for v in self._pos]
            self.calibration.save(self.calibration_path)

    def calibrate(self) -> Calibration:
        """Record zero offsets with the arm held at cfg.calibration_pose_deg (drives disabled)."""
        if self.state.value == "closed":
            self.open()
        self._exchange(0, np.zeros(6))
        cal = from_pose(
            self.robot, self._pos.copy(), self.cfg.calibration_pose_deg,
            {"base_id": self.cfg.base_id, "node_id": self.cfg.node_id,
             "channel": self.cfg.channel, "interface": self.cfg.interface})
        cal.save(self.calibration_path)
        self.calibration = cal
        # new offsets, taken on the counters as they are now: valid whatever happened before
        self._offset[:] = cal.zero_offset_counts
        self._calibration_error = None
        self.rebooted = False
        self.counters_restarted = False
        return cal
