"""The report's figures (`ailc-hw report`), drawn from what the logs hold: the paper's Fig. 2-4,
theta_k(t), the tracking error and torque per joint, and the loop timing.

Each figure has a build_* function that returns the matplotlib Figure (the tests read its titles,
labels, colour bars and ticks) and a draw_* function that saves it as PNG and closes it (what the
report's process pool runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: theta's unit per controller-units reading (ailc_hw.units): a controller output, N m at the
#: joint or amplifier volts
THETA_UNIT = {"joint_si": "N m", "motor_volts": "V"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int = 120) -> None:
    """The figure as PNG, written as every file of a run is (a temporary file renamed)."""
    import io

    from .persist import atomic_write_bytes

    buf = io.BytesIO()
    # zlib level 1: a quarter less of each figure's time than the default 6, for larger files
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    atomic_write_bytes(Path(path), buf.getvalue())
    _pyplot().close(fig)


# fixed margins, not tight_layout: it measures every artist's extent at each figure, a tenth to a
# third of the report's drawing time (the labels are short and known)
_MARGINS = {"left": 0.13, "right": 0.96, "top": 0.92, "bottom": 0.12}

# --- Fig. 4 -----------------------------------------------------------------------------------


def build_e_sum(series: dict, marks: dict | None = None):
    """Fig. 4: e_sum vs iteration; series: set name -> (tau_f, [k], [e_sum]); marks: set name ->
    [(k, label)], the iterations where the law switched (the paper's (9) freezing theta)."""
    from matplotlib.ticker import MaxNLocator

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name, (tau_f, ks, values) in series.items():
        (line,) = ax.plot(ks, values, "o-", label=f"{name} (tau_f = {tau_f:g} s)")
        for k, text in (marks or {}).get(name, []):
            ax.axvline(k - 0.5, color=line.get_color(), ls=":", lw=1.2,
                       label=f"{name}: {text} at k = {k}")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # iterations are whole numbers
    ax.set_xlabel("iteration k")
    ax.set_ylabel("e_sum = sup_t sum_i |qtilde_i| [rad]")
    ax.set_title("Fig. 4: e_sum vs iteration")
    ax.grid(True)
    ax.legend(fontsize=7)
    fig.subplots_adjust(**_MARGINS)
    return fig


def draw_e_sum(series: dict, path: Path, marks: dict | None = None) -> None:
    save_figure(build_e_sum(series, marks), path)


def law_marks(trials: list[dict]) -> list[tuple[int, str]]:
    """Where a set's law changed, from the laws its trials logged: (k, what) for each k whose
    law differs from the trial before; the paper's L1 -> L2 is rule (9) freezing theta."""
    marks = []
    for prev, t in zip(trials, trials[1:]):
        if t["law"] != prev["law"] and not {t["law"], prev["law"]} & {"?", "-"}:
            what = "(9) froze theta" if t["law"] == "L2" else f"law {prev['law']} -> {t['law']}"
            marks.append((t["k"], what))
    return marks


# --- Fig. 2/3 ---------------------------------------------------------------------------------


def build_paths(name: str, desired: np.ndarray, actual: list):
    """Fig. 2/3: the desired flange path and the actual ones [(k, xyz), first, last]."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(desired[:, 0], desired[:, 1], "k--", label="desired")
    for (k, x), style in zip(actual, ("r-", "b-")):
        ax.plot(x[:, 0], x[:, 1], style, label=f"actual, k = {k}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(f"Fig. 2/3 ({name}): flange path in the horizontal plane", fontsize=10)
    ax.legend()
    fig.subplots_adjust(left=0.17, right=0.96, top=0.93, bottom=0.1)
    return fig


def draw_paths(name: str, desired: np.ndarray, actual: list, path: Path) -> None:
    save_figure(build_paths(name, desired, actual), path)


# --- theta_k(t) ---------------------------------------------------------------------------------


def build_theta(name: str, thetas: list, units: str = "joint_si"):
    """theta_k(t) per iteration, coloured by k (a colour bar names it); thetas: [(k, dt, theta)]
    of the trials that logged one."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4))
    ks = [k for k, _, _ in thetas] or [0]
    norm = Normalize(vmin=min(ks), vmax=max(max(ks), min(ks) + 1))
    cmap = plt.get_cmap("viridis")
    for k, dt, th in thetas:
        # at most ~4000 points a curve (every 5th sample of a 20 s trial: theta_k is smooth at
        # that scale, and 20 curves of 20 001 points took most of the report's drawing time)
        step = max(1, th.size // 4000)
        ax.plot(np.arange(0, th.size, step) * dt, th[::step], lw=0.8, color=cmap(norm(k)))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax)
    bar.set_label("iteration k")
    from matplotlib.ticker import MaxNLocator

    bar.locator = MaxNLocator(integer=True)
    bar.update_ticks()
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"theta_k(t) [{THETA_UNIT.get(units, units)}]")
    ax.set_title(f"theta_k(t), set {name}")
    ax.grid(True)
    fig.subplots_adjust(**_MARGINS)
    return fig


def draw_theta(name: str, thetas: list, path: Path, units: str = "joint_si") -> None:
    save_figure(build_theta(name, thetas, units), path)


# --- tracking error and torque per joint ----------------------------------------------------------


def envelope(t: np.ndarray, y: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """y(t) cut to each bucket's min and max, in their time order: at one or two buckets per pixel
    column the drawn line is the same (a column's stroke spans its min to its max), every peak
    is kept, and Agg strokes 2 x buckets points instead of every sample (20 001 a trial)."""
    per = t.shape[0] // buckets
    if per < 3:
        return t, y
    m = per * buckets
    yb = y[:m].reshape(buckets, per)
    rows = np.arange(buckets)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    idx = np.stack([rows * per + first, rows * per + second], axis=1).ravel()
    idx = np.concatenate([idx, np.arange(m, t.shape[0])])  # the samples past the last bucket
    return t[idx], y[idx]


def build_joints(name: str, runs: list, tau_limit: np.ndarray, tau_clamp: np.ndarray):
    """Per joint (rows): the tracking error qtilde_i(t) [rad] (left) and the torque written
    tau_i(t) [N m] against the robot file's limits (right), for the trials of ``runs``:
    [(k, t, qtilde, tau)] (the first and the last of the set)."""
    plt = _pyplot()
    n = runs[0][2].shape[1] if runs else 6
    fig, axes = plt.subplots(n, 2, figsize=(10, 1.6 * n + 1.0), sharex=True, squeeze=False)
    styles = ("tab:red", "tab:blue")
    buckets = 1000  # the figure is 1000 px wide at dpi 100: two buckets per column of an axes
    for (k, t, qt, tau), colour in zip(runs, styles):
        for j in range(n):
            axes[j, 0].plot(*envelope(t, qt[:, j], buckets), lw=0.7, color=colour, label=f"k = {k}")
            axes[j, 1].plot(*envelope(t, tau[:, j], buckets), lw=0.7, color=colour,
                            label=f"k = {k}")
    for j in range(n):
        axes[j, 0].set_ylabel(f"qtilde_{j + 1} [rad]", fontsize=8)
        axes[j, 1].set_ylabel(f"tau_{j + 1} [N m]", fontsize=8)
        for lim, style, what in ((tau_limit[j], "--", "limits.torque_nm"),
                                 (tau_clamp[j], ":", "safety.max_torque_nm")):
            for sign in (1, -1):
                axes[j, 1].axhline(sign * lim, color="k", ls=style, lw=0.8,
                                   label=what if sign > 0 else None)
        sat = [np.mean(np.abs(tau[:, j]) >= tau_clamp[j] * (1 - 1e-6)) for _, _, _, tau in runs]
        axes[j, 1].set_title(f"joint {j + 1}: at the clamp "
                             + ", ".join(f"{s:.1%}" for s in sat) + " of the cycles", fontsize=8)
        for ax in axes[j]:
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(f"tracking error qtilde_i(t) = q_d - q, set {name}", fontsize=9)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[n - 1, 1].legend(fontsize=6, loc="lower right", ncol=2)
    axes[n - 1, 0].set_xlabel("t [s]")
    axes[n - 1, 1].set_xlabel("t [s]")
    fig.suptitle(f"set {name}: tracking error and torque (limits dashed, clamp dotted)",
                 fontsize=10)
    # fixed margins: tight_layout over 12 axes was a third of this figure's time
    fig.subplots_adjust(left=0.08, right=0.985, top=0.93, bottom=0.05, hspace=0.55, wspace=0.22)
    return fig


def draw_joints(name: str, runs: list, tau_limit, tau_clamp, path: Path) -> None:
    save_figure(build_joints(name, runs, np.asarray(tau_limit), np.asarray(tau_clamp)), path, dpi=100)


# --- loop timing ---------------------------------------------------------------------------------


def build_loop_timing(cycle_us: np.ndarray, lateness_us: np.ndarray, paced: bool):
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    axes[0].hist(cycle_us, bins=100, log=True)
    axes[0].set_title("cycle time (read + compute + write)")
    axes[0].set_xlabel("cycle time [us]")
    axes[0].set_ylabel("cycles (log scale)")
    axes[1].set_title("lateness: cycle start after its deadline")
    if paced:
        axes[1].hist(lateness_us, bins=100, log=True)
        axes[1].set_xlabel("lateness [us]")
        axes[1].set_ylabel("cycles (log scale)")
    else:  # no deadline, so no lateness: a single bar at 0 said nothing
        axes[1].text(0.5, 0.5, "unpaced: no lateness\n(the loop ran as fast as it could, with "
                     "no deadlines)", ha="center", va="center", transform=axes[1].transAxes)
        axes[1].set_xticks([])
        axes[1].set_yticks([])
    fig.subplots_adjust(left=0.08, right=0.98, top=0.91, bottom=0.14, wspace=0.25)
    return fig


def draw_loop_timing(cycle_us: np.ndarray, lateness_us: np.ndarray, path: Path,
                     paced: bool = True) -> None:
    save_figure(build_loop_timing(cycle_us, lateness_us, paced), path)
