"""Issue 3 benchmark: the default `ailc-hw --backend sim` (2 sets x 20 trials x 20 s at 1 kHz =
800 simulated seconds), in-process and as the README's command, measured in one run: the default
(the simulator's compiled blocks, the two sets side by side on two threads), the sets one after
the other (--parallel-sets off), and every cycle through the HAL (--sim-stepping cycles, the path
hardware runs); the plant integration alone as the floor; the per-cycle cost split; the learning
update time. Run: python benchmarks/bench_experiment.py"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _in_process(cli, d: Path, *extra: str) -> tuple[float, dict]:
    out = d / ("run" + "".join(extra).replace("-", "_"))
    with contextlib.redirect_stdout(io.StringIO()):
        t = time.perf_counter()
        cli(["run", "--backend", "sim", "--quiet", "--out", str(out), *extra])
        wall = time.perf_counter() - t
    return wall, json.loads((out / "summary.json").read_text())


def _as_command(d: Path, *extra: str) -> float:
    """The README's command, imports and the warm cache's load included."""
    t = time.perf_counter()
    subprocess.run(["ailc-hw", "--backend", "sim", "--quiet", "--out", str(d / "cmd"), *extra],
                   check=True, stdout=subprocess.DEVNULL, cwd=d)
    wall = time.perf_counter() - t
    shutil.rmtree(d / "cmd")
    return wall


def _plant_only(slots: int) -> float:
    """The plant integration alone: the default run's 800 000 RK4 steps in one compiled loop."""
    from numba import njit

    from ailc_hw.config.experiment import load_experiment
    from ailc_hw.sim import plant as pl
    from ailc_hw.sim.backend import SimBackend

    @njit
    def steps(count, P, F, n, S, W, x, tau, ext, dt, substeps):
        for i in range(count):
            pl.step(P, F, n, S, W, x, tau, ext, i * dt, dt, substeps)

    exp, robot = load_experiment(ROOT / "configs" / "paper.yaml")
    sim = SimBackend(robot, exp.plant, 1.0 / exp.rate_hz)
    sim.set_state(np.zeros(robot.n), np.zeros(robot.n))  # the cost does not depend on the state
    args = (sim.P, sim.F, robot.n, sim.S, sim.W, sim.x, np.zeros(robot.n), sim._ext, sim.dt,
            exp.plant.substeps)
    steps(10, *args)
    t = time.perf_counter()
    steps(slots, *args)
    return time.perf_counter() - t


def _split(s: dict) -> tuple[float, list[float], float]:
    its = [r for st in s["sets"] for r in st["iterations"]]
    cycles = sum(r["cycles"] for r in its)
    trial_wall = sum(r["wall_s"] for r in its)
    med = lambda key: float(np.median([r[key] for r in its]))  # noqa: E731
    phases = [med("write_us_p50"), med("read_us_p50"), med("compute_us_p50")]
    return trial_wall, phases, trial_wall / cycles * 1e6


def main() -> None:
    from ailc_hw import learning
    from ailc_hw.cli import main as cli
    from ailc_hw.estimators import dirty_derivative_offline

    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        with contextlib.redirect_stdout(io.StringIO()):
            # compile / warm numba's cache and the reference's (the default 20 s trial) first
            cli(["run", "--backend", "sim", "--iterations", "1", "--quiet", "--out",
                 str(d / "warm")])
        modes = {"side by side": (), "one after the other": ("--parallel-sets", "off"),
                 "cycles": ("--sim-stepping", "cycles")}
        runs = {name: _in_process(cli, d, *extra) for name, extra in modes.items()}
        commands = {name: _as_command(d, *extra) for name, extra in modes.items()}
        commands["side by side, --no-log"] = _as_command(d, "--no-log")
    s = runs["one after the other"][1]
    its = [r for st in s["sets"] for r in st["iterations"]]
    slots = sum(r["cycles"] for r in its)
    simulated = slots * s["dt"]
    plant = _plant_only(slots)
    print(f"default run, {simulated:.0f} simulated s ({slots} cycles), logs on; same session:")
    print("  mode (blocks unless cycles)   in-process wall   sum of trial walls   as a command "
          "(imports included)")
    for name, (wall, summary) in runs.items():
        trial_wall = _split(summary)[0]
        print(f"  {name:27s}   {wall:6.2f} s {simulated / wall:5.1f}x   {trial_wall:6.2f} s   "
              f"{commands[name]:6.2f} s = {simulated / commands[name]:5.1f}x real time")
    print(f"  side by side, --no-log as a command: {commands['side by side, --no-log']:.2f} s = "
          f"{simulated / commands['side by side, --no-log']:.1f}x")
    print(f"  side by side / one after the other, as commands: "
          f"{commands['one after the other'] / commands['side by side']:.2f}x faster")
    print(f"plant integration alone (the same {slots} RK4 steps in one compiled loop): "
          f"{plant:.2f} s; one after the other, the trials / plant alone = {_split(s)[0] / plant:.2f}"
          f"; the default command / plant alone = {commands['side by side'] / plant:.2f}")
    print("per-cycle cost, one set at a time, median over trials of the per-trial p50 [us]:   "
          "blocks   cycles")
    split = {"blocks": _split(s), "cycles": _split(runs["cycles"][1])}
    labels = ("plant step (write: saturation + RK4, 4 forward dynamics)",
              "encoder model (read)", "estimator + controller + supervisor (compute)")
    for k, label in enumerate(labels):
        print(f"  {label:58s} {split['blocks'][1][k]:6.2f}   {split['cycles'][1][k]:6.2f}")
    over = {name: v[2] - sum(v[1]) for name, v in split.items()}
    print(f"  {'loop overhead (mean wall - phases)':58s} {over['blocks']:6.2f}   "
          f"{over['cycles']:6.2f}")
    print(f"  {'mean wall per cycle':58s} {split['blocks'][2]:6.2f}   {split['cycles'][2]:6.2f}")
    # learning between trials: w by (13) with rho_w, then (4) with tau_f = 1 s, on 20 001 samples
    rng = np.random.default_rng(0)
    qbar = np.cumsum(rng.normal(size=(20001, 6)), axis=0) * 1e-4
    theta = np.zeros(20001)
    best_l1 = best_w = np.inf
    for _ in range(20):
        t = time.perf_counter()
        w = dirty_derivative_offline(qbar, 0.2, 1e-3)
        t1 = time.perf_counter()
        learning.l1(theta, w, 1e-3, 10.0, 1.0, 9.5, 0.0, 1.0)
        t2 = time.perf_counter()
        best_w, best_l1 = min(best_w, t1 - t), min(best_l1, t2 - t1)
    print(f"learning update (4)+(6) with window sup, 20 s at 1 kHz: {best_l1 * 1e3:.2f} ms "
          f"(target <= 10 ms); off-line w by (13): {best_w * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
