"""Benchmarks of the map area: ``lcsim map`` throughput on local Dask clusters.

Scaling: the same small grid (canudas1995, ``pid.i`` x ``pid.d``, ``orbit`` method, a fresh cache
each time) on a local cluster of one worker and of two, side by side in one run, alternating
(1, 2, 1, 2) and the best throughput of each kept, so a burst of the machine's other load does
not land on one side only; the target is two workers >= 1.7x one (the points are independent;
what is lost goes to scheduling, the last points' tail and the machine's other load). The
machine's own scaling is measured beside it, in the same alternation: plain CPU-bound processes,
one and two (``machine_ratio``; on a shared machine whose other load takes the second core it is
near 1, and no map can scale past it), and ``efficiency`` = ratio / machine_ratio.

Per method: points per second per core on a local cluster of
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


def _spin(seconds: float, out: Any) -> None:
    """Count loop iterations for ``seconds`` of wall time (pure CPU, no I/O)."""
    t0 = time.perf_counter()
    n = 0
    while time.perf_counter() - t0 < seconds:
        for _ in range(10_000):
            pass
        n += 1
    out.value = n


def _machine_throughput(processes: int, seconds: float = 4.0) -> float:
    """Iterations per second of ``processes`` CPU-bound processes together."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    counts = [ctx.Value("q", 0) for _ in range(processes)]
    procs = [ctx.Process(target=_spin, args=(seconds, c)) for c in counts]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    return sum(c.value for c in counts) / seconds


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
    m1, m2 = [], []
    for _ in range(ROUNDS):
        m1.append(_machine_throughput(1))
        ones.append(_timed_map(plan, 1))
        m2.append(_machine_throughput(2))
        twos.append(_timed_map(plan, 2))
    machine = max(m2) / max(m1)
    one = max(ones, key=lambda r: r["points_per_s"])
    two = max(twos, key=lambda r: r["points_per_s"])
    ratio = two["points_per_s"] / one["points_per_s"]
    return {
        "name": "map_scaling",
        "target": f"2 workers >= {TARGET_SCALING}x the throughput of 1 "
        f"(canudas1995, {' x '.join(SCALING_GRID)}, orbit)",
        "ratio": ratio,
        "met": ratio >= TARGET_SCALING,
        "machine_ratio": machine,
        "efficiency": ratio / machine,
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
