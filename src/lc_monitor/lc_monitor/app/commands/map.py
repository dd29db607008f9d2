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
    parser.add_argument("--boundary", choices=("grid", "continuation"), default="grid",
                        help="grid: the midpoints between hunting and settled points (default); "
                        "continuation: also locate the boundary on every such pair (and "
                        "hunting/diverged) by continuing the hunting orbit towards the "
                        "neighbour: a fold, the orbit lost, stability lost, a period growing "
                        "without bound, or a stable cycle that coexists with the neighbour's "
                        "run from rest (up to about 10 s of one core per pair)")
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
    refine = args.boundary == "continuation"
    with open_client(args.scheduler, args.workers) as client, _progress(show) as bar:
        summary = run_map(plan, out, client, progress=bar.points, refine_boundary=refine,
                          boundary_progress=bar.segments)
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
                 overlay=args.overlay_points, refined=doc.get("continuation_boundary", ()))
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
    if refine:
        _write_refined(w, doc.get("continuation_boundary", []))
    w(f"  table {summary.table}, document {summary.document}"
      f"{f', heatmap {png}' if png else ''}\n")
    return 0


def _write_refined(w: Any, items: list[dict[str, Any]]) -> None:
    """The boundary located by continuation, a line per segment (at most 12), then a count."""
    if not items:
        w("  boundary by continuation: no segment (no hunting point next to a settled or "
          "diverged one)\n")
        return
    counts: dict[str, int] = {}
    for it in items:
        counts[it["kind"]] = counts.get(it["kind"], 0) + 1
    w(f"  boundary by continuation ({len(items)} segments: "
      + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + "):\n")
    for it in items[:12]:
        frm = ", ".join(f"{k}={fmt(v, digits=4)}" for k, v in it["from"].items())
        where = (f"{it['kind']} at {it['axis']}={fmt(it['value'], digits=6)}"
                 if it.get("value") is not None else it["kind"])
        past = (f"; past the {it['outside_status']} neighbour, where a stable cycle coexists "
                "with the run from rest" if it.get("past_neighbour") else "")
        w(f"    from ({frm}) towards {it['axis']}={fmt(it['to'], digits=4)} "
          f"({it['outside_status']}): {where}{past}\n")
    if len(items) > 12:
        w(f"    ... ({len(items)} in all, every one in map.json's continuation_boundary)\n")


class _progress:
    """Rich progress bars on stderr fed by ``run_map``: the points, then the boundary segments
    (one live display; a no-op when not shown)."""

    def __init__(self, show: bool) -> None:
        self.show = show
        self._bar: Any = None
        self._tasks: dict[str, Any] = {}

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

            self._bar = Progress(TextColumn("{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TextColumn("{task.fields[last]}"),
                                 TimeElapsedColumn(), TimeRemainingColumn(),
                                 console=Console(stderr=True))
            self._bar.__enter__()
        return self

    def _update(self, label: str, done: int, total: int, last: Any) -> None:
        if self._bar is None:
            return
        if label not in self._tasks:
            self._tasks[label] = self._bar.add_task(label, total=total, last="")
        self._bar.update(self._tasks[label], completed=done, last=str(last or ""))

    def points(self, done: int, total: int, row: dict[str, Any]) -> None:
        """After each point."""
        self._update("map", done, total, row.get("status"))

    def segments(self, done: int, total: int, item: dict[str, Any]) -> None:
        """After each boundary segment."""
        self._update("boundary", done, total, item.get("kind"))

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)
