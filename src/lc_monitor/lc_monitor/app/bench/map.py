"""Benchmarks of the map area: ``lcsim map`` throughput on local Dask clusters.

Scaling: the same small grid (canudas1995, ``pid.i`` x ``pid.d``, ``orbit`` method, a fresh cache
each time) on a local cluster of one worker and of two, side by side in one run, alternating
(1, 2, 1, 2) and the best throughput of each kept, so a burst of the machine's other load does
not land on one side only; the target is two workers >= 1.7x one (the points are independent;
what is lost goes to scheduling, the last points' tail and the machine's other load, which is
reported as the load average). Per method: points per second per core on a local cluster of
``os.cpu_count()`` workers over a 1-D grid of ``pid.i`` (hunting and settled points both).
Cluster start-up is timed apart from the map (``startup``), since a map reuses its cluster.
"""

from __future__ import annotations

import os
import tempfile
import time
from typing import Any

from lc_monitor.sweep.grid import Grid, parse_axis
from lc_monitor.sweep.point import METHODS, MapSettings
from lc_monitor.sweep.runner import MapPlan, open_client, run_map

TARGET_SCALING = 1.7
SCALING_GRID = ("pid.i=2:10:8", "pid.d=4:8:2")
ROUNDS = 2
METHOD_GRID = "pid.i=0:12:8"


def _timed_map(plan: MapPlan, workers: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    with open_client(None, workers) as client:
        startup = time.perf_counter() - t0
        with tempfile.TemporaryDirectory(prefix="lcsim-bench-map-") as out:
            summary = run_map(plan, out, client)
    return {"workers": workers, "points": summary.total, "wall_time": summary.wall_time,
            "startup": startup, "points_per_s": summary.total / summary.wall_time,
            "counts": summary.counts}


def bench_scaling() -> dict[str, Any]:
    """Map throughput on 2 local workers against 1, same grid, same run."""
    plan = MapPlan("canudas1995", Grid(tuple(parse_axis(v) for v in SCALING_GRID)),
                   MapSettings(method="orbit"))
    load0 = os.getloadavg()[0]
    ones, twos = [], []
    for _ in range(ROUNDS):
        ones.append(_timed_map(plan, 1))
        twos.append(_timed_map(plan, 2))
    one = max(ones, key=lambda r: r["points_per_s"])
    two = max(twos, key=lambda r: r["points_per_s"])
    ratio = two["points_per_s"] / one["points_per_s"]
    return {
        "name": "map_scaling",
        "target": f"2 workers >= {TARGET_SCALING}x the throughput of 1 "
        f"(canudas1995, {' x '.join(SCALING_GRID)}, orbit)",
        "ratio": ratio,
        "met": ratio >= TARGET_SCALING,
        "one_worker_points_per_s": one["points_per_s"],
        "two_workers_points_per_s": two["points_per_s"],
        "one_worker_wall_time": one["wall_time"],
        "two_workers_wall_time": two["wall_time"],
        "ratios_per_round": ", ".join(f"{b['points_per_s'] / a['points_per_s']:.3g}"
                                      for a, b in zip(ones, twos, strict=True)),
        "cluster_startup": max(one["startup"], two["startup"]),
        "cpu_count": os.cpu_count(),
        "load_average_before_after": f"{load0:.1f}, {os.getloadavg()[0]:.1f}",
    }


def bench_methods() -> dict[str, Any]:
    """Points per second per core of each method on a local cluster of every core."""
    cores = os.cpu_count() or 1
    out: dict[str, Any] = {"name": "map_methods",
                           "target": f"reported: points/s/core, canudas1995 {METHOD_GRID}, "
                           f"{cores} workers"}
    for method in METHODS:
        plan = MapPlan("canudas1995", Grid((parse_axis(METHOD_GRID),)),
                       MapSettings(method=method))  # type: ignore[arg-type]
        res = _timed_map(plan, cores)
        out[f"{method}_points_per_s_per_core"] = res["points_per_s"] / cores
        out[f"{method}_wall_time"] = res["wall_time"]
        out[f"{method}_counts"] = ", ".join(f"{k} {v}" for k, v in sorted(res["counts"].items()))
    return out


BENCHMARKS = (bench_scaling, bench_methods)
