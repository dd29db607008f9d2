"""Benchmarks of the orbit area: ``lcsim orbit`` versus simulating the same system to the same
accuracy.

For each hunting scenario the shooting method (:func:`lc_monitor.orbit.find_orbit`, best of two
runs, no waveform recording, Newton's ``tol`` = ``EPS`` = 1e-6, the accuracy the simulation is
held to; ``lcsim orbit`` defaults to 1e-9) is timed. The competitor is the same
compiled continuous closed loop run forward from the scenario's initial state
(:func:`lc_monitor.orbit.simulate_continuous`, per-cycle statistics in O(1) memory): we find the
first cycle from which every later cycle's period and amplitude lie within ``eps`` of the orbit's,
and charge the simulation the wall time of the simulated time up to the end of that cycle (the
cost is linear in simulated time). This is an *oracle* stopping rule that favours the simulation
(a user without the orbit would need at least one more cycle to see the agreement). ``eps`` is
the orbit's own accuracy (1e-6, or its residual if larger) and, separately, the 0.1 % acceptance
level. Besides wall times the simulated seconds are reported (machine-independent cost).

A user without the orbit needs a stopping rule they can apply: ``detected`` stops at the end of
the first cycle whose period and amplitude agree with the previous cycle's to ``eps`` (the
detector's rule), and is reported next to the oracle (it can stop early on a slowly converging
run, so its error against the orbit is reported too).

The shipped hunting scenarios are superstable (max |mu| = 4e-4 .. 5e-2: sticking collapses the
state), so a simulation settles within a few periods and shooting, which spends three periods on
the Jacobian that gives the multipliers, is at best at parity. ``canudas1995-i17.5`` moves the
integral gain towards the linear loop's stability limit (``i < p d / m = 18``), where the cycle
attracts slowly (|mu| = 0.73): that is where simulating to steady state is expensive and
shooting is not.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

TARGET_RATIO = 1.0
EPS = 1e-6  # the accuracy both are asked for: Newton's tol, the simulation's cycle agreement
SCENARIOS = ("paper-lugre", "canudas1995", "paper")
SLOW = ("canudas1995", ["pid.i=17.5"])  # near the linear stability limit: a slowly attracting cycle


def _time_to_accuracy(run: Any, period: float, amplitude: float, eps: float) -> float | None:
    """Simulated time at the end of the first cycle after which all cycles are within eps."""
    T = run.periods
    A = run.amplitudes
    ok = (np.abs(T / period - 1) <= eps) & (np.abs(A / amplitude - 1) <= eps)
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    first = int(bad[-1] + 1) if bad.size else 0
    # cycle k ends at crossing k + 1
    return float(run.crossing_times[first + 1])


def _time_detected(run: Any, eps: float) -> tuple[float, int] | None:
    """Simulated time at the end of the first cycle that agrees with the previous one to eps,
    and that cycle's index (the rule a user without the orbit can apply)."""
    T = run.periods
    A = run.amplitudes
    same = (np.abs(T[1:] / T[:-1] - 1) <= eps) & (np.abs(A[1:] / A[:-1] - 1) <= eps)
    hits = np.nonzero(same)[0]
    if hits.size == 0:
        return None
    k = int(hits[0] + 1)
    return float(run.crossing_times[k + 1]), k


def _case(name: str, sets: list[str] | None = None, label: str | None = None,
          min_duration: float = 400.0) -> dict[str, Any]:
    from lc_monitor.orbit import find_orbit, simulate_continuous
    from lc_monitor.scenario import load_scenario

    sc = load_scenario(name, sets or [])
    name = label or name
    walls = []
    orb = None
    for _ in range(2):
        t0 = time.perf_counter()
        orb = find_orbit(sc, waveform_points=0, tol=EPS)
        walls.append(time.perf_counter() - t0)
    assert orb is not None
    if not orb.found:
        return {"name": f"orbit_vs_simulation_{name}", "error": f"no orbit: {orb.reason}"}
    t_orbit = min(walls)
    sim_orbit = orb.start_time + orb.evaluations * orb.period
    duration = max(sc.duration, min_duration)
    run = simulate_continuous(sc, duration, orb.section_level, keep=4096)
    per_s = run.wall_time / duration
    eps_orbit = max(EPS, orb.residual)
    out: dict[str, Any] = {
        "name": f"orbit_vs_simulation_{name}",
        "target": f"lcsim orbit at least {TARGET_RATIO:g}x cheaper than simulating the same "
                  "continuous loop until its cycles agree with the orbit to the orbit's accuracy",
        "orbit_s": t_orbit,
        "orbit_runs_s": walls,
        "orbit_simulated_s": sim_orbit,
        "orbit_residual": orb.residual,
        "floquet_max_abs": orb.max_multiplier,
        "eps": eps_orbit,
    }
    ratio = math.nan
    for label, eps in (("same_accuracy", eps_orbit), ("0.1pct", 1e-3)):
        t_star = _time_to_accuracy(run, orb.period, orb.amplitude, eps)
        if t_star is None:
            out[f"sim_{label}_simulated_s"] = None
            continue
        wall = t_star * per_s
        out[f"sim_{label}_simulated_s"] = t_star
        out[f"sim_{label}_s"] = wall
        out[f"ratio_{label}"] = wall / t_orbit
        if label == "same_accuracy":
            ratio = wall / t_orbit
    det = _time_detected(run, eps_orbit)
    if det is not None:
        t_det, k = det
        out["sim_detected_simulated_s"] = t_det
        out["sim_detected_s"] = t_det * per_s
        out["ratio_detected"] = t_det * per_s / t_orbit
        out["sim_detected_rel_error"] = float(max(abs(run.periods[k] / orb.period - 1),
                                                  abs(run.amplitudes[k] / orb.amplitude - 1)))
    out["ratio"] = ratio
    out["met"] = bool(ratio >= TARGET_RATIO) if math.isfinite(ratio) else False
    return out


def orbit_vs_simulation_paper_lugre() -> dict[str, Any]:
    """paper-lugre: shooting vs forward simulation to the same accuracy."""
    return _case("paper-lugre")


def orbit_vs_simulation_canudas1995() -> dict[str, Any]:
    """canudas1995: shooting vs forward simulation to the same accuracy."""
    return _case("canudas1995")


def orbit_vs_simulation_paper() -> dict[str, Any]:
    """paper: shooting vs forward simulation to the same accuracy."""
    return _case("paper")


def orbit_vs_simulation_slow_cycle() -> dict[str, Any]:
    """canudas1995 with i = 17.5 (near the linear stability limit): a slowly attracting cycle."""
    name, sets = SLOW
    return _case(name, sets, label="canudas1995-i17.5", min_duration=4000.0)


BENCHMARKS: list[Callable[[], dict[str, Any]]] = [
    orbit_vs_simulation_paper_lugre,
    orbit_vs_simulation_canudas1995,
    orbit_vs_simulation_paper,
    orbit_vs_simulation_slow_cycle,
]
