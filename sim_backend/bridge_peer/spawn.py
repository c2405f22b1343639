# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""Start the peer in its own process and talk to its control socket (for tests and demos).

    with PeerProcess.udp(port=free_udp_port()) as peer:     # or PeerProcess.slcan()
        bus = can.Bus(**peer.bus_kwargs())
        peer.control("estop=on")
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

from .links import DEFAULT_GROUP


def free_udp_port() -> int:
    """A UDP port nobody on this host has bound right now: one bus per peer."""
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as s:
        s.bind(("::", 0))
        return s.getsockname()[1]


class PeerProcess:
    def __init__(self, transport: str, extra_args: tuple = (), channel: str = DEFAULT_GROUP,
                 port: int | None = None):
        self.transport = transport
        self.channel = channel
        self.port = port if port is not None else (free_udp_port() if transport == "udp_multicast" else None)
        self._tmp = tempfile.TemporaryDirectory(prefix="a465-peer-")
        self.control_path = os.path.join(self._tmp.name, "control.sock")
        args = [sys.executable, "-m", "ailc_hw.sim.bridge_peer", "--transport", transport,
                "--control", self.control_path]
        if transport == "udp_multicast":
            args += ["--channel", channel, "--port", str(self.port)]
        self.proc = subprocess.Popen(args + list(extra_args), stdout=subprocess.PIPE, text=True)
        self.first_line = self.proc.stdout.readline().strip()
        if not self.first_line:
            self.proc.wait(5)
            raise RuntimeError(f"the peer exited at start-up (rc {self.proc.returncode})")
        self.pty_path = self.first_line if transport == "slcan" else None
        self._wait_for_control()

    @classmethod
    def udp(cls, *extra_args, port: int | None = None, channel: str = DEFAULT_GROUP):
        return cls("udp_multicast", extra_args, channel, port)

    @classmethod
    def slcan(cls, *extra_args):
        return cls("slcan", extra_args)

    def _wait_for_control(self, timeout: float = 5.0) -> None:
        end = time.monotonic() + timeout
        while not os.path.exists(self.control_path):
            if time.monotonic() > end or self.proc.poll() is not None:
                raise RuntimeError("the peer's control socket never appeared")
            time.sleep(0.005)

    def bus_kwargs(self) -> dict:
        """What `can.Bus(**kwargs)` needs to reach this peer."""
        if self.transport == "udp_multicast":
            # python-can can/interfaces/udp_multicast/bus.py: UdpMulticastBus(channel, port,
            # hop_limit, fd); fd off: docs/bridge-protocol.md, "Roles and bus" (classical CAN)
            return {"interface": "udp_multicast", "channel": self.channel, "port": self.port,
                    "hop_limit": 0, "fd": False}
        # python-can can/interfaces/slcan.py: slcanBus(channel, bitrate, sleep_after_open); 1 Mbit/s
        # per docs/bridge-protocol.md, "Roles and bus"
        return {"interface": "slcan", "channel": self.pty_path, "bitrate": 1000000,
                "sleep_after_open": 0}

    def can_config_env(self) -> dict:
        """Environment for a host process that builds its bus from interface and channel only:
        python-can merges CAN_CONFIG (JSON) into every can.Bus(...) it opens, so the port and
        hop limit reach it without a driver option (can.util.load_environment_config)."""
        if self.transport == "udp_multicast":
            return {"CAN_CONFIG": json.dumps({"port": self.port, "hop_limit": 0, "fd": False})}
        return {}

    def control(self, action: str) -> dict:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(5.0)
            s.connect(self.control_path)
            s.sendall(action.encode() + b"\n")
            data = b""
            while not data.endswith(b"\n"):
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
        reply = json.loads(data)
        if "error" in reply:
            raise ValueError(reply["error"])
        return reply

    def status(self) -> dict:
        return self.control("status")

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        self.proc.stdout.close()
        self._tmp.cleanup()
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
