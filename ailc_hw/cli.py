"""ailc-hw: run the paper's experiment (default), any experiment file, or the bounds (7)-(8).

    ailc-hw --backend sim                 # configs/paper.yaml, both sets, tables at the end
    ailc-hw run --backend sim --config FILE [--iterations N] [--tau-f S] [--out DIR]
    ailc-hw bounds [--config FILE]
    ailc-hw config-doc                    # the key-by-key config reference (Markdown)
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .cli_parser import SUBCOMMANDS, backend_options, build_parser
from .errors import ConfigError
from .exit_codes import exit_code_for
from .preflight import confirm_enable  # noqa: F401 (tests)
from .startup_signals import startup_handlers

if TYPE_CHECKING:
    from .run_spec import RunSpec
# run_spec (pydantic, ~0.25 s) is imported where a command needs it: this module is also the
# main module of every spawned process (the log writers, the report's workers), which import it
# again and need none of it


def _set_keys(items: list[str]) -> dict:
    """--set KEY=VALUE (repeatable): VALUE parsed as YAML, validated later like the file."""
    import yaml

    from .schema import parse_yaml

    o = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. --set learning.v0=0.3")
        try:
            o[key.strip()] = parse_yaml(value)
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0]
            raise ConfigError(f"--set {key}: the value {value!r} is not valid YAML ({first})") \
                from None
    return o


def spec_from_args(args) -> RunSpec:
    """`ailc-hw run`'s options as the run API's spec (ailc_hw.run_spec.RunSpec)."""
    from .run_spec import RunSpec

    fields = {"config": args.config, "backend": args.backend,
              "backend_options": backend_options(args, args.backend),
              "overrides": _set_keys(args.set_keys), "reset": args.reset,
              "inject": list(args.inject), "iterations": args.iterations, "tau_f": args.tau_f,
              "duration": args.duration, "out": args.out, "resume": args.resume,
              "pacing": args.pacing, "parallel_sets": args.parallel_sets,
              "allow_changed_definition": args.allow_changed_definition,
              "memory_budget_mb": args.memory_budget_mb, "quiet": args.quiet,
              "log": not args.no_log, "log_optional": args.log_optional,
              "dashboard": args.dashboard, "dashboard_port": args.dashboard_port,
              "web_port": args.web_port, "rrd": args.rrd, "dry_run": args.dry_run,
              "yes": args.yes}
    return RunSpec.of(**fields)


def cmd_check_host(args, out) -> int:
    import json

    from .hostcheck import check_host, print_report

    for name, value, lo, hi in (("--seconds", args.seconds, 0.1, 600), ("--rate", args.rate, 1, 10000),
                                ("--cycle-us", args.cycle_us, 0, 1e6)):
        if not lo <= value <= hi:
            raise ConfigError(f"{name} = {value:g}: allowed {lo:g} to {hi:g}")
    record = check_host(args.seconds, args.rate, args.cycle_us, not args.no_writer)
    if args.json:
        print(json.dumps(record, indent=1))
    else:
        print_report(record, out)
    return 0


def cmd_bounds(args, out) -> int:
    from . import run
    from .progress import print_bounds
    from .run_spec import RunSpec

    p = run.prepare(RunSpec.of(config=args.config))
    print_bounds(out, p.exp, p.bounds, p.theta_star, p.gains)
    return 0


def cmd_replay(args, out) -> int:
    from .replay import load_run, print_replay, relog_to_rerun

    if args.command == "report":
        return _report(args, out)
    if args.dashboard:  # the re-log's server binds it in this process: free, or refused now
        from .ports import PortReservation

        PortReservation([("--dashboard-port", args.dashboard_port)]).close()
    skipped: list[str] = []
    trials = load_run(args.path, skipped=skipped)
    _print_skipped(out, skipped)
    if not trials:
        out.print(no_logs_message(args.path), soft_wrap=True)
        return 1
    print_replay(out, trials)
    if args.rrd or args.dashboard:
        uri = relog_to_rerun(trials, str(args.rrd) if args.rrd else None, args.dashboard,
                             args.dashboard_port)
        out.print(f"re-logged to {args.rrd or uri}")
    return 0


def _report(args, out) -> int:
    """The report of a run: the logs are read on two spawned processes (the cycles of the trials
    drawn, then the end-of-trial messages of every trial), which then import matplotlib and draw
    the figures, while this process loads the run's robot on a thread (for the flange paths) and
    gathers the tables. This process never imports matplotlib."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

    from .replay import (
        load_run,
        prefetch_joint_states,
        print_replay,
        robot_of_run,
        start_drawn_reads,
        write_report,
    )

    threads = ThreadPoolExecutor(1)
    robot = threads.submit(robot_of_run, args.path)
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as pool:
        started = start_drawn_reads(args.path, pool)
        for _ in range(2):  # queued behind the drawn trials' reads: the workers draw the figures
            pool.submit(_import_matplotlib)
        skipped: list[str] = []
        trials = load_run(args.path, per_trial_only=True, pool=pool, skipped=skipped)
        if not trials:
            _print_skipped(out, skipped)
            out.print(no_logs_message(args.path), soft_wrap=True)
            return 1
        prefetch_joint_states(trials, pool, started)
        print_replay(out, trials)
        try:
            loaded = robot.result()
        except Exception:  # noqa: BLE001 - e.g. a cut first file: write_report reads its own
            loaded = None
        md = write_report(trials, args.out or args.path / "report", robot=loaded, pool=pool,
                          skipped=skipped)
    threads.shutdown()
    _print_skipped(out, skipped)
    out.print(f"report: {md}")
    return 0


def _print_skipped(out, skipped: list[str]) -> None:
    for why in skipped:  # one line each: what was left out of the replay or report, and why
        out.print(f"skipped: {why}", soft_wrap=True)


def no_logs_message(path: Path) -> str:
    """Why there is nothing to read: a run made with --no-log says so in its summary."""
    import json

    summary = Path(path) / "summary.json"
    try:
        no_log = json.loads(summary.read_text()).get("no_log")
    except (OSError, ValueError, AttributeError):
        return f"no trial logs under {path}"
    if no_log:
        return (f"no trial logs under {path}: the run was made with --no-log (no MCAP file per "
                f"trial); its results are in {summary}")
    return (f"no trial logs under {path}; its {summary} is there (a run made with --no-log "
            "writes no trial logs)")


def next_steps(out_dir: Path, logged: bool) -> str:
    """What to do with a finished run: where its files are and the commands that read them."""
    if not logged:
        return (f"next: the results are in {out_dir / 'summary.json'} (no trial logs: --no-log, "
                "so no report or export)")
    return (f"next: trial logs in {out_dir}/<set>/trial_NN.mcap (Foxglove, mcap); figures and "
            f"tables: ailc-hw report {out_dir}; time series as CSV: ailc-hw export {out_dir}")


def _import_matplotlib() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot


def cmd_calibrate(args, out) -> int:
    from .backends import build, emulator_for
    from .config.experiment import load_experiment
    from .presets import resolve

    exp, robot = load_experiment(resolve(args.config))
    options = backend_options(args, args.backend)
    if emulator_for(args.backend, options) and not options.get("calibration"):
        from .backends import REGISTRY

        flag = next(o.flag for o in REGISTRY[args.backend].options if o.dest == "calibration")
        raise ConfigError(f"an emulated device lives only in this process: give {flag} FILE "
                          f"(where `calibrate --backend {args.backend}` writes the calibration)")
    backend = build(args.backend, exp, robot, Path("."), None, options)
    try:
        if not backend.calibratable:
            raise ConfigError(f"backend {args.backend} has no encoder calibration")
        backend.open()
        cal = backend.calibrate()
    finally:
        backend.close()
        backend.release()
    out.print(f"calibration written to {backend.calibration_path}: {cal.describe()}")
    return 0


def cmd_run(args, out) -> int:
    """The run API (ailc_hw.run) with the command line's options, its tables printed at the end."""
    from .run import print_result, run_experiment

    spec = spec_from_args(args)
    result = run_experiment(spec, out)
    print_result(out, result)
    if result.summary_written:
        out.print(next_steps(result.run_dir, spec.log), soft_wrap=True)
    return result.exit_code


def console():
    """rich's console; piped (not a terminal) it never wraps or cuts (rich's default is 80
    columns: a number ended up on another line than its label, a set name was cut)."""
    from rich.console import Console

    out = Console(highlight=False)
    if not out.is_terminal:
        out = Console(highlight=False, width=1000, soft_wrap=True)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0] not in SUBCOMMANDS and argv[0] not in ("-h", "--help")):
        argv.insert(0, "run")
    args = build_parser().parse_args(argv)
    out = console()
    if args.command in ("run", "calibrate"):
        # the run's libraries are imported before the handlers below: an interrupt raised inside
        # an extension module's import is turned into another error by it (numpy's became an
        # AttributeError, seen), while a signal here still ends the process the default way,
        # before anything was opened
        from . import backends, run, session  # noqa: F401
    # until a session installs its own handlers (and after it restores them), SIGTERM and SIGHUP
    # unwind like Ctrl-C: every finally runs, the log writer is stopped, nothing is left behind
    with startup_handlers():
        return _command(args, out)


def _command(args, out) -> int:
    try:
        if args.command == "config-doc":
            from .docs import config_reference

            print(config_reference())
            return 0
        if args.command == "bounds":
            return cmd_bounds(args, out)
        if args.command == "check-host":
            return cmd_check_host(args, out)
        if args.command == "calibrate":
            return cmd_calibrate(args, out)
        if args.command == "sweep":
            from .sweep import cmd_sweep

            return cmd_sweep(args, out)
        if args.command == "report" and (args.path / "sweep.json").is_file():
            from .sweep.report import cmd_report

            return cmd_report(args, out)
        if args.command == "export":
            from .export import cmd_export

            return cmd_export(args, out)
        if args.command in ("replay", "report"):
            return cmd_replay(args, out)
        return cmd_run(args, out)
    except Exception as exc:
        ended = exit_code_for(exc)
        if ended is None:
            raise
        print(ended[1], file=sys.stderr)
        return ended[0]
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM or SIGHUP outside a session
        code, text = exit_code_for(exc)
        print(text, file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
