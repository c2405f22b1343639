"""The HAL over the A465 CAN bridge (protocol v1), on any python-can interface.

One cycle is command out, feedback in: read_encoders sends the pending command pair (CMD_A, CMD_B
with one seq), the bridge applies it and samples the encoders on CMD_B's arrival, and the read
waits for FB_A/B/C of that seq until the receive deadline. write_torques only stores the next
command, which the next read sends at the next deadline: the host's loop timing is the sampling
timing, as the spec intends, at the price of one period of transport delay against the simulator.

The per-cycle path runs on the control thread (no Notifier thread) with two pre-built messages
packed in place, and the feedback's bytes copied into one buffer; the arithmetic of both (torque
to raw, int24 to counts, counts to radians) is compiled (frame_kernels.py). Every unexpected,
stale, mismatched or malformed frame is counted and never raises; the spec's trip conditions and
a lost bus (python-can raising on send or receive: the interface went down) raise BridgeFault (a
HALError), which the HAL turns into FAULT and the loop into a trip. A missed cycle hands back the last sample with its old time stamp: the
supervisor's max_stale_cycles (the spec's K) is the one owner of the missed-sample rule.

Before each send the receive queue is drained (an EMCY, a FAULT heartbeat or an error frame that
arrived since the last feedback trips before any torque goes out), and torque is sent only while
the last known bridge state is ENABLED: never one more period of torque after a fault. Every
judgement is made on the queue as it is now, never on what was known before it was read: enable
drains first (a heartbeat queued during a pause is fresh, a BOOT heartbeat queued there is a
reboot), open judges the newest state of what is queued, and a heartbeat's age is that of the
newest one received, by its arrival on the host's monotonic clock (frame_clock.py: why not its
read time, and why not python-can's Message.timestamp as it stands).

Once enabled, the bridge must stay ENABLED until the host says otherwise: a bridge that reports
anything else (it rebooted, someone else's QUICK_STOP) is a trip, never re-enabled by the next
pair's ENABLE bit. The bridge's command watchdog (5 ms) expires when the host pauses between two
pairs while ENABLED; the host never does (docs/can.md: enabled windows are the loop's cycles
only, every pause is taken disabled), and when it happens all the same the EMCY says how long
the longest pause was.

The modules: this one keeps the frames (packing, dispatch, draining, one exchange) and the
HAL's read/write; handshake.py the states the host drives (open, enable, disable) and the
judgements on them; calibrated.py the zero offsets and the evidence that they still hold.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import can
import numpy as np

from ailc_hw.hal import Backend, HALError

from ..calibration import Calibration
from . import frame_kernels as fk
from . import protocol as p
from .calibrated import COUNTERS_RESTARTED, CalibratedCounts  # noqa: F401 (re-exported)
from .config import CanConfig
from .errors import BridgeFault
from .frame_clock import FrameClock
from .handshake import Handshake

log = logging.getLogger("ailc_hw.can")

COUNTER_NAMES = ("cycles", "missed_cycles", "stale_frames", "pair_errors", "unexpected_ids",
                 "malformed_frames", "bridge_clamps", "error_frames", "heartbeats",
                 "faults_ignored")


def open_bus(cfg: CanConfig) -> can.BusABC:
    """The python-can way: explicit settings where given, python-can's config file and environment
    (CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE) for what is left out."""
    kwargs = {}
    if cfg.interface is not None:
        kwargs["interface"] = cfg.interface
    if cfg.channel is not None:
        kwargs["channel"] = cfg.channel
    if cfg.bitrate is not None:
        kwargs["bitrate"] = cfg.bitrate
    if cfg.fd:
        kwargs["fd"] = True
        if cfg.data_bitrate is not None:
            kwargs["data_bitrate"] = cfg.data_bitrate
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise HALError(f"cannot open CAN bus {kwargs or '(python-can defaults)'}: {exc}") from None


class CanBridgeBackend(Handshake, CalibratedCounts, Backend):
    name = "can"
    pacings = ("realtime",)
    pacing_note = ("a real bridge samples when the host sends a command pair, so only realtime "
                   "deadlines keep the 1/rate grid (unpaced, the reference would play as fast as "
                   "the bus answers)")
    calibratable = True

    def __init__(self, robot, cfg: CanConfig, rate_hz: float, bus: can.BusABC | None = None,
                 calibration_path: str | Path | None = None, now=time.perf_counter):
        super().__init__(robot.n)
        # the host's monotonic clock [s] for every deadline and age: a simulated host's in tests
        # (ailc_hw.clock), so that a bridge on the same clock is judged on the same time
        self.now = now
        if robot.n != 6:
            raise ValueError("the v1 bridge carries exactly six joints")
        self.robot = robot
        self.cfg = cfg
        self.ids = p.Ids(cfg.base_id, cfg.node_id)
        self.rate_hz = float(rate_hz)
        self.load = p.bus_load(rate_hz, cfg.bitrate or 1_000_000, cfg.heartbeat_period_ms / 1e3)
        if self.load.worst > cfg.bus_load_ceiling:
            raise HALError(f"CAN layout refused: worst-case bus load {self.load.describe()} exceeds "
                           f"the ceiling {cfg.bus_load_ceiling:.0%} (bus_load_ceiling); lower "
                           "rate_hz or raise the bitrate")
        self._bus = bus
        self._own_bus = bus is None
        self.calibration_path = Path(calibration_path or cfg.calibration_file).expanduser()
        self.calibration: Calibration | None = None
        self._calibration_error: str | None = "the bridge was never opened"
        self._offset = np.zeros(6, np.int64)
        self._scale = np.ascontiguousarray(robot.rad_per_count, dtype=np.float64)
        self._cmd_a = can.Message(arbitration_id=self.ids.cmd_a, data=bytearray(8),
                                  is_extended_id=False)
        self._cmd_b = can.Message(arbitration_id=self.ids.cmd_b, data=bytearray(8),
                                  is_extended_id=False)
        # numpy views of their data, packed in place (frame_kernels.pack_command)
        self._cmd_a_bytes = np.frombuffer(self._cmd_a.data, np.uint8)
        self._cmd_b_bytes = np.frombuffer(self._cmd_b.data, np.uint8)
        self._fb_ids = self.ids.fb
        self._fb_index = {aid: k for k, aid in enumerate(self._fb_ids)}  # FB_A/B/C -> 0/1/2
        # FB_A/B/C of the pair in flight, 8 bytes each, decoded once all three are in
        self._fb_raw = np.zeros(24, np.uint8)
        view = memoryview(self._fb_raw)
        self._fb_slot = (view[0:8], view[8:16], view[16:24])
        self._tau = np.zeros(6)
        self._ctrl = 0
        self._seq = 0
        self._pos = np.zeros(6, np.int64)
        self._q_last = np.zeros(6)
        self._t_last = 0.0
        self._zero_tau = np.zeros(6)
        self.bridge_state = p.BOOT
        self.bridge_fault = 0
        self.bridge_flags = 0
        self.rebooted = False
        self._hb_stamp = 0.0  # the newest heartbeat: its Message.timestamp and its read time
        self._hb_read = -np.inf
        self.frame_clock = FrameClock()
        self._last_sent = -np.inf  # perf_counter of the last pair sent
        self.longest_enabled_gap_s = 0.0  # between two pairs while held ENABLED, since enable
        self.counters_restarted = False  # 1.2: the bridge re-zeroed its counters (encoder fault)
        self.counters = dict.fromkeys(COUNTER_NAMES, 0)
        self._timeout_s = cfg.receive_timeout_us * 1e-6
        self._hb_limit = cfg.heartbeat_period_ms * 1e-3 * cfg.heartbeat_timeout_periods

    # --- frames -----------------------------------------------------------------------------------
    def _send_pair(self, seq: int, ctrl: int, tau: np.ndarray) -> None:
        if not fk.pack_command(tau, seq, ctrl, self._cmd_a_bytes, self._cmd_b_bytes):
            raise BridgeFault(f"torque command not finite: {tau.tolist()} N m (nothing sent)")
        try:
            self._bus.send(self._cmd_a)
            self._bus.send(self._cmd_b)
        except (can.CanError, OSError) as exc:  # the interface went down, or its queue is full
            raise BridgeFault(f"CAN send failed: {exc}") from None

    def _dispatch(self, msg: can.Message, seq: int) -> int:
        """Handle one received frame; returns the FB bit (1, 2, 4) it completes for seq, else 0."""
        c = self.counters
        if msg.is_error_frame:
            c["error_frames"] += 1
            eid = msg.arbitration_id
            passive = (eid & 0x04) and len(msg.data) > 1 and (msg.data[1] & 0x30)
            if eid & 0x40:
                raise BridgeFault("CAN bus-off (error frame)")
            if passive:
                raise BridgeFault("CAN controller error-passive (error frame)")
            return 0
        aid = msg.arbitration_id
        data = msg.data
        k = self._fb_index.get(aid)
        if k is not None:
            if msg.dlc != 8 or len(data) != 8:
                c["malformed_frames"] += 1
                return 0
            if data[6] != seq:
                c["stale_frames"] += 1
                return 0
            self._fb_slot[k][:] = data  # decoded when the pair's three are in (_exchange)
            last = data[7]
            if k == 0:
                self.bridge_state = last
            elif k == 1:
                self.bridge_flags = last
                if last & p.FLAG_PAIR_ERROR:
                    c["pair_errors"] += 1
                if last & p.FLAG_CLAMPED:
                    c["bridge_clamps"] += 1
            else:
                self.bridge_fault = last
            return 1 << k
        if aid == self.ids.heartbeat:
            if msg.dlc != 1 or len(data) < 1:
                c["malformed_frames"] += 1
                return 0
            c["heartbeats"] += 1
            self._hb_stamp = msg.timestamp
            self._hb_read = self.now()
            state = data[0]
            if state == p.BOOT:
                self.rebooted = True
            self.bridge_state = state  # the latest word on the bridge's state, until feedback
            return 0
        if aid == self.ids.emcy:
            if msg.dlc != 8 or len(data) != 8:
                c["malformed_frames"] += 1
                return 0
            code, joint, state, detail, _, _ = p.EMCY.unpack_from(data, 0)
            if code != 0:
                name = p.FAULTS.get(code & 0xFF, f"code 0x{code:04x}")
                where = f" on joint {joint}" if joint else ""
                why = ""
                if code & 0xFF == 1 and self.longest_enabled_gap_s > 0.0:
                    why = (f"; the host's longest pause between two pairs while enabled was "
                           f"{self.longest_enabled_gap_s * 1e3:.1f} ms")
                raise BridgeFault(f"bridge EMCY 0x{code:04x}: {name}{where} (detail {detail}){why}")
            if detail & p.EMCY_DETAIL_COUNTERS_RESTARTED:
                self.counters_restarted = True  # acted on outside the cycle: open, enable, close
            return 0
        c["unexpected_ids"] += 1
        return 0

    def _drain(self, tolerant: bool = False) -> None:
        """Handle what arrived since the last feedback (heartbeat, EMCY, error frames, late
        feedback) before anything is sent; an EMCY or a bus-off raises here. tolerant (zero with
        ENABLE clear goes out whatever the queue holds): a fault is counted and the queue is
        still read to its end, so that the state judged next is the newest."""
        recv = self._bus.recv
        try:
            while (msg := recv(0.0)) is not None:
                try:
                    self._dispatch(msg, -1)
                except BridgeFault:
                    if not tolerant:
                        raise
                    self.counters["faults_ignored"] += 1
        except (can.CanError, OSError) as exc:
            raise BridgeFault(f"CAN receive failed: {exc}") from None

    def _exchange(self, ctrl: int, tau: np.ndarray) -> bool:
        """Send one pair and wait for its three feedback frames; True when complete in time.
        Torque goes out only with ENABLE set and the bridge last known ENABLED."""
        enable = ctrl & p.CTRL_ENABLE
        held = enable and self._ctrl & p.CTRL_ENABLE  # the session's cycles, not the handshake
        now = self.now
        if held:  # measured before the drain: a watchdog EMCY found there names this pause too
            gap = now() - self._last_sent
            if gap > self.longest_enabled_gap_s:
                self.longest_enabled_gap_s = gap
        self._drain(tolerant=not enable)  # zero with ENABLE clear goes out whatever is queued
        if enable and self.bridge_state == p.FAULT:
            raise BridgeFault(f"bridge in FAULT: {p.FAULTS.get(self.bridge_fault, self.bridge_fault)}")
        if held:
            self._check_held()
        if not (enable and self.bridge_state == p.ENABLED):
            tau = self._zero_tau
        seq = self._seq
        sent = now()
        self._send_pair(seq, ctrl, tau)
        self._last_sent = sent
        self._seq = (seq + 1) & 0xFF
        deadline = sent + self._timeout_s
        got = 0
        msg = None
        recv = self._bus.recv
        try:
            while got != 7:
                # past the deadline, frames already received still count (the host was late to
                # look, not the bridge to answer): poll without waiting
                remaining = deadline - now()
                msg = recv(remaining if remaining > 0.0 else 0.0)
                if msg is None:
                    break
                try:
                    got |= self._dispatch(msg, seq)
                except BridgeFault:
                    if enable:
                        raise
                    self.counters["faults_ignored"] += 1  # sending zero: the feedback says the state
        except (can.CanError, OSError) as exc:  # a lost bus is a backend fault: the loop trips
            raise BridgeFault(f"CAN receive failed: {exc}") from None
        self.counters["cycles"] += 1
        if got == 7:  # the last frame of the answer to this pair: sent after `sent`, read now
            self.frame_clock.bound(msg.timestamp, sent, now())
            fk.feedback_counts(self._fb_raw, self._pos)
            return True
        return False

    # --- the HAL -----------------------------------------------------------------------------------
    def _open(self) -> None:
        if self._bus is None:
            self._bus = open_bus(self.cfg)
        try:
            self._open_bridge()
        except BaseException:
            self._shutdown_bus()  # a failed open leaves no bus behind
            raise

    def _read(self, q_out: np.ndarray) -> float:
        t = self.now()
        ok = self._exchange(self._ctrl, self._tau)
        self._check_alive()
        if self._ctrl & p.CTRL_ENABLE:  # the answer itself may say the bridge left ENABLED
            self._check_held()
        if ok:  # counts, q_out and the last good sample in one compiled call
            fk.counts_to_rad(self._pos, self._offset, self._scale, self.counts, q_out, self._q_last)
            self._t_last = t
            return t
        self.counters["missed_cycles"] += 1
        # the last sample, with its old time stamp: never passed as fresh; the supervisor trips
        # after max_stale_cycles of these in a row
        q_out[:] = self._q_last
        return self._t_last

    def _write(self, tau: np.ndarray) -> None:
        if self.bridge_state != p.ENABLED:
            raise HALError("torque refused: the bridge does not report ENABLED")
        self._tau[:] = tau  # sent by the next read, at the next deadline

    def _close(self) -> None:
        self._save_last_counts()
        self._shutdown_bus()

    def _shutdown_bus(self) -> None:
        if self._bus is not None and self._own_bus:
            try:
                self._bus.shutdown()
            except (can.CanError, OSError) as exc:  # close is safe from any state, a dead bus too
                log.warning("CAN bus shutdown failed: %s", exc)
        if self._own_bus:
            self._bus = None

    def counter_snapshot(self) -> dict:
        return dict(self.counters)
