"""``lcsim map``: a grid over one or two scenario keys on a Dask distributed cluster; per point
hunting or not, amplitude, period, max |mu|, steady-state error and settling time; a CSV table,
a JSON document and a heatmap PNG with the hunting boundary (see :mod:`lc_monitor.sweep`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from lc_monitor.app.commands._common import (
    add_joint_argument,
    add_scenario_arguments,
    fmt,
    positive_float,
)

NAME = "map"
HELP = "map hunting over a grid of one or two keys (Dask distributed; resumable)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``lcsim map``."""
    add_scenario_arguments(parser, duration=False)
    add_joint_argument(parser)
    parser.add_argument(
        "--vary", action="append", default=[], required=True, metavar="KEY=LO:HI:N",
        help="a varied key and its values: LO:HI:N (N values, ends included) or V1,V2,...; any "
        "--set key (pid.i, friction.v_s, pid.elbow.d) or a ratio NUM/DEN "
        "(friction.F_s/F_c=1:2:5 sets F_s = value * F_c); once or twice",
    )
    parser.add_argument("--method", choices=("orbit", "stickslip", "simulate"), default="orbit",
                        help="how a point's cycle is found (default orbit: exact periodic "
                        "orbit, as lcsim orbit)")
    parser.add_argument("--out", default="map", metavar="DIR",
                        help="folder for map.csv, map.json, map.png and the per-point cache; "
                        "a rerun with the same folder continues (default ./map)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="a running Dask scheduler (tcp://HOST:PORT) whose workers have "
                        "lcsim installed (default: a local cluster)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local cluster: worker processes (default one per core)")
    parser.add_argument("--horizon", type=positive_float, default=None, metavar="S",
                        help="longest settle run when no cycle is found, s (default 10x the "
                        "scenario's duration); a loop not settled by then is undecided")
    parser.add_argument("--settle-tolerance", type=positive_float, default=0.02, metavar="F",
                        help="settling band |r - x| <= F |r - x0| (default 0.02)")
    parser.add_argument("--no-plot", action="store_true", help="skip the heatmap PNG")
    parser.add_argument("--overlay", default=None, metavar="FILE.json",
                        help="also draw these boundary points on the heatmap (e.g. folds from "
                        "continuation): a JSON list of [value] or [value, value] in --vary "
                        "order, or an object with such a list under \"boundary\"")
    parser.add_argument("--json", action="store_true",
                        help="print map.json (every point) on stdout")


def run(args: argparse.Namespace) -> int:
    """Run ``lcsim map``."""
    from lc_monitor.sweep.grid import Grid, parse_axis
    from lc_monitor.sweep.point import MapSettings
    from lc_monitor.sweep.runner import MapPlan

    if len(args.vary) > 2:
        raise ValueError(f"--vary is given {len(args.vary)} times: a map varies one or two keys")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers is for the local cluster; the scheduler's cluster has its "
                         "own workers")
    grid = Grid(tuple(parse_axis(v) for v in args.vary))
    args.overlay_points = _read_overlay(args.overlay, len(grid.axes))
    settings = MapSettings(method=args.method, horizon=args.horizon,
                           settle_tolerance=args.settle_tolerance)
    plan = MapPlan(args.scenario, grid, settings, tuple(args.overrides), args.joint)
    _check_corners(plan)
    return _run(args, plan, next(plan.points()).scenario)


def _read_overlay(path: str | None, n_axes: int) -> list[list[float]] | None:
    """``--overlay``: boundary points from a JSON file (one line naming what is wrong)."""
    if path is None:
        return None
    import json
    import math

    try:
        data = json.loads(open(path).read())
    except (OSError, ValueError) as err:
        raise ValueError(f"--overlay {path}: cannot read a JSON file ({err})") from None
    if isinstance(data, dict):
        data = data.get("boundary")
    ok = isinstance(data, list) and all(
        isinstance(p, list) and len(p) == n_axes
        and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in p) for p in data)
    if not ok:
        raise ValueError(f"--overlay {path}: expected a list of {n_axes}-number points "
                         "(or an object with one under \"boundary\")")
    return [[float(v) for v in p] for p in data]


def _check_corners(plan: Any) -> None:
    """Build the points at the grid's corners: a bad key or a value out of range at an end of
    an axis fails here, in one line, before a cluster starts."""
    from lc_monitor.sweep.grid import Grid
    from lc_monitor.sweep.runner import MapPlan

    axes = tuple(type(a)(a.key, (a.values[0], a.values[-1])) for a in plan.grid.axes)
    small = MapPlan(plan.scenario, Grid(axes), plan.settings, plan.overrides, plan.joint)
    for _ in small.points():
        pass


def _run(args: argparse.Namespace, plan: Any, scenario: Any) -> int:
    from pathlib import Path

    from lc_monitor.sweep.runner import open_client, read_document, run_map

    out = Path(args.out)
    show = sys.stderr.isatty() and not args.json
    with open_client(args.scheduler, args.workers) as client, _progress(show) as bar:
        summary = run_map(plan, out, client, progress=bar)
    doc = read_document(summary.document)
    png = None
    if not args.no_plot:
        from lc_monitor.sweep.heatmap import plot_map

        png = out / "map.png"
        plot_map(png, plan.grid, summary.status, summary.amplitude,
                 title=f"{scenario.name.split('/')[0]}: {plan.settings.method}, "
                 f"{' x '.join(f'{a.key} ({len(a.values)})' for a in plan.grid.axes)}",
                 boundary=doc["boundary"], unit=scenario.units.position,
                 axis_units=[scenario.units.of_key(a.key) for a in plan.grid.axes],
                 overlay=args.overlay_points)
    if args.json:
        sys.stdout.write(summary.document.read_text())
        return 0
    w = sys.stdout.write
    w(f"map of {scenario.name}: {summary.total} points ({summary.computed} computed, "
      f"{summary.cached} from the cache, {summary.errors} failed) on {summary.workers} "
      f"worker(s), {summary.wall_time:.1f} s\n")
    w("  " + ", ".join(f"{k}: {v}" for k, v in sorted(summary.counts.items())) + "\n")
    if doc["boundary"]:
        keys = " x ".join(a.key for a in plan.grid.axes)
        pts = "; ".join("(" + ", ".join(fmt(v, digits=4) for v in b) + ")"
                        for b in doc["boundary"][:12])
        more = f" ... ({len(doc['boundary'])} in all)" if len(doc["boundary"]) > 12 else ""
        w(f"  hunting boundary ({keys}, midpoints between hunting and settled points): "
          f"{pts}{more}\n")
    else:
        w("  hunting boundary: none on this grid (no hunting point next to a settled one)\n")
    w(f"  table {summary.table}, document {summary.document}"
      f"{f', heatmap {png}' if png else ''}\n")
    return 0


class _progress:
    """A rich progress bar on stderr fed by ``run_map`` (a no-op when not shown)."""

    def __init__(self, show: bool) -> None:
        self.show = show
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> _progress:
        if self.show:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(TextColumn("map"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[last]}"), TimeElapsedColumn(),
                                 TimeRemainingColumn(), console=Console(stderr=True))
            self._bar.__enter__()
        return self

    def __call__(self, done: int, total: int, row: dict[str, Any]) -> None:
        if self._bar is None:
            return
        if self._task is None:
            self._task = self._bar.add_task("map", total=total, last="")
        self._bar.update(self._task, completed=done, last=str(row.get("status", "")))

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)
