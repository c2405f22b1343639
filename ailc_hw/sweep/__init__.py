"""`ailc-hw sweep`: a grid of experiments over laws, windows, plant keys and seeds (ailc_hw.sweep.grid),
run on local processes or Ray (ailc_hw.sweep.runner), reported by `ailc-hw report SWEEP_DIR`
(ailc_hw.sweep.report)."""

from __future__ import annotations

import time
from pathlib import Path

from ..config.base import ConfigError


def _check_points(spec, pts) -> None:
    """Every point's experiment validated before anything runs: a bad value names its key."""
    from ..config.experiment import load_experiment
    from ..presets import resolve
    from .grid import point_overrides

    config = resolve(spec.config)
    for p in pts:
        try:
            load_experiment(config, point_overrides(spec, p))
        except ConfigError as exc:
            raise ConfigError(f"sweep point {p.label()}:\n{exc}") from None


def cmd_sweep(args, out) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .grid import points, spec_from
    from .runner import (default_jobs, load_sweep, point_done, run_local, run_ray,
                         write_sweep_file, _result)

    if args.resume is not None:
        if args.spec or args.grid or args.laws or args.seeds or args.set_keys or args.base_config:
            raise ConfigError("--resume continues the sweep as it was defined; drop the grid options")
        sweep_dir = Path(args.resume)
        spec, pts = load_sweep(sweep_dir)
    else:
        spec = spec_from(args)
        pts = points(spec)
        sweep_dir = Path(args.out) if args.out else Path("runs") / time.strftime("sweep-%Y%m%d-%H%M%S")
    _check_points(spec, pts)
    write_sweep_file(sweep_dir, spec, pts)
    jobs = args.jobs or default_jobs()
    todo = [p for p in pts if not point_done(sweep_dir / p.id)]
    where = f"Ray ({args.ray})" if args.ray else f"{min(jobs, max(1, len(todo)))} local process(es)"
    out.print(f"sweep {sweep_dir}: {len(pts)} points ({', '.join(spec.laws)}; "
              f"{' x '.join(f'{k}[{len(v)}]' for k, v in spec.grid.items()) or 'no grid'}; "
              f"{spec.seeds} seed(s)), {len(pts) - len(todo)} done, {len(todo)} to run on {where}")
    best = {"e": None, "label": "-"}
    failed, trips = [], []

    def consider(r: dict) -> str:
        """Keep the lowest last e_sum; returns the progress bar's description."""
        e = r["e_sum_last"]
        if e is not None and (best["e"] is None or e < best["e"]):
            best.update(e=e, label=r["label"])
        return "best: -" if best["e"] is None else f"best: {best['label']}  e_sum {best['e']:.5f}"

    def take(result: dict) -> None:
        if result["tripped"]:
            trips.append(result)
        elif result["ended"] != "completed":
            failed.append(result)
        bar.update(task, advance=1, description=consider(result))

    to_run = {p.id for p in todo}
    desc = "best: -"
    for p in pts:  # the running best includes what earlier runs finished
        if p.id not in to_run:
            desc = consider(_result(p, sweep_dir / p.id, 0, ran=False))
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())
    with Progress(*columns, console=out, disable=args.quiet) as bar:
        task = bar.add_task(desc, total=len(pts), completed=len(pts) - len(todo))
        try:
            if args.ray:
                run_ray(sweep_dir, spec, todo, args.ray, jobs, take, log=not args.no_log)
            else:
                run_local(sweep_dir, spec, todo, jobs, take, log=not args.no_log)
        except KeyboardInterrupt:
            out.print(f"sweep stopped; continue it with: ailc-hw sweep --resume {sweep_dir}")
            return 130
    if trips:
        out.print(f"{len(trips)} point(s) tripped (a result; see the report): "
                  + ", ".join(r["label"] for r in trips[:8]) + (" ..." if len(trips) > 8 else ""))
    for r in failed:
        out.print(f"[red]point {r['label']} ({r['id']}) ended: {r['ended']}[/] "
                  f"(log: {sweep_dir / 'logs' / (r['id'] + '.txt')})")
    out.print(f"sweep done: {sweep_dir}; report: ailc-hw report {sweep_dir}")
    return 0 if not failed else 4
