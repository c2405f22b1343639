"""Issue 25: what a researcher sees - the trial files read by mcap's own reader and published
decoders, their log times on the trial's clock, the report's figures and tables, the export, the
Rerun re-log and the terminal output."""

import json
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader

from ailc_hw.cli import main

from helpers import CONFIGS  # the repository's configs (the robot file), and the tests' setup


@pytest.fixture(scope="module")
def piped_run(tmp_path_factory):
    """Two sets of three 2 s trials, unpaced, logged (the paper's two windows), its output piped
    (not a terminal), as a script or CI sees it."""
    import os

    out = tmp_path_factory.mktemp("outputs") / "run"
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    proc = subprocess.run([sys.executable, "-m", "ailc_hw.cli", "run", "--iterations", "3",
                           "--duration", "2", "--out", str(out)], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


@pytest.fixture(scope="module")
def run2(piped_run):
    return piped_run[0]


def _files(run):
    return sorted(run.glob("*/trial_*.mcap"))


def test_every_topic_decodes_with_mcaps_reader_and_published_decoders(run2):
    """mcap's reader with mcap-protobuf-support's DecoderFactory alone stops at the first JSON
    topic (DecoderNotFoundError); with the JSON factory beside it every message decodes."""
    from mcap.exceptions import DecoderNotFoundError
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

    from ailc_hw.telemetry.mcap_decoders import JsonDecoderFactory

    path = _files(run2)[0]
    with open(path, "rb") as f:
        with pytest.raises(DecoderNotFoundError):
            for _ in make_reader(f, decoder_factories=[ProtobufDecoderFactory()]) \
                    .iter_decoded_messages():
                pass
    seen = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            seen.setdefault(channel.topic, []).append(decoded)
    assert len(seen["/joint_states"]) == 2001 and len(seen["/joint_states"][5].q) == 6
    assert seen["/learning"][0]["k"] == 0 and len(seen["/learning"][0]["theta"]) == 2001
    assert seen["/trial/summary"][0]["cycles"] == 2001
    assert seen["/loop/timing"][0]["cycles"] == 2001


def test_log_times_are_the_trials_own_time(run2):
    """An unpaced 2 s trial runs in a fraction of a second; its messages' log times still span
    2 s (trial start + t), and the file's metadata names the clock."""
    for path in _files(run2)[:2]:
        with open(path, "rb") as f:
            reader = make_reader(f)
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            times = [m.log_time for _, ch, m in reader.iter_messages(topics=["/joint_states"],
                                                                      log_time_order=False)]
        assert meta["log_time"]["clock"] == "trial"
        start = int(meta["log_time"]["trial_start_wall_ns"])
        assert times[0] == start and times[-1] - times[0] == 2_000_000_000
        assert np.all(np.diff(times) == 1_000_000)  # 1 kHz, one per millisecond of the trial


def test_read_trial_reads_both_clocks(run2):
    from ailc_hw.telemetry.mcap_log import read_trial

    t = read_trial(_files(run2)[0])
    assert t["joint_states"]["count"] == 2001 and t["summary"][0]["cycles"] == 2001


# --- the report's figures and tables -----------------------------------------------------------


@pytest.fixture(scope="module")
def report(run2, tmp_path_factory):
    from ailc_hw.replay import load_run, write_report

    out = tmp_path_factory.mktemp("report")
    trials = load_run(run2, per_trial_only=True)
    return trials, write_report(trials, out), out


def test_theta_figure_has_a_colour_bar_for_k_and_a_unit():
    from ailc_hw.report_figures import build_theta

    fig = build_theta("s", [(k, 1e-3, np.full(100, 0.1 * k)) for k in range(20)], "joint_si")
    main_ax, bar_ax = fig.axes  # the plot and its colour bar
    assert bar_ax.get_ylabel() == "iteration k"
    assert all(float(v).is_integer() for v in bar_ax.get_yticks())
    assert main_ax.get_ylabel() == "theta_k(t) [N m]" and main_ax.get_xlabel() == "t [s]"
    assert main_ax.get_title()
    assert build_theta("s", [(0, 1e-3, np.ones(5))], "motor_volts").axes[0].get_ylabel() \
        == "theta_k(t) [V]"


def test_loop_timing_has_titles_labels_and_says_unpaced():
    from ailc_hw.report_figures import build_loop_timing

    cyc, lat = np.linspace(1, 9, 100), np.zeros(100)
    fig = build_loop_timing(cyc, lat, paced=False)
    left, right = fig.axes
    assert left.get_title() and left.get_xlabel() == "cycle time [us]" and left.get_ylabel()
    assert right.get_title()
    assert "unpaced: no lateness" in " ".join(t.get_text() for t in right.texts)
    assert not right.patches  # no histogram bar at 0
    left, right = build_loop_timing(cyc, np.linspace(0, 50, 100), paced=True).axes
    assert right.patches and right.get_xlabel() == "lateness [us]" and right.get_ylabel()


def test_fig4_has_integer_ticks_and_marks_where_the_law_switched():
    from ailc_hw.report_figures import build_e_sum, law_marks

    trials = [{"k": k, "law": "-" if k == 0 else "L1" if k < 7 else "L2"} for k in range(10)]
    marks = law_marks(trials)
    assert marks == [(7, "(9) froze theta")]
    fig = build_e_sum({"a": (0.5, list(range(10)), list(np.linspace(1, 0.1, 10)))}, {"a": marks})
    ax = fig.axes[0]
    fig.canvas.draw()
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("(9) froze theta at k = 7" in t for t in labels)
    assert any(line.get_xdata()[0] == 6.5 for line in ax.lines)  # between k = 6 and k = 7
    # three trials: matplotlib's default ticks were 0, 0.25, 0.5, ...
    ax = build_e_sum({"a": (0.5, [0, 1, 2], [1.0, 0.5, 0.3])}).axes[0]
    ax.figure.canvas.draw()
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks), ticks


def test_report_draws_tracking_error_and_torque_against_the_limits(report, run2):
    from ailc_hw.replay import joint_states, robot_from_log
    from ailc_hw.report_figures import build_joints

    trials, md, out = report
    text = md.read_text()
    names = sorted({t["set"] for t in trials})
    assert len(names) == 2
    for name in names:
        assert (out / f"joints_{name}.png").stat().st_size > 10_000
        assert f"(joints_{name}.png)" in text
    robot = robot_from_log(trials[0])
    s = [t for t in trials if t["set"] == names[0]]
    runs = [(t["k"], np.arange(joint_states(t)["count"]) * 1e-3,
             joint_states(t)["q_d"] - joint_states(t)["q"], joint_states(t)["tau"])
            for t in (s[0], s[-1])]
    fig = build_joints(names[0], runs, robot.tau_max, robot.tau_max)
    axes = np.array(fig.axes).reshape(6, 2)
    assert [a.get_ylabel() for a in axes[:, 0]] == [f"qtilde_{j} [rad]" for j in range(1, 7)]
    assert [a.get_ylabel() for a in axes[:, 1]] == [f"tau_{j} [N m]" for j in range(1, 7)]
    # the limits drawn at +-limits.torque_nm of each joint
    for j in range(6):
        levels = {round(abs(line.get_ydata()[0]), 6) for line in axes[j, 1].lines[2:]}
        assert robot.tau_max[j] in levels
    assert "limits.torque_nm" in [t.get_text() for t in axes[5, 1].get_legend().get_texts()]
    # each trial's line is its envelope (1000 buckets: 2 points each, where a bucket holds 3
    # samples or more): every extreme of the trial drawn, in time order
    for j in range(6):
        for line, (_, t, qt, _) in zip(axes[j, 0].lines, runs):
            x, y = line.get_xdata(), line.get_ydata()
            per = len(t) // 1000
            assert len(x) == (len(t) if per < 3 else 2000 + len(t) - 1000 * per)
            assert np.all(np.diff(x) >= 0)
            assert (y.max(), y.min()) == (qt[:, j].max(), qt[:, j].min())


def test_the_envelope_keeps_every_bucket_extreme():
    from ailc_hw.report_figures import envelope

    t = np.arange(20001) * 1e-3
    y = np.random.default_rng(3).normal(size=t.size)
    x, e = envelope(t, y, 1000)
    per = 20
    buckets = y[:20000].reshape(1000, per)
    assert np.array_equal(e[:2000:2], np.where(buckets.argmin(1) < buckets.argmax(1),
                                               buckets.min(1), buckets.max(1)))
    assert np.array_equal(np.sort(e[:2000].reshape(1000, 2), axis=1)[:, 0], buckets.min(1))
    assert x[-1] == t[-1] and e[-1] == y[-1]  # the sample past the last bucket
    short = envelope(t[:100], y[:100], 1000)  # under 3 samples a bucket: every sample drawn
    assert np.array_equal(short[0], t[:100]) and np.array_equal(short[1], y[:100])


def test_report_md_has_short_e_sum_and_rms_and_max_per_joint(report, run2):
    trials, md, _ = report
    text = md.read_text()
    e = trials[0]["e_sum"]
    assert f"| {e:.5g} |" in text and repr(e) not in text
    assert "| k | e_sum [rad] | joint 1 | joint 2 | joint 3 | joint 4 | joint 5 | joint 6 |" in text
    t = trials[-1]
    assert len(t["rms_qtilde"]) == 6 and all(0 < r <= m for r, m in zip(t["rms_qtilde"],
                                                                       t["max_qtilde"]))
    assert f"{1e3 * t['rms_qtilde'][0]:.3g} / {1e3 * t['max_qtilde'][0]:.3g}" in text
    # the logged max per joint is the session's own sup_t |qtilde_i| (summary.json)
    summary = json.loads((run2 / "summary.json").read_text())
    it = next(s for s in summary["sets"] if s["name"] == t["set"])["iterations"][t["k"]]
    assert t["max_qtilde"] == pytest.approx(it["sup_qtilde"], rel=1e-12)


def test_sweep_heat_map_title_fits_and_text_reads_on_dark_cells(tmp_path):
    from types import SimpleNamespace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ailc_hw.sweep.report import plot_gain_maps

    class Keep:  # plt, keeping the figure that plot_gain_maps closes
        subplots = staticmethod(plt.subplots)

        def close(self, fig):
            self.fig = fig

    keep = Keep()
    ratio = np.array([[0.2, 0.6, 1.0], [1.0, 1.4, 1.8]])
    spec = SimpleNamespace(grid={"plant.noise_std_rad": [0, 1e-4, 1e-3], "tau_b": [0, 0.5]})
    plot_gain_maps([{"tau_f": 0.5, "ratio": ratio}], spec, ["plant.noise_std_rad", "tau_b"], -1,
                   tmp_path / "gain.png", keep)
    fig = keep.fig
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()  # the saved figure's canvas is the base one
    box = fig._suptitle.get_window_extent(renderer)
    page = fig.bbox
    assert box.x0 >= page.x0 and box.x1 <= page.x1 and box.y1 <= page.y1  # not cut off
    colours = {t.get_text(): t.get_color() for t in fig.axes[0].texts}
    assert colours["0.20"] == "white" and colours["1.80"] == "white"  # the darkest cells
    assert colours["1.00"] == "black"  # white cell


@pytest.mark.parametrize("fmt", ["csv", "npz"])
def test_export_writes_one_file_per_trial_with_named_columns(run2, tmp_path, fmt):
    from ailc_hw.telemetry.mcap_log import read_trial

    assert main(["export", str(run2), "--format", fmt, "--out", str(tmp_path)]) == 0
    files = sorted(tmp_path.glob(f"*/trial_*.{fmt}"))
    assert len(files) == 6  # 2 sets x 3 trials
    first = next(f for f in files if f.parent.name == _files(run2)[0].parent.name
                 and f.stem == "trial_00")
    if fmt == "csv":
        lines = first.read_text().splitlines()
        names = lines[1].split(",")
        data = np.loadtxt(first, delimiter=",", skiprows=2)
    else:
        z = np.load(first)
        names, data = list(z["columns"]), z["data"]
        assert np.array_equal(z["q1_rad"], data[:, names.index("q1_rad")])
    for col in ("slot", "t_s", "lateness_ns", "q1_rad", "q_d6_rad", "tau3_Nm", "qtilde2_rad"):
        assert col in names
    js = read_trial(_files(run2)[0])["joint_states"]
    assert data.shape[0] == js["count"] == 2001
    assert data[-1, names.index("t_s")] == pytest.approx(2.0)
    assert np.allclose(data[:, names.index("q1_rad")], js["q"][:, 0], rtol=1e-8, atol=1e-12)


# --- the terminal --------------------------------------------------------------------------------


def test_piped_output_does_not_wrap_and_keeps_units_and_names(piped_run):
    out, text = piped_run
    lines = text.splitlines()
    assert max(len(line) for line in lines) > 80  # rich's default piped width was 80
    # each set table's title whole on one line, its unit columns named with their units
    titles = [line for line in lines if line.strip().startswith("set ") and "frozen" in line
              or line.strip().startswith("set ") and "tau_f = " in line and "(" in line]
    assert titles and all(line.rstrip().endswith(")") or "from k = " in line for line in titles)
    assert any("cycle p50 [us]" in line for line in lines)
    assert any("e_sum [rad]" in line for line in lines)
    assert any("anticipative" in line and "causal" in line for line in lines)  # not "antici..."
    assert not any("…" in line for line in lines)  # nothing cut with an ellipsis
    for line in lines:
        if line.strip().startswith("k="):
            assert "e_sum=" in line and line.rstrip().endswith(" s)")  # one iteration, one line


def test_a_finished_run_leaves_no_lock_and_says_what_next(piped_run):
    out, text = piped_run
    assert not (out / ".lock").exists()
    assert f"ailc-hw report {out}" in text and f"ailc-hw export {out}" in text


def test_resuming_a_finished_run_says_there_was_nothing_to_do(piped_run, capsys):
    out, _ = piped_run
    assert main(["run", "--resume", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "nothing to do" in text and "3 trials" in text
    assert not (out / ".lock").exists()


def test_report_of_a_no_log_run_explains(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--iterations", "1", "--duration", "0.5", "--tau-f", "0", "--quiet",
                 "--no-log", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["report", str(out)]) == 1
    text = capsys.readouterr().out
    assert "--no-log" in text and "summary.json" in text


def test_calibrate_on_an_emulated_device_names_the_option(capsys):
    assert main(["calibrate", "--backend", "can", "--bridge", "sim"]) == 2
    assert "--calibration FILE" in capsys.readouterr().err


def test_sweep_names_the_shipped_studies(capsys):
    assert main(["sweep", "no-such-study"]) == 2
    err = capsys.readouterr().err
    for name in ("anticipation", "tune-dtype", "tune-ptype"):
        assert name in err
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    help_text = "".join(capsys.readouterr().out.split())  # argparse wraps at hyphens
    for name in ("anticipation", "tune-dtype", "tune-ptype"):
        assert name in help_text


# --- Rerun ---------------------------------------------------------------------------------------


def test_replayed_recording_is_batched_and_has_the_desired_path(run2, tmp_path):
    from rerun.chunk import RrdReader

    rrd = tmp_path / "replay.rrd"
    assert main(["replay", str(run2), "--rrd", str(rrd)]) == 0
    chunks = list(RrdReader(str(rrd)).stream().to_chunks())
    rows = {}
    for c in chunks:
        rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
    assert "/arm/desired" in rows
    assert rows["/arm/links"] == 6 * 51  # 6 trials of 2 s, 25 Hz arm samples: all of them kept
    # one chunk per entity and trial, not one per sample: 6 trials x (6 q + 6 q_d + 6 tau + error
    # + lateness + links + theta + ~2 path pieces + misses + e_sum) and the static rows
    assert len(chunks) < 6 * 30 + 40, len(chunks)


def test_an_unpaced_live_stream_is_cut_to_frames_and_trial_summaries(tmp_path):
    """Unpaced, a 20 s trial arrives in a fraction of a second: the live stream sends at most
    live_fps frames a second of frame_rows samples per plot (it sent every 10th cycle, and the
    web viewer fell 79.6 s behind), and the trial's theta_k(t) whole when it ends."""
    from rerun.chunk import RrdReader

    from ailc_hw.telemetry import ring as R
    from ailc_hw.telemetry.dashboard import Dashboard

    from helpers import CONFIGS as configs

    rrd = tmp_path / "live.rrd"
    dash = Dashboard(str(configs / "a465.yaml"), 1e-3, 20.0, rrd=str(rrd), serve=False,
                     live_fps=30.0, frame_rows=20)
    lay = R.Layout(6)
    rows = np.zeros((20001, lay.cols))
    rows[:, R.COL_SLOT] = np.arange(20001)
    rows[:, R.COL_T] = rows[:, R.COL_SLOT] * 1e-3
    import time

    dash.begin_trial({"k": 0})
    start = time.monotonic()
    for i in range(0, 20001, 2000):
        dash.add_rows(rows[i:i + 2000])
    elapsed = time.monotonic() - start
    dash.end_trial({"learning": {"k": 0, "dt": 1e-3, "theta": np.linspace(0, 1, 20001)},
                    "timing": {"misses": 0}, "set": "s"})
    dash.close()
    counts = {}
    for c in RrdReader(str(rrd)).stream().to_chunks():
        counts[c.entity_path] = counts.get(c.entity_path, 0) + c.num_rows
    frames = 2 + int(elapsed * 30)  # the first frame, one a 1/30 s, the trial's last
    assert counts["/joints/1/q"] - 1 <= frames * 20 < 2001  # (the static name row)
    assert counts["/arm/links"] <= frames
    assert counts["/learning/theta_k00"] >= 250  # the summary, over the whole trial


def test_the_torque_view_is_tall_enough_for_six_legend_entries():
    from ailc_hw.telemetry.dashboard import TORQUE_ROW_SHARES, blueprint

    assert TORQUE_ROW_SHARES[0] >= 2 * max(TORQUE_ROW_SHARES[1:])
    assert blueprint(6) is not None


def test_the_reports_flange_is_the_robots_and_the_report_never_loads_the_kernels(run2, tmp_path):
    """The report draws Fig. 2/3 with the logged robot's geometry in numpy (robot.geometry), the
    same flange as Robot.fk, and its process never imports numba (its import and kernel cache
    were ~1.3 s of CPU beside the figure workers)."""
    from ailc_hw.replay import load_run, robot_from_log
    from ailc_hw.robot import load

    geometry = robot_from_log(load_run(run2, per_trial_only=True))
    robot = load(CONFIGS / "a465.yaml")
    qs = np.random.default_rng(4).uniform(-np.pi, np.pi, (300, robot.n))
    want = np.array([robot.fk(q)[:3, 3] for q in qs])
    assert np.allclose(geometry.flange_positions(qs), want, rtol=0, atol=1e-12)
    assert np.array_equal(geometry.tau_max, robot.tau_max)
    code = ("import sys; from ailc_hw.cli import main; rc = main(['report', sys.argv[1], '--out', "
            "sys.argv[2]]); print('numba' in sys.modules); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code, str(run2), str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "r" / "fig23_path_causal.png").stat().st_size > 10_000
