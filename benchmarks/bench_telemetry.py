"""Issue 6 benchmark: paced 1 kHz trials on the wall-clock sim with telemetry off, with MCAP
logging, and with MCAP plus the Rerun dashboard (gRPC server on 127.0.0.1 and an .rrd), measured in
one run: deadline misses and lateness p99 for each, MCAP bytes per trial and the write rate.

Run: python benchmarks/bench_telemetry.py [--seconds 20] [--rounds 2]"""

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
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each paced trial")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of the three modes, interleaved")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()}")
    modes = {"telemetry off": ["--no-log"], "MCAP": [], "MCAP + dashboard": ["--dashboard", "--rrd"]}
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
                with contextlib.redirect_stdout(io.StringIO()):
                    cli(argv)
                s = json.loads((out / "summary.json").read_text())
                it = s["sets"][0]["iterations"][0]
                size = sum(f.stat().st_size for f in out.glob("*/*.mcap"))
                results[name].append((it["deadline_misses"], it["cycles"], it["lateness_us_p99"],
                                      it["lateness_us_max"], size))
    print(f"{'mode':<18} {'misses / cycles per round':>28} {'lateness p99 [us]':>22} "
          f"{'MCAP bytes per trial':>22} {'write rate':>12}")
    for name, rows in results.items():
        misses = ", ".join(f"{m}/{c}" for m, c, *_ in rows)
        p99 = ", ".join(f"{p:.0f}" for _, _, p, _, _ in rows)
        size = max(r[4] for r in rows)
        rate = f"{size / args.seconds / 1e3:.0f} kB/s" if size else "-"
        print(f"{name:<18} {misses:>28} {p99:>22} {size:>22,d} {rate:>12}")


if __name__ == "__main__":
    main()
