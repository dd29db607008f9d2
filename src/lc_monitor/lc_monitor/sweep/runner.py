"""Run a map's points on a Dask distributed cluster, cached, streamed, resumable.

Each point is one task (:func:`lc_monitor.sweep.point.evaluate_point` on the point's resolved
:class:`~lc_monitor.scenario.Scenario`). Its result is cached in ``OUT/cache/`` under a hash of
the full resolved scenario (its parameters file), the settings and the code version (the source
of the modules that compute it), so an interrupted map continues where it stopped and a changed
scenario, setting or code recomputes. Results are written to ``OUT/map.csv`` as they arrive (one
row each, flushed) and only a bounded window of tasks is in flight, so memory does not grow with
the grid; ``OUT/map.json`` (grid order) is assembled from the cache at the end.

Clusters: :func:`open_client` makes a ``distributed.LocalCluster`` (one single-threaded worker
process per core; numba's on-disk cache is warmed once in the client, then loaded by each worker
through a plugin) or connects to a user's scheduler unchanged (its workers need lc_monitor
installed).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import os
import signal
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lc_monitor.params import json_safe
from lc_monitor.scenario import (
    Scenario,
    apply_overrides,
    read_sections,
    resolve_scenario_path,
    scenario_file_from_sections,
)
from lc_monitor.sweep.grid import Grid
from lc_monitor.sweep.point import RESULT_FIELDS, STATUSES, MapSettings, evaluate_point, warm

__all__ = [
    "CODE_MODULES",
    "MapPlan",
    "MapSummary",
    "PlannedPoint",
    "code_version",
    "grid_boundary",
    "json_safe",
    "open_client",
    "read_document",
    "run_map",
    "table_rows",
]

CODE_MODULES: tuple[str, ...] = (
    "lc_monitor.sweep.point", "lc_monitor.orbit", "lc_monitor.stickslip", "lc_monitor.measure",
    "lc_monitor.scenario", "friction_plant.kernels", "friction_plant.models",
    "friction_plant.plant", "lc_pid.pid",
)
"""The modules whose source is the code version in a point's cache key."""
BOUNDARY_MODULES: tuple[str, ...] = ("lc_monitor.continuation", "lc_monitor.sweep.boundary")
"""With :data:`CODE_MODULES`, the code version in a boundary segment's cache key."""

TABLE = "map.csv"
DOCUMENT = "map.json"
CACHE = "cache"


def code_version(modules: Sequence[str] = CODE_MODULES) -> str:
    """A hash of the source of ``modules`` (default :data:`CODE_MODULES`; changes whenever
    their code does)."""
    import importlib

    h = hashlib.sha256()
    for name in modules:
        mod = importlib.import_module(name)
        h.update(name.encode())
        h.update(Path(str(mod.__file__)).read_bytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class PlannedPoint:
    """A grid point resolved to its loop and cache key."""

    index: tuple[int, ...]
    values: dict[str, float]
    scenario: Scenario
    key: str


@dataclass(frozen=True)
class MapPlan:
    """What to map: a scenario (one joint of it), the ``--set`` overrides, the grid, settings.

    Raises
    ------
    ValueError
        From :meth:`points` when a point's scenario is invalid (naming the override), or a
        multi-joint scenario without ``joint``.
    """

    scenario: str
    grid: Grid
    settings: MapSettings
    overrides: tuple[str, ...] = ()
    joint: str | None = None

    def points(self, only: Collection[tuple[int, ...]] | None = None
               ) -> Iterator[PlannedPoint]:
        """Every point (or those whose index is in ``only``), lazily, in grid order."""
        path = resolve_scenario_path(self.scenario)
        base = read_sections(path)
        code = code_version()
        settings = json.dumps(self.settings.to_dict(), sort_keys=True)
        for index, values in self.grid.points():
            if only is not None and index not in only:
                continue
            ovs = self.grid.overrides(values, self.overrides,
                                      lambda o: apply_overrides(base, o))
            sections = apply_overrides(base, ovs)
            sf = scenario_file_from_sections(sections, path.stem)
            if self.joint is None and sf.multi_joint:
                raise ValueError(f"scenario {sf.name} has {len(sf.joints)} joints "
                                 f"({', '.join(sf.joints)}): choose one with --joint NAME")
            sc = sf.joint(self.joint)
            digest = hashlib.sha256(
                "\n".join((sc.to_yaml(), settings, code)).encode()).hexdigest()
            yield PlannedPoint(index, values, sc, digest)


@dataclass
class MapSummary:
    """What a run did and where it wrote it."""

    out: Path
    total: int = 0
    computed: int = 0
    cached: int = 0
    errors: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    wall_time: float = math.nan
    workers: int = 0
    status: np.ndarray = field(default_factory=lambda: np.empty(0))
    """Status codes (index into :data:`~lc_monitor.sweep.point.STATUSES`, -1 error), grid
    shape."""
    amplitude: np.ndarray = field(default_factory=lambda: np.empty(0))
    refined: list[dict[str, Any]] = field(default_factory=list)
    """The boundary located by continuation, one item per segment (``refine_boundary``)."""

    @property
    def table(self) -> Path:
        """The CSV table."""
        return self.out / TABLE

    @property
    def document(self) -> Path:
        """The JSON document."""
        return self.out / DOCUMENT


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: to ``scheduler`` (``tcp://HOST:PORT``) or a new local cluster
    of ``workers`` single-threaded processes (default one per core). Closed on exit.

    The local workers ignore SIGINT (set before they start), so a Ctrl-C reaches only this
    process, which cancels the tasks and closes the cluster itself: no tracebacks from workers.

    Raises
    ------
    ValueError
        ``workers`` < 1; a scheduler that does not answer (one line).
    """
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="60s")
        except (OSError, TimeoutError, ValueError) as err:  # refused, silent, malformed
            raise ValueError(f"--scheduler {scheduler}: cannot connect ({err})") from None
        try:
            _register_warm(client)
            yield client
        finally:
            client.close()
        return
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got workers={workers!r}")
    warm()  # compile or load the on-disk numba cache once, before N workers read it
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        # no dashboard; the scheduler's HTTP server (health, metrics) on a free port, not
        # 8787, which another cluster on the machine may hold (a warning each run)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               scheduler_kwargs={"dashboard_address": ":0"})
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    try:
        client = Client(cluster)
        try:
            _register_warm(client)
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _register_warm(client: Any) -> None:
    from distributed.diagnostics.plugin import WorkerPlugin

    class WarmKernels(WorkerPlugin):
        """Load the compiled kernels on every worker (now and when one joins)."""

        name = "lcsim-warm-kernels"

        def setup(self, worker: Any) -> None:
            from lc_monitor.orbit import set_threads

            set_threads(1)  # one task per core is the parallelism; threads would contend
            warm()

    client.register_plugin(WarmKernels())


def _cache_path(out: Path, key: str) -> Path:
    return out / CACHE / key[:2] / f"{key}.json"


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # absent, or cut short by an interruption: computed again
    return data if isinstance(data, dict) else None


def _read_cache(path: Path) -> dict[str, Any] | None:
    data = _read_json(path)
    if data is None or any(k not in data for k in RESULT_FIELDS):
        return None
    return data


def _write_cache(path: Path, result: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(result, allow_nan=True))
    os.replace(tmp, path)  # atomic: a reader sees the whole result or none


def _csv_value(v: Any) -> Any:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


def _first_line(err: BaseException) -> str:
    msg = str(err).strip()
    return f"{type(err).__name__}: {msg.splitlines()[0] if msg else type(err).__name__}"


def _in_window(client: Any, tasks: Iterator[tuple[Any, Callable[..., Any], tuple[Any, ...],
                                                  dict[str, Any], str]],
               window: int, done: Callable[[Any, Any, BaseException | None], None]) -> None:
    """Submit ``(tag, fn, args, kwargs, key)`` tasks with at most ``window`` in flight and call
    ``done(tag, result, error)`` as each ends (an ``Exception`` in a task is its ``error``); on
    any exit by an exception (Ctrl-C included) cancel what is in flight."""
    from distributed import as_completed

    pending: dict[Any, Any] = {}
    ac = as_completed()

    def collect_one() -> None:
        fut = next(ac)
        tag = pending.pop(fut)
        try:
            res, err = fut.result(), None
        except Exception as e:  # the task's own failure: the caller records it
            res, err = None, e
        fut.release()
        done(tag, res, err)

    try:
        for tag, fn, args, kwargs, key in tasks:
            fut = client.submit(fn, *args, key=key, pure=False, **kwargs)
            pending[fut] = tag
            ac.add(fut)
            while len(pending) >= window:
                collect_one()
        while pending:
            collect_one()
    except BaseException:
        if pending:
            client.cancel(list(pending))
        raise


def run_map(
    plan: MapPlan,
    out: str | os.PathLike[str],
    client: Any,
    *,
    window: int | None = None,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
    refine_boundary: bool = False,
    boundary_progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> MapSummary:
    """Compute every point of ``plan`` on ``client``'s cluster, streaming rows to ``OUT/map.csv``.

    Parameters
    ----------
    plan : MapPlan
    out : path
        Folder for the table, the JSON document and the per-point cache (created).
    client : distributed.Client
    window : int, optional
        Most tasks in flight (default 4 per worker thread).
    progress : callable, optional
        ``progress(done, total, row)`` after each point (cached ones included).
    refine_boundary : bool
        Then locate the hunting boundary between neighbouring hunting and settled (or diverged)
        points by continuation (:mod:`lc_monitor.sweep.boundary`), one task per segment, cached
        like the points; the items go to ``map.json`` under ``continuation_boundary``.
    boundary_progress : callable, optional
        ``boundary_progress(done, total, item)`` after each segment.

    Returns
    -------
    MapSummary

    Raises
    ------
    ValueError
        A point's scenario is invalid (before its task is submitted).
    KeyboardInterrupt
        After cancelling the tasks in flight; the rows written so far stay in the table.
    """
    t0 = time.perf_counter()
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = plan.grid
    summary = MapSummary(out_dir, total=grid.size)
    summary.status = np.full(grid.shape, -2, dtype=np.int8)
    summary.amplitude = np.full(grid.shape, math.nan)
    threads = sum(client.nthreads().values())
    summary.workers = len(client.nthreads())
    window = max(2, 4 * max(1, threads)) if window is None else max(1, int(window))
    index_cols = [f"i{k}" for k in range(len(grid.axes))]
    columns = [*index_cols, *grid.keys, *RESULT_FIELDS, "cached", "key"]
    errors: dict[tuple[int, ...], dict[str, Any]] = {}
    done = 0

    def record(pt: PlannedPoint, res: dict[str, Any], cached: bool) -> None:
        nonlocal done
        row = {**dict(zip(index_cols, pt.index, strict=True)), **pt.values, **res,
               "cached": cached, "key": pt.key}
        writer.writerow({c: _csv_value(row.get(c)) for c in columns})
        fh.flush()
        code = STATUSES.index(res["status"]) if res["status"] in STATUSES else -1
        summary.status[pt.index] = code
        if res.get("amplitude") is not None:
            summary.amplitude[pt.index] = float(res["amplitude"])
        summary.counts[res["status"]] = summary.counts.get(res["status"], 0) + 1
        done += 1
        if progress is not None:
            progress(done, grid.size, row)

    def collected(pt: PlannedPoint, res: Any, err: BaseException | None) -> None:
        if err is not None:  # a point that fails is a row saying why, not a lost map
            res = {**dict.fromkeys(RESULT_FIELDS), "status": "error", "reason": _first_line(err)}
            errors[pt.index] = res
            summary.errors += 1
        else:
            _write_cache(_cache_path(out_dir, pt.key), res)
            summary.computed += 1
        record(pt, res, False)

    def tasks() -> Iterator[tuple[Any, Callable[..., Any], tuple[Any, ...], dict[str, Any], str]]:
        for pt in plan.points():
            hit = _read_cache(_cache_path(out_dir, pt.key))
            if hit is not None:
                summary.cached += 1
                record(pt, hit, True)
                continue
            yield pt, evaluate_point, (pt.scenario, plan.settings), {}, f"lcsim-map-{pt.key}"

    with open(out_dir / TABLE, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        fh.flush()
        # Ctrl-C or a bad point: the work in flight is cancelled; rows so far are in the table
        _in_window(client, tasks(), window, collected)
    if refine_boundary:
        summary.refined = _refine(plan, summary, client, out_dir, window, boundary_progress)
    _write_document(plan, summary, errors)
    summary.wall_time = time.perf_counter() - t0
    return summary


def _refine(plan: MapPlan, summary: MapSummary, client: Any, out_dir: Path, window: int,
            progress: Callable[[int, int, dict[str, Any]], None] | None) -> list[dict[str, Any]]:
    """Every boundary segment continued on the cluster (cached; bounded window in flight)."""
    from lc_monitor.sweep.boundary import boundary_segments, refine_segment

    grid = plan.grid
    segments = boundary_segments(grid, summary.status)
    if not segments:
        return []
    wanted = {s.inside for s in segments} | {s.outside for s in segments}
    points = {pt.index: pt for pt in plan.points(only=wanted)}
    version = code_version((*CODE_MODULES, *BOUNDARY_MODULES))
    items: list[dict[str, Any] | None] = [None] * len(segments)
    done = 0

    def base(k: int) -> dict[str, Any]:
        seg = segments[k]
        ax = grid.axes[seg.axis]
        return {"axis": ax.key, "from": points[seg.inside].values,
                "to": ax.values[seg.outside[seg.axis]], "outside_status": seg.outside_status}

    def finish(k: int, res: dict[str, Any], cached: bool) -> None:
        nonlocal done
        seg = segments[k]
        item = {**base(k), **res, "cached": cached, "point": None}
        if res.get("value") is not None:
            pt = [float(v) for v in points[seg.inside].values.values()]
            pt[seg.axis] = float(res["value"])
            item["point"] = pt
        items[k] = item
        done += 1
        if progress is not None:
            progress(done, len(segments), item)

    def collected(tag: tuple[int, Path], res: Any, err: BaseException | None) -> None:
        k, path = tag
        if err is not None:  # a segment that fails says why; the map stands
            res = {"kind": "unresolved", "value": None,
                   "description": f"continuation failed: {_first_line(err)}"}
        else:
            _write_cache(path, res)
        finish(k, res, False)

    def tasks() -> Iterator[tuple[Any, Callable[..., Any], tuple[Any, ...], dict[str, Any], str]]:
        for k, seg in enumerate(segments):
            inside, outside = points[seg.inside], points[seg.outside]
            ax = grid.axes[seg.axis]
            beyond = _beyond(grid, summary.status, seg)
            key = hashlib.sha256("\n".join((inside.key, outside.key, ax.key, repr(beyond),
                                             version)).encode()).hexdigest()
            path = _cache_path(out_dir, "b" + key)
            hit = _read_json(path)
            if hit is not None and "kind" in hit:
                finish(k, hit, True)
                continue
            num = ax.ratio[0] if ax.ratio is not None else ax.key
            yield ((k, path), refine_segment,
                   (inside.scenario, num, float(inside.values[ax.key]),
                    float(outside.values[ax.key])),
                   {"beyond": beyond, "ratio": ax.ratio is not None}, f"lcsim-boundary-{key}")

    _in_window(client, tasks(), window, collected)
    return [it for it in items if it is not None]


def _beyond(grid: Grid, status: np.ndarray, seg: Any) -> float:
    """The axis value of the last non-hunting point in a row from the segment's neighbour."""
    hunt = STATUSES.index("hunting")
    step = seg.outside[seg.axis] - seg.inside[seg.axis]
    j = list(seg.outside)
    while 0 <= j[seg.axis] + step < grid.shape[seg.axis]:
        j[seg.axis] += step
        if status[tuple(j)] == hunt:
            j[seg.axis] -= step
            break
    return float(grid.axes[seg.axis].values[j[seg.axis]])


def grid_boundary(grid: Grid, status: np.ndarray) -> list[list[float]]:
    """Hunting boundary points from the grid: the midpoint between every pair of neighbouring
    points of which one hunts and the other settled (undecided neighbours give none).

    Returns ``[[v]]`` per boundary crossing on a 1-D grid, ``[[v0, v1]]`` on a 2-D one.
    """
    hunt, settled = STATUSES.index("hunting"), STATUSES.index("settled")
    vals = [np.asarray(a.values) for a in grid.axes]
    out: list[list[float]] = []
    for axis in range(status.ndim):
        a = np.moveaxis(status, axis, 0)
        pair = ((a[:-1] == hunt) & (a[1:] == settled)) | ((a[:-1] == settled) & (a[1:] == hunt))
        for idx in zip(*np.nonzero(pair), strict=True):
            k = int(idx[0])
            point: list[float] = []
            rest = iter(idx[1:])
            for ax in range(status.ndim):
                if ax == axis:
                    point.append(0.5 * float(vals[ax][k] + vals[ax][k + 1]))
                else:
                    point.append(float(vals[ax][int(next(rest))]))
            out.append(point)
    return sorted(out)


def _write_document(plan: MapPlan, summary: MapSummary,
                    errors: dict[tuple[int, ...], dict[str, Any]]) -> None:
    """``map.json``: the points in grid order, streamed from the cache (bounded memory)."""
    grid = plan.grid
    head = {
        "scenario": plan.scenario,
        "joint": plan.joint,
        "method": plan.settings.method,
        "settings": plan.settings.to_dict(),
        "overrides": list(plan.overrides),
        "axes": [{"key": a.key, "values": list(a.values)} for a in grid.axes],
        "code_version": code_version(),
    }
    path = summary.document
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w") as fh:
        body = json.dumps(json_safe(head), indent=1)
        fh.write(body[:-2] + ',\n "points": [')
        first = True
        for pt in plan.points():
            res = errors.get(pt.index) or _read_cache(_cache_path(summary.out, pt.key)) or {}
            item = {"values": pt.values, "index": list(pt.index), **res}
            fh.write(("\n  " if first else ",\n  ") + json.dumps(json_safe(item),
                                                                allow_nan=False))
            first = False
        tail = {
            "boundary": grid_boundary(grid, summary.status),
            "continuation_boundary": summary.refined,
            "counts": summary.counts,
            "total": summary.total,
            "computed": summary.computed,
            "cached": summary.cached,
            "errors": summary.errors,
            "table": str(summary.table),
        }
        fh.write("\n ],\n" + json.dumps(json_safe(tail), indent=1)[2:] + "\n")
    os.replace(tmp, path)


def read_document(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``map.json`` back."""
    return dict(json.loads(Path(path).read_text()))


def table_rows(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of a ``map.csv`` (strings, as written)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
