"""A plain (non-editable) install runs from any directory (issue 9.2): the presets ship as package
data, and drivers/ and sim_backend/ install as ailc_hw.drivers and ailc_hw.sim, not as top-level
packages. The wheel is built from this checkout and installed (without dependencies: those of
this environment serve) into a folder of its own; the run starts in another directory."""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_installs_and_runs_from_another_directory(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(ROOT), "-w",
                    str(wheels)], check=True, capture_output=True, timeout=300)
    wheel = next(wheels.glob("ailc_hw-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for shipped in ("ailc_hw/configs/paper.yaml", "ailc_hw/configs/a465.yaml",
                    "ailc_hw/configs/can.yaml", "ailc_hw/configs/a465-bridge.dbc",
                    "ailc_hw/sim/backend.py", "ailc_hw/drivers/a465_bridge/backend.py",
                    "ailc_hw/configs/quanser.yaml", "ailc_hw/drivers/quanser_hil/backend.py",
                    "ailc_hw/firmware/core/bridge.c", "ailc_hw/firmware/core/bridge.h",
                    "ailc_hw/firmware/host/host_abi.c"):
        assert shipped in names
    assert not [n for n in names if n.split("/")[0] in ("drivers", "sim_backend", "configs",
                                                        "firmware", "quanser")]
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    str(target), str(wheel)], check=True, capture_output=True, timeout=300)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target)}
    probe = subprocess.run(
        [sys.executable, "-c", "import ailc_hw, ailc_hw.sim, ailc_hw.presets as p; "
         "print(ailc_hw.__file__); print(p.preset('paper')); print(p.resolve('paper-literal'))"],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120, check=True)
    assert all(line.startswith(str(target)) for line in probe.stdout.split())
    done = subprocess.run(
        [sys.executable, "-m", "ailc_hw.cli", "--backend", "sim", "--iterations", "1",
         "--duration", "0.2", "--quiet", "--no-log", "--out", "run"],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads((elsewhere / "run" / "summary.json").read_text())
    assert summary["ended"] == "completed" and summary["config_file"].startswith(str(target))
