"""Issue 6 benchmark: paced 1 kHz trials on the wall-clock sim with telemetry off, with MCAP
logging, and with MCAP plus the Rerun dashboard (gRPC server on 127.0.0.1 and an .rrd), measured in
one run: deadline misses and lateness p99 for each, the cycle's own time (read + compute + write:
what a telemetry that competed for the CPU, the caches or the GIL would slow), MCAP bytes per trial
and the write rate. The modes are interleaved round by round, so that a host that drifts or stalls
hits all of them alike; compare them as ratios within one run.

Run: python benchmarks/bench_telemetry.py [--seconds 10] [--rounds 4]"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    from ailc_hw.cli import main as cli

    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each paced trial")
    ap.add_argument("--rounds", type=int, default=4, help="rounds of the three modes, interleaved")
    ap.add_argument("--pin", type=int, default=None, metavar="CPU",
                    help="also run MCAP + dashboard with the loop pinned to CPU (realtime.cpu; "
                         "the writer then runs on the other CPUs)")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()}")
    modes = {"telemetry off": ["--no-log"], "MCAP": [], "MCAP + dashboard": ["--dashboard", "--rrd"]}
    if args.pin is not None:
        modes[f"... loop on CPU {args.pin}"] = ["--dashboard", "--rrd", "--set",
                                              f"realtime.cpu={args.pin}"]
    results = {m: [] for m in modes}
    with tempfile.TemporaryDirectory() as d:
        robot = yaml.safe_load((ROOT / "configs" / "a465.yaml").read_text())
        robot = copy.deepcopy(robot)  # host stalls must not end a measurement early
        robot["safety"]["max_speed_deg_s"] = [1e5] * 6
        robot["safety"]["max_tracking_error_rad"] = [10.0] * 6
        robot["safety"]["max_torque_rate_nm_s"] = [1e9] * 6
        robot_file = Path(d) / "robot.yaml"
        robot_file.write_text(yaml.safe_dump(robot))
        for r in range(args.rounds):
            for name, extra in modes.items():
                out = Path(d) / f"{name.replace(' ', '_')}_{r}"
                flags = list(extra)
                if "--rrd" in flags:
                    flags[flags.index("--rrd")] = "--rrd"
                    flags.insert(flags.index("--rrd") + 1, str(out) + ".rrd")
                    flags += ["--dashboard-port", str(19876 + r)]
                argv = ["run", "--iterations", "1", "--duration", f"{args.seconds:g}", "--tau-f",
                        "0", "--pacing", "realtime", "--quiet", "--out", str(out),
                        "--set", f"robot={robot_file}", "--set", "safety.max_consecutive_misses=1000000",
                        "--set", "safety.max_miss_ratio=1.0"] + flags
                before = os.times()
                with contextlib.redirect_stdout(io.StringIO()):
                    cli(argv)
                after = os.times()  # the writer process, reaped: its CPU is the children's
                writer_cpu = (after.children_user + after.children_system
                              - before.children_user - before.children_system)
                s = json.loads((out / "summary.json").read_text())
                it = s["sets"][0]["iterations"][0]
                size = sum(f.stat().st_size for f in out.glob("*/*.mcap"))
                results[name].append((it["deadline_misses"], it["cycles"], it["lateness_us_p99"],
                                      it["cycle_us_p50"], it["cycle_us_p99"], size,
                                      writer_cpu / args.seconds))
    import numpy as np

    print(f"{'mode':<18} {'misses per round':>26} {'miss ratio':>10} {'lateness p99 [us]':>18} "
          f"{'cycle p50 / p99 [us]':>21} {'MCAP bytes/trial':>17} {'write rate':>11} "
          f"{'writer CPU':>10}")
    for name, rows in results.items():
        misses = ",".join(str(m) for m, *_ in rows)
        ratio = sum(m for m, *_ in rows) / max(1, sum(m + c for m, c, *_ in rows))
        p99 = float(np.median([r[2] for r in rows]))
        c50, c99 = (float(np.median([r[i] for r in rows])) for i in (3, 4))
        size = max(r[5] for r in rows)
        rate = f"{size / args.seconds / 1e3:.0f} kB/s" if size else "-"
        cpu = float(np.median([r[6] for r in rows]))
        print(f"{name:<18} {misses:>26} {ratio:>10.3%} {p99:>18.0f} {c50:>10.2f} / {c99:<8.2f} "
              f"{size:>17,d} {rate:>11} {cpu:>10.0%}")
    print("(lateness p99, cycle times and the writer's CPU (its process time over the trial's "
          "length, start-up included): the median over the rounds)")


if __name__ == "__main__":
    main()
