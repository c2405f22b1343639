"""`ailc-hw sweep` and its report: points, parallel runs (local pool and a real Ray instance give the
same summaries), resuming a killed sweep without rerunning finished points, and the report's figures
computed from the run directories."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ailc_hw.cli import main
from ailc_hw.schema import ConfigError
from ailc_hw.sweep.grid import SweepSpec, parse_grid_option, points

QUICK = ["--set", "iterations=2", "--set", "trial_duration_s=1"]


def _summaries(sweep_dir: Path) -> dict:
    """Each point's summary.json without what depends on the machine's speed."""
    volatile = ("wall_s", "_us_", "realtime", "telemetry", "config_file", "bytes")

    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items() if not any(t in k + "_" for t in volatile)}
        if isinstance(o, list):
            return [clean(v) for v in o]
        return o

    pts = json.loads((sweep_dir / "sweep.json").read_text())["points"]
    return {p["id"]: clean(json.loads((sweep_dir / p["id"] / "summary.json").read_text()))
            for p in pts}


def test_points_drop_the_windows_of_laws_that_ignore_them():
    spec = SweepSpec(grid={"tau_f": [0, 0.5, 1], "plant.noise_std_rad": [0, 1e-5]},
                     laws=["paper", "ptype", "pd"], seeds=2)
    pts = points(spec)
    assert len(pts) == 3 * 2 * 2 + 2 * 2 + 2 * 2
    assert len({p.id for p in pts}) == len(pts)
    assert all("tau_f" not in p.params for p in pts if p.law != "paper")
    assert [p.id for p in points(spec)] == [p.id for p in pts]  # stable: the directory names
    assert parse_grid_option("plant.model_error.mass=0.8,1,1.2") == \
        ("plant.model_error.mass", [0.8, 1, 1.2])
    with pytest.raises(ConfigError, match="expected KEY=V1,V2"):
        parse_grid_option("tau_f")


def test_a_bad_point_is_refused_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "--grid", "plant.noise_std_rad=0,5", "--out", str(out), *QUICK]) == 2
    err = capsys.readouterr().err
    assert "plant.noise_std_rad = 5" in err and "le=0.1" in err
    assert not out.exists()
    assert main(["sweep", "--laws", "paper,itype", "--out", str(out)]) == 2
    assert "no such law 'itype'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "sw"
    assert main(["sweep", "--grid", "tau_f=0,0.5", "--laws", "paper,ptype", "--jobs", "2",
                 "--quiet", "--out", str(out), *QUICK]) == 0
    return out


def test_local_pool_and_ray_give_identical_summaries(local_sweep, tmp_path):
    import ray  # the README's test command installs '.[test,cluster]'
    out = tmp_path / "sw"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert main(["sweep", "--grid", "tau_f=0,0.5", "--laws", "paper,ptype", "--ray", "auto",
                     "--quiet", "--out", str(out), *QUICK]) == 0
        used = ray.cluster_resources().get("CPU")
    finally:
        ray.shutdown()
    assert used == 2
    local, remote = _summaries(local_sweep), _summaries(out)
    assert len(local) == 3 and local == remote
    for s in local.values():
        assert s["ended"] == "completed" and len(s["sets"][0]["iterations"]) == 2


def test_sweep_report_from_the_run_directories(local_sweep):
    assert main(["report", str(local_sweep)]) == 0
    report = local_sweep / "report"
    md = (report / "sweep.md").read_text()
    assert (report / "esum_vs_k.png").stat().st_size > 10_000
    import matplotlib.pyplot as plt

    from ailc_hw.sweep.report import build_curves, grouped
    from ailc_hw.sweep.runner import load_sweep

    fig = build_curves(grouped(local_sweep, load_sweep(local_sweep)[1]), {}, plt)
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    assert all(float(t).is_integer() for t in ax.get_xticks() if lo <= t <= hi)  # whole k only
    assert ax.get_xlabel() == "iteration k" and ax.get_legend().get_texts()
    plt.close(fig)
    sums = _summaries(local_sweep)
    last = {(s["sets"][0]["law"], s["sets"][0]["tau_f"]): s["sets"][0]["iterations"][-1]["e_sum"]
            for s in sums.values()}
    assert f"{last[('paper', 0.5)]:.5f} (1)" in md and f"{last[('ptype', 0.0)]:.5f} (1)" in md
    from ailc_hw.sweep.report import gain_maps, grouped
    from ailc_hw.sweep.runner import load_sweep

    spec, pts = load_sweep(local_sweep)
    maps = gain_maps(grouped(local_sweep, pts), spec, ["tau_f", "tau_f"], {}, -1)
    ratio = maps[0]["ratio"]
    assert ratio[1, 1] == pytest.approx(last[("paper", 0.5)] / last[("paper", 0.0)])


def _count_runs(log: Path) -> int:
    return log.read_text().count("ailc-hw: paper.yaml") if log.exists() else 0


def test_a_killed_sweep_resumes_without_rerunning_finished_points(tmp_path):
    out = tmp_path / "sw"
    argv = [sys.executable, "-m", "ailc_hw.cli", "sweep", "--grid", "tau_f=0,0.5,1",
            "--jobs", "1", "--quiet", "--out", str(out),
            "--set", "iterations=3", "--set", "trial_duration_s=2"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 240
    first = None
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "sweep.json").exists():
            pts = json.loads((out / "sweep.json").read_text())["points"]
            done = [p["id"] for p in pts if (out / p["id"] / "summary.json").exists() and json.loads(
                (out / p["id"] / "summary.json").read_text())["ended"] == "completed"]
            if done:
                first = done[0]
                break
        time.sleep(0.05)
    assert first is not None, proc.stderr.read() if proc.poll() is not None else "timed out"
    os.killpg(proc.pid, signal.SIGKILL)  # no clean-up of any kind: the harshest stop
    proc.wait()
    before = (out / first / "summary.json").read_bytes()
    mtime = (out / first / "summary.json").stat().st_mtime_ns
    assert main(["sweep", "--resume", str(out), "--jobs", "1", "--quiet"]) == 0
    assert (out / first / "summary.json").read_bytes() == before
    assert (out / first / "summary.json").stat().st_mtime_ns == mtime
    assert _count_runs(out / "logs" / f"{first}.txt") == 1
    sums = _summaries(out)
    assert len(sums) == 3 and all(s["ended"] == "completed" for s in sums.values())
    assert all(len(s["sets"][0]["iterations"]) == 3 for s in sums.values())


def test_a_rerun_with_another_grid_into_the_same_directory_is_refused(local_sweep, capsys):
    assert main(["sweep", "--grid", "tau_f=0,2", "--out", str(local_sweep), *QUICK]) == 2
    assert "holds another sweep" in capsys.readouterr().err
