"""Benchmarks of the continuation area: ``lcsim continue``'s cost per branch point.

``canudas1995`` continued in ``pid.i`` from 20 to 22 (through its three folds and back along the
unstable branch, 150 points at most): points per second of wall time and periods integrated per
point. The competitor for the stable part is what a user without continuation does: a fresh
:func:`lc_monitor.orbit.find_orbit` at each value (it cannot reach the unstable points at all).
``ratio`` = find_orbit's wall time per value (five stable branch values, same ``tol``) / the
continuation's wall time per point; target >= 1.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

TARGET_RATIO = 1.0
CASE = ("canudas1995", "pid.i", 20.0, 22.0)


def continuation_canudas1995_i() -> dict[str, Any]:
    """canudas1995 in pid.i: points/s of the continuation vs a fresh orbit per value."""
    from lc_monitor.continuation import continue_orbit
    from lc_monitor.orbit import find_orbit
    from lc_monitor.scenario import load_scenario

    name, key, start, to = CASE
    sc = load_scenario(name, [f"{key}={start!r}"])
    orbit = find_orbit(sc, tol=1e-8, waveform_points=0)
    t0 = time.perf_counter()
    br = continue_orbit(sc, key, to, orbit=orbit, max_points=150)
    wall = time.perf_counter() - t0
    n = len(br.points)
    stable = [p.value for p in br.points if p.stable]
    picks = [stable[round(k * (len(stable) - 1) / 4)] for k in range(5)] if stable else []
    t1 = time.perf_counter()
    for v in picks:
        find_orbit(load_scenario(name, [f"{key}={v!r}"]), tol=1e-8, waveform_points=0)
    per_orbit = (time.perf_counter() - t1) / max(len(picks), 1)
    per_point = wall / max(n, 1)
    ratio = per_orbit / per_point
    return {
        "name": f"continuation_{name}_{key.replace('.', '_')}",
        "target": f"a branch point at least {TARGET_RATIO:g}x cheaper than a fresh find_orbit "
                  "at the same value",
        "points": n,
        "unstable_points": sum(1 for p in br.points if not p.stable),
        "folds": [round(b.value, 6) for b in br.folds],
        "end": br.end,
        "wall_s": wall,
        "points_per_s": n / wall,
        "periods_per_point": br.evaluations / max(n, 1),
        "find_orbit_per_value_s": per_orbit,
        "ratio": ratio,
        "met": bool(ratio >= TARGET_RATIO),
    }


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [continuation_canudas1995_i]
