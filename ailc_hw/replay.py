"""Read a run back from its MCAP logs alone: the per-iteration table, a re-log to Rerun, and the
report (the paper's Fig. 2-4, theta_k(t), the loop timing histogram) as PNG files and Markdown."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from .measures import e_sum, max_per_joint, rms_per_joint
from .persist import atomic_write_bytes
from .safe_files import ensure_dir
from .telemetry.mcap_log import TOPIC_JOINTS, TRIAL_TOPICS, read_trial, trial_files


def e_sum_from_log(js: dict) -> float:
    """The paper's e_sum = sup_t sum_i |qtilde_i(t)| from the logged q_d and q."""
    if js["count"] == 0:
        return float("nan")
    return e_sum(js["q_d"] - js["q"])


def _read_trial_topics(path: Path) -> dict:
    """read_trial of the end-of-trial messages, their long lists as numpy arrays (a worker of
    load_run's pool returns them: arrays cross the pipe in one piece)."""
    t = read_trial(path, TRIAL_TOPICS)
    for m in t["learning"]:
        for key in ("theta", "w"):
            if m.get(key) is not None:
                m[key] = np.asarray(m[key], float)
    for m in t["timing"]:
        for key in ("lateness_ns", "read_ns", "compute_ns", "write_ns", "slots"):
            if m.get(key) is not None:
                m[key] = np.asarray(m[key], np.int64)
    return t


def _k_of(path: Path, meta: dict, default: int) -> int:
    """The trial's k: its metadata's, else its file name's (trial_KK.mcap), never its place in
    the list (a file whose metadata is lost would take another trial's k)."""
    if str(meta.get("k", "")).isdigit():
        return int(meta["k"])
    m = re.fullmatch(r"trial_(\d+)\.mcap(\.part)?", Path(path).name)
    return int(m.group(1)) if m else default


def intact(trial: dict) -> bool:
    """Whether the trial's cycles can be drawn (a cut, empty or random file has none)."""
    js = joint_states(trial)
    return bool(js["count"]) and "q" in js and "q_d" in js


def load_run(path: Path, per_trial_only: bool = False, pool=None,
             skipped: list | None = None) -> list[dict]:
    """Every trial of a run directory (or one trial file), read and summarised. per_trial_only:
    skip the per-cycle joint states where the trial's own summary message gives its e_sum (a
    figure over all trials needs no more; older logs and cut trials are read in full); those
    reads go on ``pool`` when one is given (a process pool: the JSON of 40 trials' learning and
    timing messages is 1.1 s to parse)."""
    path = Path(path)
    files = [path] if path.is_file() else trial_files(path, skipped)
    trials = []
    if per_trial_only:
        topics = (pool.map(_read_trial_topics, files, chunksize=max(1, len(files) // 8)) if pool
                  else map(_read_trial_topics, files))
    else:
        topics = [None] * len(files)
    for f, t in zip(files, topics):
        if t is None or not (t["summary"] and t["summary"][0].get("e_sum") is not None):
            t = read_trial(f)
        meta = t["metadata"].get("trial", {})
        js = t["joint_states"]
        learning = t["learning"][0] if t["learning"] else {}
        timing = t["timing"][0] if t["timing"] else {}
        summary = t["summary"][0] if t["summary"] else {}
        trips = [e for e in t["events"] if e["kind"] == "trip"]
        logged = summary.get("e_sum")
        t.update({"set": meta.get("set", f.parent.name), "k": _k_of(f, meta, len(trials)),
                  "tau_b": float(meta.get("tau_b", "nan")), "tau_f": float(meta.get("tau_f", "nan")),
                  "e_sum": float(logged) if logged is not None else e_sum_from_log(js),
                  "samples": js["count"] if js["count"] else int(summary.get("cycles", 0)),
                  "law": learning.get("law", "?"),
                  "theta_max": float(np.max(learning["theta"])) if learning.get("theta") is not None else
                  float(np.max(js["theta"])) if js["count"] else float("nan"),
                  "misses": timing.get("misses", 0), "tripped": trips[0]["detail"] if trips else None,
                  **_joint_errors(summary, js)})
        trials.append(t)
    return trials


def _joint_errors(summary: dict, js: dict) -> dict:
    """Each joint's RMS and max tracking error [rad]: from the summary message, else (older logs,
    a trial cut short) from the cycles when they were read, else None."""
    if summary.get("rms_qtilde") is not None:
        return {"rms_qtilde": [float(v) for v in summary["rms_qtilde"]],
                "max_qtilde": [float(v) for v in summary["max_qtilde"]]}
    if js["count"]:
        q_tilde = js["q_d"] - js["q"]
        return {"rms_qtilde": rms_per_joint(q_tilde).tolist(),
                "max_qtilde": max_per_joint(q_tilde).tolist()}
    return {"rms_qtilde": None, "max_qtilde": None}


def _read_joint_states(path: str) -> dict:
    return read_trial(path, (TOPIC_JOINTS,))["joint_states"]


def joint_states(trial: dict) -> dict:
    """The trial's per-cycle joint states, read now if load_run skipped them (or collected from
    the reader prefetch_joint_states started)."""
    pending = trial.pop("_joint_states_future", None)
    if pending is not None:
        trial["joint_states"] = pending.result()
    elif trial["joint_states"]["count"] == 0 and trial["samples"]:
        trial["joint_states"] = _read_joint_states(trial["path"])
    return trial["joint_states"]


def prefetch_joint_states(trials: list[dict], pool, started: dict | None = None) -> None:
    """Start reading the cycles of the trials the report draws (the first and the last of each
    set) on `pool`, while this process imports matplotlib and draws: the Python mcap reader
    walking ~20 000 records a trial is most of the report's time. ``started``: reads already
    submitted by path (start_drawn_reads), used where they match."""
    started = started or {}
    sets: dict[str, list[dict]] = {}
    for t in trials:
        sets.setdefault(t["set"], []).append(t)
    for s in sets.values():
        s.sort(key=lambda t: t["k"])
        for t in {id(s[0]): s[0], id(s[-1]): s[-1]}.values():
            if t["joint_states"]["count"] == 0 and t["samples"]:
                t["_joint_states_future"] = started.get(str(t["path"])) or pool.submit(
                    _read_joint_states, t["path"])


def start_drawn_reads(run_dir: Path, pool) -> dict:
    """Before anything is read: submit the cycles of the first and the last trial file of each
    set directory (those the report draws, in a run's layout), so that they are read first."""
    by_set: dict[Path, list[Path]] = {}
    for f in trial_files(run_dir) if Path(run_dir).is_dir() else []:
        by_set.setdefault(f.parent, []).append(f)
    return {str(f): pool.submit(_read_joint_states, f)
            for files in by_set.values() for f in dict.fromkeys((files[0], files[-1]))}


def print_replay(console, trials: list[dict]) -> None:
    from rich.markup import escape
    from rich.table import Table

    tab = Table(title="replay from the MCAP logs")
    widest = max((len(t["set"]) for t in trials), default=3)
    for col in ("set", "k", "e_sum [rad]", "max RMS qtilde [mrad]", "max |qtilde| [mrad]", "law",
                "max theta", "misses", "samples", "messages", "file"):
        # a unit in brackets is printed, not taken for markup; a set's name is never cut
        tab.add_column(escape(col), justify="right", no_wrap=col == "set",
                       min_width=widest if col == "set" else None)
    for t in trials:
        note = " (recovered)" if t["recovered"] else ""
        worst = [_mrad(None if t[key] is None else max(t[key]))
                 for key in ("rms_qtilde", "max_qtilde")]
        tab.add_row(t["set"], str(t["k"]), f"{t['e_sum']:.5g}", *worst, t["law"],
                    f"{t['theta_max']:.4g}",
                    str(t["misses"]), str(t["samples"]), str(t["messages"]),
                    Path(t["path"]).name + note)
    console.print(tab)
    for t in trials:
        if t["recovered"]:
            console.print(f"{t['path']}: truncated file, {t['messages']} intact messages recovered "
                          f"({t['joint_states']['count']} joint states, slots "
                          f"{int(t['joint_states']['slot'][0]) if t['joint_states']['count'] else '-'}"
                          f"..{int(t['joint_states']['slot'][-1]) if t['joint_states']['count'] else '-'})")


def robot_from_log(trial: dict | list):
    """The robot description attached to the log (not the one on disk today): of the first
    trial that has it, given several; its geometry (robot.geometry: the limits and the flange,
    without the compiled kernels)."""
    trials = trial if isinstance(trial, list) else [trial]
    for t in trials:
        text = t["attachments"].get("robot.yaml")
        if text is not None:
            return _robot_from_text(text)
    raise ValueError(f"{trials[0]['path'] if trials else 'the run'}: no robot.yaml attachment")


def robot_of_run(run_dir: Path):
    """The robot attached to a run's first trial file (the one write_report draws with), read
    through the file's attachment index alone, on a thread while the logs are still read."""
    first = trial_files(run_dir)[0] if Path(run_dir).is_dir() else Path(run_dir)
    with open(first, "rb") as f:  # a damaged first file: write_report finds another's
        for a in make_reader(f).iter_attachments():
            if a.name == "robot.yaml":
                return _robot_from_text(bytes(a.data))
    raise ValueError(f"{first}: no robot.yaml attachment")


def _robot_from_text(text: bytes):
    from .robot.geometry import load_geometry as load

    with tempfile.TemporaryDirectory(prefix="ailc-hw-") as tmp:  # removed when loaded
        path = Path(tmp) / "robot.yaml"
        path.write_bytes(text)
        return load(path)


def relog_to_rerun(trials: list[dict], rrd: str | None, serve: bool, port: int = 9876) -> str | None:
    if not trials:
        return None
    first = trials[0]
    dt = float(first["metadata"].get("trial", {}).get("dt", "0.001"))
    robot_file = tempfile.NamedTemporaryFile("wb", suffix=".yaml", delete=False)
    robot_file.write(first["attachments"]["robot.yaml"])
    robot_file.close()
    try:
        return _relog(trials, first, dt, robot_file.name, rrd, serve, port)
    finally:
        Path(robot_file.name).unlink(missing_ok=True)  # no temporary file is left behind


def _relog(trials, first, dt, robot_path, rrd, serve, port):
    from .telemetry import ring as R
    from .telemetry.dashboard import Dashboard

    js0 = first["joint_states"]
    duration = (int(js0["slot"][-1]) + 1) * dt if js0["count"] else 1.0
    dash = Dashboard(robot_path, dt, duration, rrd=rrd, serve=serve, port=port,
                     reference_xyz=None, buffered=True)
    if js0["count"]:  # the desired path, as the live run shows it: the flange along q_d
        dash.log_desired([dash.robot.fk(q)[:3, 3] for q in js0["q_d"][::20]])
    for t in trials:
        js = t["joint_states"]
        dash.begin_trial({"k": t["k"]})
        if js["count"]:
            lay = R.Layout(np.asarray(js["q"]).shape[1])
            rows = np.zeros((js["count"], lay.cols))
            rows[:, R.COL_SLOT] = js["slot"]
            rows[:, R.COL_T] = js["t"]
            rows[:, R.COL_START_NS] = js["start_ns"]
            rows[:, R.COL_LATENESS_NS] = js["lateness_ns"]
            rows[:, R.COL_THETA] = js["theta"]
            for key, cols in (("q", lay.q), ("q_d", lay.q_d), ("qbar", lay.qbar),
                              ("nu", lay.nu), ("tau", lay.tau)):
                rows[:, cols] = js[key]
            dash.add_rows(rows)  # the whole trial in one block: one chunk per entity
        dash.end_trial({"learning": t["learning"][0] if t["learning"] else None,
                        "timing": t["timing"][0] if t["timing"] else None, "set": t["set"]})
    uri = dash.uri
    dash.close()
    return uri


def _set_runs(s: list[dict]) -> list[dict]:
    """The trials of a set the report draws cycle by cycle: the first and the last."""
    return list({id(t): t for t in (s[0], s[-1])}.values())


def _joint_runs(s: list[dict], step: int = 8) -> list:
    """[(k, t, qtilde, tau)] of the first and last trial, every step-th cycle (2500 points a
    20 s trial on a 4-inch-wide panel: the lines look the same, the figure draws in a fraction
    of the time)."""
    runs = []
    for t in _set_runs(s):
        js = joint_states(t)
        if js["count"] and "tau" in js:
            dt = float(t["metadata"].get("trial", {}).get("dt", "0.001"))
            runs.append((t["k"], js["slot"][::step] * dt, (js["q_d"] - js["q"])[::step],
                         js["tau"][::step]))
    return runs


def _paced(trials: list[dict], lateness_us: np.ndarray) -> bool:
    """Whether the run kept deadlines: the logged pacing, else (older logs) any lateness."""
    pacing = {t["metadata"].get("trial", {}).get("pacing") for t in trials} - {None}
    return bool(pacing - {"none"}) if pacing else bool(np.any(lateness_us != 0))


def _mrad(v) -> str:
    return "-" if v is None else f"{1e3 * v:.3g}"


def joint_error_table(s: list[dict]) -> list[str]:
    """report.md: per trial, each joint's RMS and max tracking error [mrad]."""
    n = next((len(t["rms_qtilde"]) for t in s if t["rms_qtilde"] is not None), 0)
    if not n:
        return []
    lines = ["per-joint tracking error qtilde_i, RMS / max over the trial [mrad]:", "",
             "| k | e_sum [rad] | " + " | ".join(f"joint {j + 1}" for j in range(n)) + " |",
             "|---|---|" + "---|" * n]
    for t in s:
        rms, mx = t["rms_qtilde"], t["max_qtilde"]
        cells = [f"{_mrad(rms[j])} / {_mrad(mx[j])}" if rms is not None else "-"
                 for j in range(n)]
        lines.append(f"| {t['k']} | {t['e_sum']:.5g} | " + " | ".join(cells) + " |")
    return lines + [""]


def write_report(trials: list[dict], out_dir: Path, robot=None, pool=None,
                 skipped: list | None = None) -> Path:
    """The paper's figures and a Markdown summary, from the logs only. robot: the one attached to
    the first trial's log, if already loaded (robot_of_run). pool: a process pool that draws the
    figures (the same drawing code: the same bytes) while this process computes the flange paths
    of the next. skipped: what was left out (damaged or linked files), listed in the report."""
    from . import report_figures as F

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    ensure_dir(out_dir)  # RUN/report as a link to elsewhere is refused, never written into
    sets: dict[str, list[dict]] = {}
    for t in trials:
        sets.setdefault(t["set"], []).append(t)
    for s in sets.values():
        s.sort(key=lambda t: t["k"])
    drawing = []

    def draw(fn, *args) -> None:  # on the pool where there is one, here otherwise
        drawing.append(pool.submit(fn, *args) if pool is not None else fn(*args))

    units = trials[0]["metadata"].get("trial", {}).get("units", "joint_si")
    for name, s in sets.items():
        thetas = [(t["k"], float(t["learning"][0]["dt"]), np.asarray(t["learning"][0]["theta"]))
                  for t in s if t["learning"] and t["learning"][0].get("theta") is not None]
        draw(F.draw_theta, name, thetas, out_dir / f"theta_{name}.png", units)
    lat = np.concatenate([np.asarray(t["timing"][0]["lateness_ns"]) for t in trials
                          if t["timing"]] or [np.zeros(1)]) / 1e3
    cyc = np.concatenate([np.asarray(t["timing"][0]["read_ns"]) + t["timing"][0]["compute_ns"]
                          + np.asarray(t["timing"][0]["write_ns"]) for t in trials
                          if t["timing"]] or [np.zeros(1)]) / 1e3
    paced = _paced(trials, lat)
    draw(F.draw_loop_timing, cyc, lat, out_dir / "loop_timing.png", paced)
    marks = {name: F.law_marks(s) for name, s in sets.items()}
    draw(F.draw_e_sum, {name: (s[0]["tau_f"], [t["k"] for t in s], [t["e_sum"] for t in s])
                        for name, s in sets.items()}, out_dir / "fig4_e_sum.png", marks)
    skipped = [] if skipped is None else skipped
    lines = ["# ailc-hw report", "", "Computed from the MCAP trial logs only.", "",
             "![e_sum vs iteration](fig4_e_sum.png)", ""]
    if robot is None:
        try:
            robot = robot_from_log(trials)
        except ValueError as exc:
            skipped.append(f"Fig. 2/3 and the joint figures not drawn: {exc} in any trial file")
    tau_limit = tau_clamp = None
    if robot is not None:
        tau_limit = robot.tau_max
        tau_clamp = np.minimum(np.asarray(robot.config.safety.max_torque_nm, float), tau_limit)
    for name, s in sets.items():
        lines += [f"## set {name} (tau_b = {s[0]['tau_b']:g} s, tau_f = {s[0]['tau_f']:g} s)", "",
                  "| k | e_sum [rad] | max RMS qtilde_i [mrad] | max qtilde_i [mrad] | law | "
                  "max theta | misses | samples | recovered |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for t in s:
            worst_rms = None if t["rms_qtilde"] is None else max(t["rms_qtilde"])
            worst_max = None if t["max_qtilde"] is None else max(t["max_qtilde"])
            lines.append(f"| {t['k']} | {t['e_sum']:.5g} | {_mrad(worst_rms)} | "
                         f"{_mrad(worst_max)} | {t['law']} | {t['theta_max']:.5g} | "
                         f"{t['misses']} | {t['samples']} | {t['recovered']} |")
        lines.append("")
        for k, what in marks[name]:
            lines += [f"k = {k}: {what}", ""]
        lines += joint_error_table(s)
        skipped += [f"{t['path']}: no intact cycles (cut, empty or not an MCAP file): not in "
                    "the figures" for t in s if not t["samples"]]
        # Fig. 2/3 and the joint figure: the first and the last intact iteration (read in turn:
        # only a damaged one costs more)
        first = next((t for t in s if t["samples"] and intact(t)), None) if robot else None
        last = next((t for t in reversed(s) if t["samples"] and intact(t)), None) if first \
            else None
        if first is not None:
            flange = lambda qs: robot.flange_positions(qs[::20])  # noqa: E731
            draw(F.draw_paths, name, flange(joint_states(first)["q_d"]),
                 [(t["k"], flange(joint_states(t)["q"])) for t in (first, last)],
                 out_dir / f"fig23_path_{name}.png")
            lines += [f"![paths {name}](fig23_path_{name}.png)"]
            runs = _joint_runs([first, last])
            if runs:
                draw(F.draw_joints, name, runs, tau_limit, tau_clamp,
                     out_dir / f"joints_{name}.png")
                lines += [f"![tracking error and torque {name}](joints_{name}.png)"]
        lines += [f"![theta {name}](theta_{name}.png)", ""]
    lines += ["## loop timing", "", f"cycle time p50 {np.percentile(cyc, 50):.1f} us, p99 "
              f"{np.percentile(cyc, 99):.1f} us; "
              + (f"lateness p99 {np.percentile(lat, 99):.1f} us, max {lat.max():.1f} us"
                 if paced else "unpaced: no deadlines, no lateness"),
              "", "![loop timing](loop_timing.png)", ""]
    if skipped:
        lines += ["## skipped", ""] + [f"- {why}" for why in skipped] + [""]
    for d in drawing:
        if pool is not None:
            d.result()  # a figure that failed to draw fails the report
    md = out_dir / "report.md"
    atomic_write_bytes(md, "\n".join(lines).encode())
    atomic_write_bytes(out_dir / "report.json", json.dumps(
        {name: [{"k": t["k"], "e_sum": t["e_sum"], "rms_qtilde": t["rms_qtilde"],
                 "max_qtilde": t["max_qtilde"]} for t in s] for name, s in sets.items()}).encode())
    return md
