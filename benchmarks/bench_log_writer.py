"""Issue 13 benchmark: the trial log writer's cost per /joint_states message, side by side in one
run: the project's writer (fixed-width protobuf layout encoded per block with numpy, the Foxglove
SDK's MCAP writer) against the way it wrote before (protobuf's SerializeToString per message, the
mcap package's pure-Python writer), on the same 20 000 rows of a 20 s trial, and the read-back
cost of both files through ailc_hw's reader.

Run: python benchmarks/bench_log_writer.py [--rows 20000]"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rows_like_a_trial(count: int) -> np.ndarray:
    from ailc_hw.telemetry import ring as R

    lay = R.Layout(6)
    rows = np.zeros((count, lay.cols))
    rows[:, R.COL_SLOT] = np.arange(count)
    rows[:, R.COL_T] = np.arange(count) * 1e-3
    rows[:, R.COL_START_NS] = 10**12 + np.arange(count) * 10**6
    rng = np.random.default_rng(0)
    for cols in (lay.q, lay.q_d, lay.qbar, lay.nu, lay.tau):  # smooth signals, like a trial's
        rows[:, cols] = np.cumsum(rng.normal(size=(count, 6)), axis=0) * 1e-3
    return rows


def project_writer(path: Path, rows: np.ndarray) -> float:
    from ailc_hw.telemetry.mcap_log import TrialLogWriter

    w = TrialLogWriter(path, {"trial": {"units": "joint_si"}}, "name: bench")
    t = time.perf_counter()
    for i in range(0, rows.shape[0], 2000):  # the telemetry process hands blocks of 2000
        w.add_rows(rows[i:i + 2000])
    w.finish()
    return time.perf_counter() - t


def previous_writer(path: Path, rows: np.ndarray) -> float:
    """What the project did before: one SerializeToString and one add_message per cycle."""
    from mcap.writer import CompressionType, IndexType, Writer

    from ailc_hw.telemetry import joint_state_pb as pb
    from ailc_hw.telemetry import ring as R

    lay = R.Layout(6)
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD,
                   index_types=IndexType.ALL & ~IndexType.MESSAGE)
        w.start(profile="", library="bench")
        ch = w.register_channel("/joint_states", "protobuf",
                                w.register_schema(pb.NAME, "protobuf", pb.schema_data()))
        t = time.perf_counter()
        for i in range(0, rows.shape[0], 2000):
            block = rows[i:i + 2000]
            head = block[:, [R.COL_START_NS, R.COL_SLOT, R.COL_LATENESS_NS]].astype(np.int64).tolist()
            times = block[:, R.COL_T].tolist()
            q, q_d, nu, tau = (block[:, c].astype(np.float32).tolist()
                               for c in (lay.q, lay.q_d, lay.nu, lay.tau))
            for j, (start, slot, late) in enumerate(head):
                data = pb.JointState(slot=slot, t=times[j], lateness_ns=late, q=q[j], q_d=q_d[j],
                                     nu=nu[j], tau=tau[j]).SerializeToString()
                w.add_message(ch, start, data, start, i + j)
        w.finish()
    return time.perf_counter() - t


def read_back(path: Path) -> float:
    from ailc_hw.telemetry.mcap_log import read_trial

    t = time.perf_counter()
    js = read_trial(path)["joint_states"]
    assert js["count"] > 0
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=20000)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()}")
    rows = rows_like_a_trial(args.rows)
    with tempfile.TemporaryDirectory() as d:
        out = {}
        for name, fn in (("project (numpy layout, Foxglove SDK writer)", project_writer),
                         ("previous (SerializeToString, mcap's Python writer)", previous_writer)):
            path = Path(d) / f"{fn.__name__}.mcap"
            times = []
            for _ in range(3):
                path.unlink(missing_ok=True)
                times.append(fn(path, rows))
            out[name] = (min(times), path.stat().st_size, read_back(path))
        base = out["previous (SerializeToString, mcap's Python writer)"][0]
        print(f"{args.rows} /joint_states messages (best of 3):")
        for name, (best, size, read) in out.items():
            print(f"  {name:52s} {best / args.rows * 1e6:5.2f} us a message ({base / best:4.1f}x), "
                  f"{size / 1e6:.2f} MB, read back in {read:.2f} s")


if __name__ == "__main__":
    main()
