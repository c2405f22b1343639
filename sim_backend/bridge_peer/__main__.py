# Sources: docs/bridge-protocol.md (v1.2, normative: frames, pairing, states, watchdog,
# host and bridge obligations); configs/a465-bridge.dbc (layout); firmware/core/bridge.c (the
# reference engine it is checked against, frame for frame)
"""python -m ailc_hw.sim.bridge_peer: the independent A465 CAN bridge peer in its own process.

  --transport udp_multicast --channel ff01::a465:1 --port 43113   (python-can's udp_multicast)
  --transport slcan [--pty-file PATH]   prints the pty slave's path as stdout's first line

It runs until SIGTERM or SIGINT and exits 0 after closing its bus, pty and control socket.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time

from . import protocol as p
from .bridge import TORQUE_LIMIT_NM, Bridge, BridgeConfig
from .faults import ActionError, Injector, Schedule, parse_schedule
from .links import DEFAULT_GROUP, DEFAULT_PORT, SlcanPtyLink, UdpMulticastLink
from .plant import COUNTS_PER_REV, DIRECTIONS, Plant
from .runner import ControlSocket, Runner
from .slcan_adapter import SlcanAdapter


def _floats(text: str) -> tuple:
    values = tuple(float(v) for v in text.split(","))
    if len(values) != 6:
        raise argparse.ArgumentTypeError("six comma-separated values")
    return values


def _int_auto(text: str) -> int:
    return int(text, 0)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m ailc_hw.sim.bridge_peer", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--transport", choices=("udp_multicast", "slcan"), required=True)
    ap.add_argument("--channel", default=DEFAULT_GROUP, help="udp_multicast group (loopback-only default)")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help="udp_multicast port: one per bus")
    ap.add_argument("--hop-limit", type=int, default=0, help="udp_multicast hop limit / TTL (0: this host)")
    # docs/bridge-protocol.md, "Frames": node id N and base identifier B (default 0x100)
    ap.add_argument("--node", type=int, default=1)
    ap.add_argument("--base", type=_int_auto, default=0x100)
    # docs/bridge-protocol.md, "Resolved in 1.1: when the command watchdog is armed": 5 ms
    ap.add_argument("--watchdog-ms", type=float, default=5.0)
    # docs/bridge-protocol.md, "States": a HEARTBEAT every 100 ms
    ap.add_argument("--heartbeat-ms", type=float, default=100.0)
    ap.add_argument("--boot-ms", type=float, default=10.0)
    # docs/bridge-protocol.md, "Resolved in 1.1: what a BOOT heartbeat means" (1.0 had none)
    ap.add_argument("--no-boot-heartbeat", action="store_true",
                    help="behave as a 1.0 bridge: the first heartbeat already says DISABLED")
    ap.add_argument("--torque-limit", type=_floats, default=TORQUE_LIMIT_NM, help="N m, six values")
    ap.add_argument("--counts-per-rev", type=_floats, default=COUNTS_PER_REV)
    ap.add_argument("--direction", type=_floats, default=DIRECTIONS)
    ap.add_argument("--initial-rad", type=_floats, default=(0.0,) * 6)
    ap.add_argument("--dynamics", help="MODULE:FUNCTION, dynamics(q, dq, tau, dt) -> (q, dq)")
    ap.add_argument("--fault", action="append", default=[], metavar="WHEN:ACTION",
                    help="t=SECONDS:ACTION or cycle=N:ACTION (see faults.py)")
    ap.add_argument("--control", metavar="PATH", help="UNIX socket for fault actions and status")
    # docs/bridge-protocol.md, "Roles and bus": 1 Mbit/s classical CAN; Lawicel CAN232 manual, "S8"
    ap.add_argument("--bitrate", type=int, default=1000000, help="the CAN bus's bit rate (slcan: S8)")
    ap.add_argument("--line-baud", type=int, default=0,
                    help="slcan: model a serial line of this many baud (8N1); 0 = as fast as the pty")
    ap.add_argument("--slcan-auto-poll", choices=("on", "off"), default="on")
    ap.add_argument("--pty-file", metavar="PATH", help="slcan: also write the pty's path here")
    return ap


def _dynamics(spec):
    if not spec:
        return None
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def build(args, now: float):
    config = BridgeConfig(ids=p.Ids(base=args.base, node=args.node),
                          watchdog_s=args.watchdog_ms / 1000.0,
                          heartbeat_s=args.heartbeat_ms / 1000.0, boot_s=args.boot_ms / 1000.0,
                          boot_heartbeat=not args.no_boot_heartbeat,
                          torque_limit_nm=tuple(args.torque_limit))
    plant = Plant(args.initial_rad, [int(c) for c in args.counts_per_rev],
                  [int(d) for d in args.direction], _dynamics(args.dynamics))
    bridge = Bridge(config, plant, now)
    if args.transport == "udp_multicast":
        link = UdpMulticastLink(args.channel, args.port, args.hop_limit)
    else:
        link = SlcanPtyLink(SlcanAdapter(args.bitrate, args.slcan_auto_poll == "on",
                                         args.line_baud, now))
    return bridge, link


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        schedule_items = [parse_schedule(text) for text in args.fault]
    except (ActionError, ValueError) as error:
        print(f"bad --fault: {error}", file=sys.stderr)
        return 2
    now = time.monotonic()
    bridge, link = build(args, now)
    control = ControlSocket(args.control) if args.control else None
    runner = Runner(bridge, link, Injector(bridge), Schedule(schedule_items, now), control)
    runner.install_signals()
    if args.transport == "slcan":
        if args.pty_file:
            with open(args.pty_file, "w") as f:
                f.write(link.slave_path + "\n")
        print(link.slave_path, flush=True)
    else:
        print(f"ready udp_multicast {args.channel} {args.port}", flush=True)
    try:
        runner.run()
    finally:
        link.close()
        if control:
            control.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
