# Sources: Lawicel CAN232 manual v3, 'ASCII Commands' (O, C, S0-S8, t/T/r/R, F, V, Z; CR and
# BEL answers); python-can can/interfaces/slcan.py (what its host side sends and expects)
"""A Lawicel-style slcan adapter (CAN232 / CANUSB ASCII protocol) between a serial line and the bus.

The host's python-can `slcan` interface talks to this as it would to a CAN232 on a tty. Behaviour
from the LAWICEL CAN232 Manual, Version 3 (February 2010), "ASCII Commands" (can232_v3.pdf; read
through the transcription of its command texts in public slcan firmware), each command below
citing the manual's wording; `v` from the CanHacker protocol description (mictronics, as quoted in
MatthewKuKanich/CAN_Commander libraries/canHacker/docs/en/protocol.md). What python-can sends and
parses: can/interfaces/slcan.py (python-can 4.6): on open `C`, `Sn`, an empty line (no FD data
bitrate), `O`, `O`; `t/T/r/R` to send; it reads lines ending in CR or BEL and keeps `t/T/r/R`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

OK = b"\r"     # "Returns: CR (Ascii 13) for OK"
ERROR = b"\a"  # "or BELL (Ascii 7) for ERROR"

# "S0 - Setup 10Kbit ... S8 - Setup 1Mbit" (the manual's table; S7 is 800 kbit/s on a CAN232)
S_BITRATES = {"0": 10000, "1": 20000, "2": 50000, "3": 100000, "4": 125000, "5": 250000,
              "6": 500000, "7": 800000, "8": 1000000}
FIFO_FRAMES = 32  # ASSUMPTION: the manual says "built-in FIFO queues" without a size

# F flags ("Bit 0 - CAN receive FIFO queue full ... Bit 3 - Data Overrun ... Bit 7 - Bus Error")
F_RX_FIFO_FULL = 0x01
F_DATA_OVERRUN = 0x08
F_BUS_ERROR = 0x80


# source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": "sxxyy" (BTR0/BTR1 of an SJA1000 at 16 MHz)
def btr_bitrate(btr0: int, btr1: int) -> float:
    """The bit rate of SJA1000 BTR0/BTR1 (Philips SJA1000 data sheet, bus timing registers:
    BRP = BTR0 bits 0-5, TSEG1 = BTR1 bits 0-3, TSEG2 = BTR1 bits 4-6), for the 8 MHz clock
    python-can's slcan `timing` argument requires (16 MHz oscillator, tq = 2 (BRP + 1) / 16 MHz)."""
    brp = (btr0 & 0x3F) + 1
    tseg1, tseg2 = (btr1 & 0x0F) + 1, ((btr1 >> 4) & 0x07) + 1
    return 8e6 / (brp * (1 + tseg1 + tseg2))


@dataclass(frozen=True)
class BusFrame:
    arbitration_id: int
    data: bytes
    dlc: int
    is_extended_id: bool = False
    is_remote_frame: bool = False


# source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": "tiiildd..", "Tiiiiiiiildd.." received frames, optional timestamp (Z1)
def frame_text(frame: BusFrame, timestamp_ms: int | None) -> bytes:
    """"tiiildd...[CR]" (or T/r/R), with the 4-hex-digit time stamp before the CR under Z1."""
    kind = ("R" if frame.is_extended_id else "r") if frame.is_remote_frame else \
           ("T" if frame.is_extended_id else "t")
    ident = f"{frame.arbitration_id:08X}" if frame.is_extended_id else f"{frame.arbitration_id:03X}"
    body = "" if frame.is_remote_frame else frame.data.hex().upper()
    stamp = "" if timestamp_ms is None else f"{timestamp_ms % 60000:04X}"
    return f"{kind}{ident}{frame.dlc:d}{body}{stamp}".encode() + OK


# source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": "t", "T", "r", "R" transmit commands (python-can slcan.py sends t/T)
def parse_transmit(text: str) -> BusFrame | None:
    """t/T/r/R commands: "iii - Identifier in hex (000-7FF)", "l - Data length (0-8)", "dd - Byte
    value in hex (00-FF). Numbers of dd pairs must match the data length, otherwise an error occur."""
    kind = text[0]
    extended = kind in "TR"
    id_len = 8 if extended else 3
    if len(text) < 1 + id_len + 1:
        return None
    try:
        ident = int(text[1:1 + id_len], 16)
        dlc = int(text[1 + id_len], 10)
    except ValueError:
        return None
    if ident > (0x1FFFFFFF if extended else 0x7FF) or dlc > 8:
        return None
    rest = text[2 + id_len:]
    if kind in "rR":
        return BusFrame(ident, b"", dlc, extended, True) if rest == "" else None
    if len(rest) != 2 * dlc:
        return None
    try:
        data = bytes.fromhex(rest)
    except ValueError:
        return None
    return BusFrame(ident, data, dlc, extended, False)


class SlcanAdapter:
    """The adapter's command interpreter, receive FIFO and serial-line timing (no I/O of its own)."""

    def __init__(self, bus_bitrate: int = 1000000, auto_poll: bool = True, line_baud: int = 0,
                 now: float = 0.0):
        self.bus_bitrate = bus_bitrate
        self.bitrate: float | None = None  # "initiated" once S or s set it
        self.open = False
        self.listen_only = False
        # ASSUMPTION: X1 (auto poll/send) as stored; the manual's default is X0, but python-can
        # never polls, so a CAN232 used with it must have been set to X1 (a CANUSB always sends).
        self.auto_poll = auto_poll
        self.timestamps = False
        self.line_baud = line_baud
        self.start = now
        self.status_flags = 0
        self.fifo: deque = deque()
        self.to_bus: list[tuple[float, BusFrame]] = []
        self.output: deque = deque()  # (due, bytes): what the line delivers to the host, in order
        self._line_in = bytearray()
        self._commands: deque = deque()  # (due, text)
        self.host_backlog = 0  # bytes the serial line has not taken yet (the link sets it)
        self._rx_free = now
        self._tx_free = now
        self.counters = {"commands": 0, "errors": 0, "frames_to_bus": 0, "frames_to_host": 0,
                         "frames_dropped": 0, "frames_lost_bitrate": 0}

    # ---- serial-line timing ----------------------------------------------------------------
    # source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"): 8N1 serial line, 10 bit times a character
    def _line_time(self, nbytes: int) -> float:
        """8N1: ten bit times a character, when a line rate is modelled (0 = as fast as the pty)."""
        return 0.0 if self.line_baud <= 0 else nbytes * 10.0 / self.line_baud

    def _reply(self, now: float, data: bytes) -> None:
        start = max(now, self._tx_free)
        self._tx_free = start + self._line_time(len(data))
        self.output.append((self._tx_free, data))

    def next_deadline(self) -> float:
        times = [self._commands[0][0]] if self._commands else []
        if self.output:
            times.append(self.output[0][0])
        return min(times, default=float("inf"))

    def take_output(self, now: float) -> bytes:
        out = bytearray()
        while self.output and self.output[0][0] <= now:
            out += self.output.popleft()[1]
        return bytes(out)

    # ---- host -> adapter -------------------------------------------------------------------
    def feed(self, data: bytes, now: float) -> None:
        """Bytes from the host; each CR ends a command ("[CR]")."""
        for byte in data:
            self._line_in.append(byte)
            if byte == 0x0D:
                text = self._line_in[:-1].decode("ascii", "replace")
                done = max(now, self._rx_free) + self._line_time(len(self._line_in))
                self._rx_free = done
                self._commands.append((done, text))
                self._line_in.clear()

    def service(self, now: float) -> None:
        while self._commands and self._commands[0][0] <= now:
            due, text = self._commands.popleft()
            self.counters["commands"] += 1
            reply = self._execute(text, due)
            if reply == ERROR:
                self.counters["errors"] += 1
            if reply:
                self._reply(due, reply)

    # source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": one command per CR; CR for OK, BELL for ERROR
    def _execute(self, text: str, now: float) -> bytes:
        if not text:
            return ERROR  # an empty command is no command of the manual
        cmd, arg = text[0], text[1:]
        closed = not self.open
        if cmd == "S":  # "This command is only active if the CAN channel is closed."
            if not closed or arg not in S_BITRATES:
                return ERROR
            self.bitrate = S_BITRATES[arg]
            return OK
        if cmd == "s":  # "sxxyy[CR] Setup with BTR0/BTR1 ... only active if the CAN channel is closed"
            if not closed or len(arg) != 4:
                return ERROR
            try:
                self.bitrate = btr_bitrate(int(arg[:2], 16), int(arg[2:], 16))
            except ValueError:
                return ERROR
            return OK
        if cmd in "OL":  # "only active if the CAN channel is closed and has been set up prior
            # with either the S or s command (i.e. initiated)"
            if arg or not closed or self.bitrate is None:
                return ERROR
            self.open, self.listen_only = True, cmd == "L"
            return OK
        if cmd == "C":  # "This command is only active if the CAN channel is open."
            if arg or closed:
                return ERROR
            self.open = False
            self.fifo.clear()
            return OK
        if cmd in "tTrR":
            return self._transmit(text, now)
        if cmd == "P":  # "disabled in the new AUTO POLL/SEND feature ... It will then reply BELL"
            if arg or closed or self.auto_poll:
                return ERROR
            return self._poll_one(now) + OK if self.fifo else OK
        if cmd == "A":  # "When all frames are polled it ends with an A and a CR"
            if arg or closed or self.auto_poll:
                return ERROR
            out = b"".join(self._poll_one(now) + OK for _ in range(len(self.fifo)))
            return out + b"A" + OK
        if cmd == "F":  # "An F with 2 bytes BCD hex value plus CR"; "only active if ... open"
            if arg or closed:
                return ERROR
            flags, self.status_flags = self.status_flags, 0  # ASSUMPTION: cleared on read
            return f"F{flags:02X}".encode() + OK
        if cmd in "XZ":  # "Sets Auto Poll/Send ON/OFF", "Sets Time Stamp ON/OFF"; closed only
            if not closed or arg not in ("0", "1"):
                return ERROR
            if cmd == "X":
                self.auto_poll = arg == "1"
            else:
                self.timestamps = arg == "1"
            return OK
        if cmd == "W":  # "only be sent if CAN232 is initiated but not open"
            return OK if closed and self.bitrate is not None and arg in ("0", "1") else ERROR
        if cmd in "Mm":  # acceptance code/mask: accepted, NOT applied (every frame passes)
            ok = closed and self.bitrate is not None and len(arg) == 8
            return OK if ok and all(c in "0123456789abcdefABCDEF" for c in arg) else ERROR
        if cmd == "U":  # "Setup UART with a new baud rate where n is 0-6": a pty has no baud rate
            return OK if closed and arg in "0123456" and len(arg) == 1 else ERROR
        if cmd == "Q":  # "Auto Startup feature ... works only when CAN channel is open": not applied
            return OK if not closed and arg in ("0", "1", "2") else ERROR
        if cmd == "V" and not arg:  # "V and a 2 bytes BCD value for hardware version and a 2 byte
            return b"V1013" + OK    # BCD value for software version ... E.g. V1013[CR]"
        if cmd == "v" and not arg:  # CanHacker: "vmami[CR]" major/minor firmware version
            return b"v0100" + OK
        if cmd == "N" and not arg:  # "N and a 4 bytes value for serial number ... E.g. NA123[CR]"
            return b"NP465" + OK
        return ERROR

    # source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": "t"/"T": "z[CR]"/"Z[CR]" on success (auto poll/send)
    def _transmit(self, text: str, now: float) -> bytes:
        """"only active if the CAN232 is open in normal mode"; with Auto Poll on it "replies z[CR]
        for OK" (t, T, r, R alike in the CAN232 text), else CR."""
        if not self.open or self.listen_only:
            return ERROR
        frame = parse_transmit(text)
        if frame is None:
            return ERROR
        if self.bitrate != self.bus_bitrate:
            # on a bus of another bit rate the frame is never acknowledged: error flags, not delivered
            self.status_flags |= F_BUS_ERROR
            self.counters["frames_lost_bitrate"] += 1
        else:
            self.to_bus.append((now, frame))
            self.counters["frames_to_bus"] += 1
        return b"z" + OK if self.auto_poll else OK

    def take_bus_frames(self) -> list[tuple[float, BusFrame]]:
        frames, self.to_bus = self.to_bus, []
        return frames

    # ---- bus -> adapter -> host ------------------------------------------------------------
    # source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": "Zn": time stamp in ms, 0-60 000, wrapping
    def _timestamp(self, now: float) -> int | None:
        return int((now - self.start) * 1000.0) % 60000 if self.timestamps else None

    # source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"), "ASCII Commands": "P" polls one frame (refused with BELL when auto poll is on)
    def _poll_one(self, now: float) -> bytes:
        arrival, frame = self.fifo.popleft()
        return frame_text(frame, self._timestamp(arrival))[:-1]

    # source: LAWICEL CAN232 Manual v3 (can232_v3.pdf, docs/bridge-peer.md "Commands"): received frames queue in the FIFO; F bit 0 when it is full
    def from_bus(self, frame: BusFrame, now: float) -> None:
        """A frame on the CAN bus: sent on to the host at once under Auto Poll, else kept for P/A."""
        if not self.open:
            return
        if self.bitrate != self.bus_bitrate:
            self.status_flags |= F_BUS_ERROR
            self.counters["frames_lost_bitrate"] += 1
            return
        if self.auto_poll and self.host_backlog + 32 * len(self.output) > 4096:
            # the host is not reading: the adapter's buffer overflows like its FIFO would
            self.status_flags |= F_RX_FIFO_FULL | F_DATA_OVERRUN
            self.counters["frames_dropped"] += 1
            return
        if self.auto_poll:
            self.counters["frames_to_host"] += 1
            self._reply(now, frame_text(frame, self._timestamp(now)))
            return
        if len(self.fifo) >= FIFO_FRAMES:
            self.status_flags |= F_RX_FIFO_FULL | F_DATA_OVERRUN
            self.counters["frames_dropped"] += 1
            return
        self.fifo.append((now, frame))
