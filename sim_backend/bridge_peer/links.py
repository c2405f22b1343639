# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""The two transports between the peer bridge and the host: python-can's udp_multicast bus, and
a pseudo-terminal with the slcan adapter on its master side."""

from __future__ import annotations

import errno
import os
import time
import tty

from .bridge import RxFrame
from .slcan_adapter import BusFrame, SlcanAdapter

# IPv6 interface-local scope (ff01::/16): "spans only a single interface on a node and is useful
# only for loopback transmission of multicast" (RFC 4291 section 2.7); Linux never puts it on a
# wire, and with hop limit 0 nothing leaves the host either (ip(7)/ipv6(7) IPV6_MULTICAST_HOPS).
DEFAULT_GROUP = "ff01::a465:1"
# python-can's own default port (UdpMulticastBus port=43113): a host that passes only interface and
# channel finds the peer; parallel buses take other ports (CAN_CONFIG='{"port": N}' reaches them)
DEFAULT_PORT = 43113


# source: python-can can/interfaces/udp_multicast (bus.py, utils.py): msgpack-packed frames on an IPv6 group
class UdpMulticastLink:
    """python-can's udp_multicast interface, loopback only. Linux delivers a group's datagrams to
    every socket bound to the port that joined any group (IPV6_MULTICAST_ALL), so parallel
    peers are kept apart by the port, not by the group address."""

    def __init__(self, channel: str = DEFAULT_GROUP, port: int = DEFAULT_PORT, hop_limit: int = 0):
        try:
            import can
            import msgpack  # noqa: F401  (python-can's udp_multicast needs it: the test extra)
        except ImportError as error:  # pragma: no cover - an install without the test extra
            raise SystemExit(f"udp_multicast needs python-can and msgpack: {error}") from error
        self.bus = can.Bus(interface="udp_multicast", channel=channel, port=port,
                           hop_limit=hop_limit, fd=False)
        self._can = can

    def fileno(self) -> int:
        return self.bus.fileno()

    # source: python-can udp_multicast utils.py: unpack_message (msgpack of the Message fields)
    # docs/bridge-protocol.md, "One cycle": frames stamped on arrival, judged in that order
    def read_frames(self) -> list[RxFrame]:
        frames = []
        while True:
            try:
                msg = self.bus.recv(0.0)
            except self._can.CanOperationError:
                # a datagram on our port that is not a python-can frame (another program's): the
                # bridge's controller would see a corrupted frame; count it and go on
                frames.append(RxFrame(0, b"", time.monotonic(), is_error_frame=True))
                continue
            if msg is None:
                return frames
            # the kernel's receive time (SO_TIMESTAMPNS, wall clock) mapped onto the monotonic clock
            age = max(0.0, time.time() - msg.timestamp)
            frames.append(RxFrame(msg.arbitration_id, bytes(msg.data), time.monotonic() - age,
                                  dlc=msg.dlc, is_extended_id=msg.is_extended_id,
                                  is_remote_frame=msg.is_remote_frame,
                                  is_error_frame=msg.is_error_frame, is_fd=msg.is_fd))

    # docs/bridge-protocol.md, "Frames": classical frames, 11-bit identifiers, 8 data bytes
    def send(self, arbitration_id: int, data: bytes) -> None:
        self.bus.send(self._can.Message(arbitration_id=arbitration_id, data=data,
                                        is_extended_id=False))

    def wants_write(self) -> bool:
        return False

    def flush(self) -> None:
        pass

    def next_deadline(self) -> float:
        return float("inf")

    def service(self, now: float) -> list[RxFrame]:
        return []

    def status(self) -> dict:
        return {}

    def close(self) -> None:
        self.bus.shutdown()


# source: python-can can/interfaces/slcan.py: the host opens a tty; here the slave side of a pty
class SlcanPtyLink:
    """The peer is the adapter: the host opens the pty's slave as its serial port."""

    def __init__(self, adapter: SlcanAdapter):
        self.adapter = adapter
        self.master, self.slave = os.openpty()
        # raw from the start (no echo, no CR -> NL); the peer keeps the slave open so the master
        # never reads EIO between two host sessions
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.slave_path = os.ttyname(self.slave)
        self._unwritten = bytearray()

    def fileno(self) -> int:
        return self.master

    # docs/bridge-protocol.md, "One cycle": frames stamped on arrival, judged in that order
    def read_frames(self) -> list[RxFrame]:
        now = time.monotonic()
        try:
            data = os.read(self.master, 4096)
        except (BlockingIOError, InterruptedError):
            data = b""
        except OSError as error:  # EIO: no slave open on some kernels
            if error.errno != errno.EIO:
                raise
            data = b""
        if data:
            self.adapter.feed(data, now)
        return self.service(now)

    def service(self, now: float) -> list[RxFrame]:
        self.adapter.service(now)
        self._write(self.adapter.take_output(now))
        return [RxFrame(f.arbitration_id, f.data, arrival, dlc=f.dlc, is_extended_id=f.is_extended_id,
                        is_remote_frame=f.is_remote_frame)
                for arrival, f in self.adapter.take_bus_frames()]

    # docs/bridge-protocol.md, "Frames": classical frames, 11-bit identifiers, 8 data bytes
    def send(self, arbitration_id: int, data: bytes) -> None:
        now = time.monotonic()
        self.adapter.from_bus(BusFrame(arbitration_id, data, len(data)), now)
        self._write(self.adapter.take_output(now))

    def _write(self, data: bytes) -> None:
        self._unwritten += data
        while self._unwritten:
            try:
                written = os.write(self.master, self._unwritten)
            except (BlockingIOError, InterruptedError):
                break
            del self._unwritten[:written]
        self.adapter.host_backlog = len(self._unwritten)

    def wants_write(self) -> bool:
        return bool(self._unwritten)

    def flush(self) -> None:
        self._write(b"")

    def next_deadline(self) -> float:
        return self.adapter.next_deadline()

    def status(self) -> dict:
        a = self.adapter
        return {"slcan": {"open": a.open, "bitrate": a.bitrate, "listen_only": a.listen_only,
                          "auto_poll": a.auto_poll, "timestamps": a.timestamps,
                          "backlog_bytes": len(self._unwritten), **a.counters}}

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
