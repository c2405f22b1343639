"""Issue 5 / 22.7 benchmark: host CPU per cycle on the CAN path (pack, send, receive, unpack,
convert) on python-can's virtual bus, beside its floor, and the computed bus load of the layout.

The floor is python-can alone on the same virtual bus with the same answering bridge stand-in:
two command frames packed and sent, the three feedback frames received and unpacked, no ailc_hw
code on the host side. The driver and the floor are measured in interleaved rounds (the machine
is shared: blocks of 100 cycles of each, in turn), and the ratio is of the medians over all
rounds.

The bridge's answers are put in the host's queue at the CMD_B's send, so the figure is the host's
own work only (the emulator's plant step is not in it).
Run: python benchmarks/bench_can.py [--rounds 5] [--cycles 5000] [--block 100]"""

from __future__ import annotations

import argparse
import os
import platform
import struct
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


FB = struct.Struct("<HbHbBB")  # the bridge's side, the same for the driver and the floor
ENABLED = 2


class Answering(can.BusABC):
    """The host's virtual bus, answering every CMD_B with the three feedback frames of its seq."""

    def __init__(self, inner, cmd_b: int, fb: list):
        super().__init__(channel=inner.channel_info)
        self.inner, self.cmd_b, self.fb, self.n = inner, cmd_b, fb, 0

    def send(self, msg, timeout=None):
        self.inner.send(msg, timeout)
        if msg.arbitration_id == self.cmd_b:
            seq = msg.data[6]
            self.n += 1
            for k, m in enumerate(self.fb):
                FB.pack_into(m.data, 0, (1000 + self.n) & 0xFFFF, 0, 2000, 0, seq,
                             ENABLED if k == 0 else 0)
                self.inner.queue.put(m)

    def _recv_internal(self, timeout):
        return self.inner._recv_internal(timeout)

    def shutdown(self):
        pass  # the inner bus belongs to the rig


def floor_cycles(bus: can.BusABC, ids, n: int, hb: can.Message, queue,
                 drain: bool = False) -> np.ndarray:
    """python-can alone: the same two frames out and three in as the driver's cycle, packed and
    unpacked with struct, and nothing else (no checks, no conversion). drain: also the one
    non-blocking receive to the queue's end before the send that protocol v1.1 asks of a host
    (an EMCY queued since the last feedback trips before torque goes out)."""
    cmd = struct.Struct("<hhhBB")
    fb = struct.Struct("<HbHbBB")
    a = can.Message(arbitration_id=ids.cmd_a, data=bytearray(8), is_extended_id=False)
    b = can.Message(arbitration_id=ids.cmd_b, data=bytearray(8), is_extended_id=False)
    costs = np.zeros(n)
    send, recv = bus.send, bus.recv
    for i in range(n):
        if i % 50 == 0:
            queue.put(hb)  # the heartbeat the driver's drain reads: read here too
        t = time.perf_counter_ns()
        seq = i & 0xFF
        if drain:
            while recv(0.0) is not None:
                pass
        cmd.pack_into(a.data, 0, 150, 150, 150, seq, 1)
        cmd.pack_into(b.data, 0, 150, 150, 150, seq, 1)
        send(a)
        send(b)
        got = 0
        while got < 3:
            msg = recv(0.0008)
            if msg is None:
                break
            if msg.dlc == 8:
                fb.unpack_from(msg.data, 0)
                got += 1
        costs[i] = time.perf_counter_ns() - t
    return costs


def driver_cycles(drv, n: int, hb: can.Message, queue, bridge) -> np.ndarray:
    q, tau = np.zeros(6), np.full(6, 1.5)
    costs = np.zeros(n)
    for i in range(n):
        if i % 50 == 0:
            queue.put(hb)  # drained before the next send, as on the bus
        t = time.perf_counter_ns()
        drv.read_encoders(q)
        drv.write_torques(tau)
        costs[i] = time.perf_counter_ns() - t
        while bridge.recv(0.0) is not None:  # the host's commands, not timed
            pass
    return costs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cycles", type=int, default=5000, help="timed cycles per round and side")
    ap.add_argument("--block", type=int, default=100, help="cycles per side before the next side")
    args = ap.parse_args()

    from ailc_hw.drivers.a465_bridge import protocol as p

    from can_helpers import rig

    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()},"
          f" python-can {can.__version__}")
    for rate, bitrate in ((1000, 1_000_000), (1000, 500_000), (500, 500_000)):
        load = p.bus_load(rate, bitrate)
        print(f"bus load at {rate} Hz, {bitrate / 1e6:g} Mbit/s: {load.nominal:.1%} nominal, "
              f"{load.worst:.1%} worst case")
    with tempfile.TemporaryDirectory() as d:
        exp, robot, drv, emu, sniff = rig(d, "bench")
        sniff.close()
        drv.open()
        drv.set_state(np.radians(exp.reference.ik_seed_deg), np.zeros(6))
        drv.enable()
        lockstep = drv._bus  # kept alive: shutting it down would close the inner bus too
        fb = [can.Message(arbitration_id=a, data=bytearray(8), is_extended_id=False)
              for a in emu.ids.fb]
        hb = can.Message(arbitration_id=emu.ids.heartbeat, data=bytes([p.ENABLED]),
                         is_extended_id=False)
        # from here a bridge stand-in answers each CMD_B by putting three pre-built feedback
        # frames straight into the host's receive queue (the driver drains the queue before it
        # sends, so answers must come after the send, as on a real bus); the answer's packing,
        # ~1 us, is inside the timed region
        drv._bus = Answering(lockstep.inner, emu.ids.cmd_b, fb)
        bridge = emu.bus
        answering = drv._bus
        driver_cycles(drv, 1000, hb, lockstep.inner.queue, bridge)  # warm both paths
        floor_cycles(answering, emu.ids, 1000, hb, lockstep.inner.queue)
        drv_all, floor_all, drain_all = [], [], []
        queue = lockstep.inner.queue
        for r in range(args.rounds):
            # interleaved in blocks of --block cycles: this VM's speed drifts by tens of per cent
            # within seconds, and each side must see the same moments
            d, f, g = [], [], []
            for _ in range(max(1, args.cycles // args.block)):
                d.append(driver_cycles(drv, args.block, hb, queue, bridge) / 1e3)
                f.append(floor_cycles(answering, emu.ids, args.block, hb, queue) / 1e3)
                g.append(floor_cycles(answering, emu.ids, args.block, hb, queue, drain=True) / 1e3)
                while bridge.recv(0.0) is not None:
                    pass
            d, f, g = np.concatenate(d), np.concatenate(f), np.concatenate(g)
            drv_all.append(d)
            floor_all.append(f)
            drain_all.append(g)
            print(f"round {r}: driver median {np.median(d):.1f} us, floor median {np.median(f):.1f}"
                  f" us, ratio {np.median(d) / np.median(f):.2f}")
        assert drv.counters["missed_cycles"] == 0
        d, f = np.concatenate(drv_all), np.concatenate(floor_all)
        print(f"host CPU per cycle (2 commands out, 3 feedback in, convert), {args.rounds} rounds x "
              f"{args.cycles} cycles, interleaved:")
        print(f"  driver: median {np.median(d):.1f} us, p99 {np.percentile(d, 99):.1f} us")
        print(f"  floor (python-can alone): median {np.median(f):.1f} us, p99 "
              f"{np.percentile(f, 99):.1f} us")
        g = np.concatenate(drain_all)
        print(f"  floor with the v1.1 drain (one more non-blocking receive): median "
              f"{np.median(g):.1f} us")
        print(f"  ratio of medians {np.median(d) / np.median(f):.2f} (target <= 1.3); per round "
              f"{[round(float(np.median(a) / np.median(b)), 2) for a, b in zip(drv_all, floor_all)]}"
              f"; against the floor with the drain {np.median(d) / np.median(g):.2f}")
        drv._bus = lockstep
        drv.close()
        drv.release()


if __name__ == "__main__":
    main()
