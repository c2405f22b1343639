# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""The peer's event loop on the wall clock: one thread, select() on the link, the control socket
and the next timer; frames act at their arrival time, timers at theirs."""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import time

from .bridge import Bridge
from .faults import ActionError, Injector, Schedule, parse_action, status_json


class ControlSocket:
    """A UNIX stream socket: one line per connection, one JSON line back (the status, or an error)."""

    def __init__(self, path: str):
        self.path = path
        if os.path.exists(path):
            os.unlink(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.bind(path)
        self.sock.listen(8)
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def handle(self, injector: Injector, link, now: float) -> None:
        try:
            conn, _ = self.sock.accept()
        except BlockingIOError:
            return
        with conn:
            conn.settimeout(1.0)
            data = b""
            try:
                while not data.endswith(b"\n"):
                    chunk = conn.recv(1024)
                    if not chunk:
                        break
                    data += chunk
                status = injector.apply(parse_action(data.decode()), now)
                reply = status_json(status | link.status())
            except (ActionError, ValueError) as error:
                reply = json.dumps({"error": str(error)})
            except OSError:
                return
            try:
                conn.sendall(reply.encode() + b"\n")
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()
        try:
            os.unlink(self.path)
        except OSError:
            pass


class Runner:
    def __init__(self, bridge: Bridge, link, injector: Injector, schedule: Schedule,
                 control: ControlSocket | None = None):
        self.bridge, self.link, self.injector = bridge, link, injector
        self.schedule, self.control = schedule, control
        self.stopping = False

    def stop(self, *_args) -> None:
        self.stopping = True

    def install_signals(self) -> None:
        signal.signal(signal.SIGTERM, self.stop)
        signal.signal(signal.SIGINT, self.stop)

    def _deliver(self, frames) -> None:
        # docs/bridge-protocol.md, "One cycle": each frame judged in arrival order, a pair on CMD_B
        for frame in frames:
            self.bridge.receive(frame)
            # a `cycle=N` fault acts before the next frame is looked at
            self.schedule.fire_due(self.injector, frame.arrival)

    def _send_due(self, now: float) -> None:
        # docs/bridge-protocol.md, "Timing budget": feedback, heartbeats and EMCY when they are due
        for arbitration_id, data in self.bridge.due_frames(now):
            if self.injector.silent:
                self.injector.suppressed_frames += 1
                continue
            self.link.send(arbitration_id, data)

    def step(self) -> None:
        now = time.monotonic()
        deadline = min(self.bridge.next_deadline(), self.link.next_deadline(),
                       self.schedule.next_deadline())
        timeout = max(0.0, deadline - now)
        readers = [self.link.fileno()] + ([self.control.fileno()] if self.control else [])
        writers = [self.link.fileno()] if self.link.wants_write() else []
        try:
            readable, writable, _ = select.select(readers, writers, [], min(timeout, 0.5))
        except InterruptedError:
            return
        if writable:
            self.link.flush()
        if self.link.fileno() in readable:
            self._deliver(self.link.read_frames())
        now = time.monotonic()
        self._deliver(self.link.service(now))
        if self.control and self.control.fileno() in readable:
            self.control.handle(self.injector, self.link, now)
        self.schedule.fire_due(self.injector, now)
        self.bridge.poll(now)  # docs/bridge-protocol.md, "Checked in 1.2": the watchdog on its clock
        self._send_due(now)

    def run(self) -> None:
        while not self.stopping:
            self.step()
