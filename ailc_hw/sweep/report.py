"""The sweep's report, from the sweep directory alone (sweep.json and each point's summary.json):
a table with a row per grid point, e_sum against k per law at a chosen point, and the heat map of
the anticipation gain e_sum(tau_f) / e_sum(tau_f = 0) of the paper's law over two grid axes."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from ..persist import atomic_write_bytes
from ..report_figures import save_figure
from ..safe_files import ensure_dir
from ..schema import ConfigError, parse_yaml
from .grid import WINDOW_KEYS, Point, SweepSpec
from .runner import load_sweep


def point_curve(sweep_dir: Path, p: Point) -> dict:
    """e_sum per k (None where a trial tripped or never ran), where learning froze, trips, end."""
    from ..records import DamagedFile, read_point_summary

    try:
        s = read_point_summary(Path(sweep_dir) / p.id)
    except DamagedFile as exc:  # drawn without it, and named (cmd_report)
        return {"e_sum": [], "frozen_at": None, "trips": 0, "ended": "damaged", "damaged": str(exc)}
    if s is None:
        return {"e_sum": [], "frozen_at": None, "trips": 0, "ended": "not run"}
    st = (s.get("sets") or [{}])[0]
    by_k = {r["k"]: r.get("e_sum") for r in st.get("iterations", [])}
    n = max(by_k) + 1 if by_k else 0
    return {"e_sum": [by_k.get(k) for k in range(n)], "frozen_at": st.get("frozen_at"),
            "trips": len(st.get("trips", [])), "ended": s.get("ended", "?")}


def _mean(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _at_k(curve: list, k: int) -> float | None:
    if not curve:
        return None
    k = len(curve) - 1 if k < 0 else k
    return curve[k] if k < len(curve) else None


def reach(curve: list, fraction: float) -> int | None:
    """The first k with e_sum(k) <= fraction * e_sum(0)."""
    if not curve or curve[0] is None:
        return None
    for k, e in enumerate(curve):
        if e is not None and e <= fraction * curve[0]:
            return k
    return None


def grouped(sweep_dir: Path, pts: list[Point]) -> dict[tuple, dict]:
    """Points grouped over their seeds: (law, params as a tuple) -> curves and aggregates."""
    groups: dict[tuple, dict] = {}
    for p in pts:
        key = (p.law, tuple(p.params.items()))
        g = groups.setdefault(key, {"law": p.law, "params": dict(p.params), "curves": [],
                                    "frozen": [], "trips": 0, "ended": []})
        c = point_curve(sweep_dir, p)
        g["curves"].append(c["e_sum"])
        g["frozen"].append(c["frozen_at"])
        g["trips"] += c["trips"]
        g["ended"].append(c["ended"])
        g.setdefault("damaged", []).extend([c["damaged"]] if "damaged" in c else [])
    for g in groups.values():
        n = max((len(c) for c in g["curves"]), default=0)
        g["mean"] = [_mean(_at_k(c, k) for c in g["curves"]) for k in range(n)]
    return groups


def table_rows(groups: dict, fraction: float) -> list[dict]:
    rows = []
    for g in groups.values():
        m = g["mean"]
        frozen = sorted({f for f in g["frozen"] if f is not None})
        done = [k for k, e in enumerate(m) if e is not None]  # a tripped trial has no e_sum
        rows.append({"law": g["law"], "params": g["params"], "seeds": len(g["curves"]),
                     "e1": _at_k(m, 1), "e5": _at_k(m, 5),
                     "elast": m[done[-1]] if done else None, "k_last": done[-1] if done else "-",
                     "reach": reach(m, fraction),
                     "frozen": ",".join(map(str, frozen)) or "-", "trips": g["trips"],
                     "completed": all(e == "completed" for e in g["ended"])})
    return rows


def _fmt(x) -> str:
    return "-" if x is None else (f"{x:.5f}" if isinstance(x, float) else str(x))


def markdown_table(rows: list[dict], keys: list[str], fraction: float) -> str:
    head = ["law", *keys, "seeds", "e_sum k=1", "e_sum k=5", "e_sum last (k)",
            f"k to {fraction:g} e_sum(0)", "froze at k", "trips"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["law"], *[str(r["params"].get(k, "n/a" if k in WINDOW_KEYS else "-"))
                             for k in keys], str(r["seeds"]), _fmt(r["e1"]), _fmt(r["e5"]),
                 f"{_fmt(r['elast'])} ({r['k_last']})", _fmt(r["reach"]), r["frozen"],
                 str(r["trips"]) + ("" if r["completed"] else " (not completed)")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def chosen_point(spec: SweepSpec, given: list[str]) -> dict:
    """The grid point of the e_sum figure: --at, else the sweep file's report.at, else each
    axis's first value."""
    at = {k: v[0] for k, v in spec.grid.items() if k not in WINDOW_KEYS}
    at.update({k: v for k, v in spec.report.at.items() if k not in WINDOW_KEYS})
    for item in given:
        key, sep, value = item.partition("=")
        if not sep or key not in spec.grid:
            raise ConfigError(f"--at {item!r}: expected KEY=VALUE with KEY one of the grid axes "
                              f"({', '.join(spec.grid)})")
        at[key] = parse_yaml(value)
    return at


def _matches(params: dict, at: dict, free: tuple = ()) -> bool:
    return all(params.get(k) == v for k, v in at.items() if k not in free and k in params)


def plot_curves(groups: dict, at: dict, path: Path, plt) -> None:
    fig = build_curves(groups, at, plt)
    save_figure(fig, path, 110)
    plt.close(fig)


def build_curves(groups: dict, at: dict, plt):
    """e_sum against k, one curve per law and window, at the grid point ``at``."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for g in groups.values():
        if not _matches(g["params"], at):
            continue
        k = [i for i, e in enumerate(g["mean"]) if e is not None]
        label = g["law"] + ("".join(f", {w} = {g['params'][w]} s" for w in WINDOW_KEYS
                                    if w in g["params"]))
        style = "-" if g["law"] == "paper" else "--"
        ax.semilogy(k, [g["mean"][i] for i in k], style, marker=".", label=label)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # iterations are whole numbers
    ax.set_xlabel("iteration k")
    ax.set_ylabel("e_sum [rad]")
    ax.set_title("e_sum against k at " + (", ".join(f"{k} = {v}" for k, v in at.items()) or
                                           "the only point"), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def gain_maps(groups: dict, spec: SweepSpec, axes: list[str], at: dict, k: int) -> list[dict]:
    """One map per tau_f > 0: e_sum(tau_f) / e_sum(tau_f = 0) of the paper's law at iteration k,
    over the two axes, the other axes held at `at` (mean over seeds)."""
    if "tau_f" not in spec.grid or 0 not in [float(v) for v in spec.grid["tau_f"]]:
        return []
    x_key, y_key = axes
    xs, ys = spec.grid[x_key], spec.grid[y_key]
    paper = [g for g in groups.values() if g["law"] == "paper"]

    def value(params: dict) -> float | None:
        for g in paper:
            if all(g["params"].get(key) == v for key, v in params.items()) and \
                    _matches(g["params"], at, free=(x_key, y_key, "tau_f")):
                return _at_k(g["mean"], k)
        return None

    def ratios(fixed: dict) -> np.ndarray:
        grid = np.full((len(ys), len(xs)), np.nan)
        for (i, y), (j, x) in itertools.product(enumerate(ys), enumerate(xs)):
            pt = {x_key: x, y_key: y, **fixed}
            num, den = value(pt), value({**pt, "tau_f": 0})
            if num is not None and den:
                grid[i, j] = num / den
        return grid

    if "tau_f" in axes:  # tau_f is an axis itself: one map, tau_f = 0 its own reference row
        return [{"tau_f": "axis", "ratio": ratios({})}]
    return [{"tau_f": tf, "ratio": ratios({"tau_f": tf})} for tf in spec.grid["tau_f"]
            if float(tf) > 0]


def plot_gain_maps(maps: list[dict], spec: SweepSpec, axes: list[str], k: int, path: Path,
                   plt) -> None:
    x_key, y_key = axes
    # constrained layout: the suptitle and the colour bar get their room (it was cut on both sides)
    fig, subs = plt.subplots(1, len(maps), figsize=(max(3.6 * len(maps) + 1.2, 5.5), 4.0),
                             squeeze=False, layout="constrained")
    finite = np.concatenate([m["ratio"][np.isfinite(m["ratio"])] for m in maps] + [np.ones(1)])
    from matplotlib.colors import TwoSlopeNorm

    span = max(float(np.abs(finite - 1.0).max()), 0.01)
    norm = TwoSlopeNorm(vcenter=1.0, vmin=1.0 - span, vmax=1.0 + span)  # 1 = no gain, white
    image = None
    for ax, m in zip(subs[0], maps):
        image = ax.imshow(m["ratio"], origin="lower", cmap="RdBu_r", norm=norm, aspect="auto")
        for (i, j), r in np.ndenumerate(m["ratio"]):
            colour = "black" if not np.isfinite(r) else text_colour(image.cmap(norm(r)))
            ax.text(j, i, "-" if not np.isfinite(r) else f"{r:.2f}", ha="center", va="center",
                    fontsize=8, color=colour)
        ax.set_xticks(range(len(spec.grid[x_key])), [str(v) for v in spec.grid[x_key]], fontsize=7)
        ax.set_yticks(range(len(spec.grid[y_key])), [str(v) for v in spec.grid[y_key]], fontsize=7)
        ax.set_xlabel(x_key, fontsize=8)
        ax.set_ylabel(y_key, fontsize=8)
        ax.set_title(f"tau_f = {m['tau_f']}", fontsize=9)
    fig.suptitle(f"anticipation gain e_sum(tau_f) / e_sum(tau_f = 0)\npaper's law, "
                 f"k = {'last' if k < 0 else k} (< 1: anticipation helps)", fontsize=9)
    fig.colorbar(image, ax=list(subs[0]), shrink=0.85)
    save_figure(fig, path, 110)
    plt.close(fig)


def text_colour(rgba) -> str:
    """Black on a light cell, white on a dark one: the cell's relative luminance (sRGB, WCAG 2
    https://www.w3.org/TR/WCAG20/#relativeluminancedef) against the middle grey's."""
    lin = [c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4 for c in rgba[:3]]
    luminance = 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]
    return "white" if luminance < 0.179 else "black"


def heatmap_axes(spec: SweepSpec, given: str | None) -> list[str] | None:
    axes = [a.strip() for a in given.split(",")] if given else list(spec.report.heatmap)
    if not axes:
        axes = [k for k in spec.grid if k not in WINDOW_KEYS][:2]
        if len(axes) == 1 and "tau_f" in spec.grid:
            axes = [axes[0], "tau_f"]
    if len(axes) != 2:
        return None
    for a in axes:
        if a not in spec.grid:
            raise ConfigError(f"--heatmap {a!r}: not a grid axis ({', '.join(spec.grid)})")
    return axes


def cmd_report(args, out) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweep_dir = Path(args.path)
    spec, pts = load_sweep(sweep_dir)
    report_dir = Path(args.out or sweep_dir / "report")
    report_dir.parent.mkdir(parents=True, exist_ok=True)
    ensure_dir(report_dir)  # a link at SWEEP/report is refused, never written into
    fraction = spec.report.fraction
    k = spec.report.k if args.k is None else args.k
    groups = grouped(sweep_dir, pts)
    for why in (d for g in groups.values() for d in g["damaged"]):
        out.print(f"skipped (the point is reported as not run): {why}", soft_wrap=True)
    rows = table_rows(groups, fraction)
    keys = list(spec.grid)
    at = chosen_point(spec, args.at)
    md = ["# Sweep report", "", f"{len(pts)} points: laws {', '.join(spec.laws)}; grid "
          + (", ".join(f"`{k}` = {v}" for k, v in spec.grid.items()) or "none")
          + f"; {spec.seeds} seed(s) (e_sum is the mean over seeds); base `{spec.config}`"
          + (", fixed " + ", ".join(f"`{k}` = {v}" for k, v in spec.set.items()) if spec.set
             else "") + ".", "", markdown_table(rows, keys, fraction)]
    plot_curves(groups, at, report_dir / "esum_vs_k.png", plt)
    md += ["## e_sum against k", "", "![e_sum against k](esum_vs_k.png)", ""]
    axes = heatmap_axes(spec, args.heatmap)
    maps = gain_maps(groups, spec, axes, at, k) if axes else []
    if maps:
        plot_gain_maps(maps, spec, axes, k, report_dir / "anticipation_gain.png", plt)
        md += ["## Anticipation gain", "", "![anticipation gain](anticipation_gain.png)", ""]
    path = report_dir / "sweep.md"
    atomic_write_bytes(path, "\n".join(md).encode())
    out.print(markdown_table(rows, keys, fraction), markup=False)  # "[rad]" is text, not a tag
    out.print(f"report: {path}")
    return 0
