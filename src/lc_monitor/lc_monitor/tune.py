"""Which gains stop the hunting, at what cost, and the classic remedies on the same loop.

Deciding "hunting or not" (:func:`evaluate`)
---------------------------------------------
One sampled closed-loop run (:func:`lc_monitor.simulate.simulate`, the loop the nodes run) of
many periods of the *slowest cycle that could exist there*: ``T_slow`` is the stick-slip map's
period at those gains (:mod:`lc_monitor.stickslip`, the classical cycle that always exists for
static ``F_s > F_c`` friction under PID), else the linear step's settling time. The run lasts
``2 periods T_slow`` at least and is doubled until it is decided or ``max_duration`` is reached:

* ``settled``: over the last half of the run (at least ``periods T_slow`` long) ``x`` moves by
  less than ``tol`` and the loop can no longer leave: ``|e| <= tol`` at the end, or no integral
  action (``i = 0``), or the stuck error inside the integrator dead band (the integral is held);
* ``hunting``: the last half holds two or more complete cycles (crossings of the setpoint by more
  than ``tol``) whose half peak-to-peak agree to 10 % and exceed ``tol``;
* ``undecided``: neither by ``max_duration`` (a slowly decaying cycle, or a mass stuck at
  ``|e| > tol`` with the integrator still winding: a cycle slower than the run may follow).

Cost: ``steady_state_error = r - x_end`` of a settled run, ``settling_time`` the last time
``|x - x_end|`` exceeded ``settling_band`` (2 % of the step, python-control's default).

The nearest gain set (:func:`tune`)
-----------------------------------
Metric: Euclidean distance in log-gain space, ``sqrt(sum_g ln(g/g0)^2)`` over ``(p, i, d)`` (a
factor 2 on one gain is 0.69, on all three 1.2), so no gain's units dominate. Kept property of the
linear loop (mass + PID, no friction, python-control): ``crossover`` (the gain crossover
frequency of ``L = C/(m s^2)``), ``phase-margin`` (its phase margin) or ``settling`` (the 2 %
settling time of the setpoint step), within a relative ``tolerance``. Search: rays
``g0 exp(s u)`` along fixed directions ``u`` (the 26 of ``{-1, 0, 1}^3``, and the time-scaling
direction ``(2, 3, 1)/sqrt(14)`` that keeps the phase margin exactly, both signs); on each, the
kept property limits ``s`` to ``[0, s_K]`` (a fine grid, linear loop stable), the far end is
evaluated, and if it settles the boundary is bisected (the nearer end must hunt, the farther
settle; ``undecided`` and ``diverged`` count as not settled, so the boundary found errs on the
safe side). Each point is judged by :func:`assess`: no stable orbit of the continuous loop
(:func:`lc_monitor.orbit.find_orbit`), and sampled runs that settle both from rest and when the
gains are switched on while the original loop hunts (a hunting cycle can coexist with a
settling step response). The nearest settled point over the rays is confirmed by the same
checks with a longer window (``confirm_periods``).

The integrator dead band and the friction feed-forward are judged the same way: the continuous
loop models both (their switches placed inside the substep, as :mod:`lc_monitor.orbit` says).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import control as ct
import numpy as np
from numpy.typing import NDArray

from lc_monitor.loop import pid_open_loop, pid_setpoint_response
from lc_monitor.scenario import Scenario
from lc_monitor.simulate import simulate

__all__ = ["KEEP_PROPERTIES", "Assessment", "Evaluation", "Ray", "Remedy", "TuneResult",
           "assess", "evaluate", "gain_distance", "linear_property", "max_negative_slope",
           "orbit_verdict", "remedies", "slowest_period", "tune", "with_gains"]

KEEP_PROPERTIES: tuple[str, ...] = ("crossover", "phase-margin", "settling")
Keep = Literal["crossover", "phase-margin", "settling"]
Status = Literal["hunting", "settled", "undecided", "diverged"]

#: Relative spread of the last two cycles' amplitudes below which a cycle is sustained.
SUSTAINED = 0.10
#: Settling band of the cost, relative to the step (python-control's step_info default).
SETTLING_BAND = 0.02


def with_gains(scenario: Scenario, **gains: Any) -> Scenario:
    """The scenario with some :class:`lc_pid.pid.PidGains` fields replaced (validated).

    For the in-process loops only: ``sections`` (what ``to_yaml`` writes) keep the file's gains.
    """
    return replace(scenario, gains=replace(scenario.gains, **gains))


def gain_distance(a: Scenario | Sequence[float], b: Scenario | Sequence[float]) -> float:
    """Distance of two gain sets ``(p, i, d)`` in log-gain space (all gains > 0).

    Examples
    --------
    >>> round(gain_distance((3.0, 4.0, 6.0), (6.0, 4.0, 6.0)), 4)   # ln 2
    0.6931
    """
    ga = _pid(a)
    gb = _pid(b)
    if min(*ga, *gb) <= 0.0:
        raise ValueError(f"gain_distance needs p, i, d > 0, got {ga} and {gb}")
    return float(np.linalg.norm(np.log(np.asarray(gb) / np.asarray(ga))))


def _pid(g: Scenario | Sequence[float]) -> tuple[float, float, float]:
    if isinstance(g, Scenario):
        return g.gains.p, g.gains.i, g.gains.d
    p, i, d = (float(v) for v in g)
    return p, i, d


def _linear_stable(mass: float, p: float, i: float, d: float) -> bool:
    # Routh-Hurwitz of m s^3 + d s^2 + p s + i
    return p > 0.0 and d > 0.0 and i >= 0.0 and d * p > mass * i


def linear_property(scenario: Scenario, keep: Keep, gains: Sequence[float] | None = None
                    ) -> float:
    """The kept property of the linear loop (mass + PID, no friction) at ``gains``.

    ``crossover``: gain crossover frequency of ``L = C/(m s^2)`` [rad/s]; ``phase-margin``: its
    phase margin [deg]; ``settling``: 2 % settling time of the setpoint step [s]. NaN when the
    linear loop is unstable or the property does not exist.

    Raises
    ------
    ValueError
        On an unknown ``keep``.
    """
    if keep not in KEEP_PROPERTIES:
        raise ValueError(f"keep must be one of {', '.join(KEEP_PROPERTIES)}, got keep={keep!r}")
    p, i, d = _pid(scenario) if gains is None else _pid(gains)
    m = scenario.mass
    tf_ = scenario.gains.derivative_filter_time_constant
    if not _linear_stable(m, p, i, d):
        return math.nan
    if keep == "settling":
        sys_ = pid_setpoint_response(m, p, i, d, derivative_on=scenario.gains.derivative_on,
                                     derivative_filter=tf_)
        # An explicit horizon of 25 time constants of the slowest pole: python-control's own
        # choice can end before a slow step reaches its rise threshold (then step_info fails).
        sigma = float(np.min(np.abs(np.real(ct.poles(sys_)))))
        tvec = np.linspace(0.0, 25.0 / sigma, 20001)
        return float(ct.step_info(sys_, T=tvec)["SettlingTime"])
    _, pm, _, wc = ct.margin(pid_open_loop(m, p, i, d, derivative_filter=tf_))
    return float(wc if keep == "crossover" else pm)


def slowest_period(scenario: Scenario) -> float:
    """The period of the slowest cycle that could exist in the loop, s (see module doc)."""
    from lc_monitor.stickslip import stick_slip_cycle

    g = scenario.gains
    if g.i > 0.0:
        # the map has no dead band nor feed-forward; the loop without them sets the time scale
        # (a dead band only holds the integral longer, the feed-forward shortens the slips)
        base = with_gains(scenario, integrator_dead_band=0.0, friction_feedforward=0.0)
        try:
            ss = stick_slip_cycle(base)
        except ValueError:
            ss = None
        if ss is not None and ss.found and math.isfinite(ss.period):
            return float(ss.period)
    ts = linear_property(scenario, "settling")
    return float(ts) if math.isfinite(ts) else float(scenario.duration)


@dataclass(frozen=True)
class Evaluation:
    """What a long run of one loop shows (see the module doc for the rules)."""

    status: Status
    amplitude: float = math.nan
    """Half peak-to-peak of the sustained cycle (hunting), else NaN [m]."""
    period: float = math.nan
    steady_state_error: float = math.nan
    """``r - x_end`` of a settled run [m] (NaN otherwise)."""
    settling_time: float = math.nan
    """Last time ``|x - x_end| > settling band`` of a settled run [s]."""
    duration: float = 0.0
    """Simulated time of the deciding run [s]."""
    slowest_period: float = math.nan
    reason: str = ""
    final_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = field(
        default=None, repr=False, compare=False)
    """Plant and PID state at the end of the run (a ``start`` that continues it)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {k: v for k, v in asdict(self).items() if k != "final_state"}


def _cycles(t: NDArray[np.float64], x: NDArray[np.float64], r: float, tol: float
            ) -> list[tuple[float, float, float]]:
    """Complete cycles (start time, period, half peak-to-peak) between upward crossings of
    ``r + tol`` that went below ``r - tol`` in between (hysteresis: creep is not a cycle)."""
    out: list[tuple[float, float, float]] = []
    armed = False
    start = -1
    for k in range(1, x.size):
        if x[k] < r - tol:
            armed = True
        elif armed and x[k] >= r + tol and x[k - 1] < r + tol:
            if start >= 0:
                seg = x[start:k + 1]
                out.append((float(t[start]), float(t[k] - t[start]),
                            0.5 * float(seg.max() - seg.min())))
            start = k
            armed = False
    return out


def evaluate(scenario: Scenario, *, tol: float | None = None, periods: float = 5.0,
             max_duration: float = 4000.0, slow_period: float | None = None,
             start: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
             ) -> Evaluation:
    """Run the loop long enough to say whether it hunts (see the module doc).

    Parameters
    ----------
    scenario : Scenario
        Mass/PID scenario (any PID features; the sampled loop runs :class:`lc_pid.pid.Pid`).
    tol : float, optional
        Position tolerance [m]; default 1e-3 of the step ``|r - x0|`` (1e-3 m without a step).
    periods : float
        The decision window, in periods of the slowest possible cycle (default 5).
    max_duration : float
        Longest run [s]; beyond it the case is ``undecided``.
    slow_period : float, optional
        ``T_slow`` if known (default :func:`slowest_period`).
    start : (plant state, PID state), optional
        Start there instead of the scenario's initial state (:func:`lc_monitor.simulate.simulate`).

    Returns
    -------
    Evaluation

    Raises
    ------
    ValueError
        On a textbook LTI scenario, or non-positive ``tol``, ``periods`` or ``max_duration``.
    """
    if scenario.linear_plant is not None or scenario.nonlinearity is not None:
        raise ValueError(f"scenario {scenario.name!r} is a textbook LTI case without a mass/PID "
                         "loop: nothing to tune")
    step = abs(scenario.setpoint - scenario.x0)
    tol = (1e-3 * step if step > 0 else 1e-3) if tol is None else float(tol)
    for name, val in (("tol", tol), ("periods", periods), ("max_duration", max_duration)):
        if not (math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be finite and > 0, got {name}={val!r}")
    t_slow = slowest_period(scenario) if slow_period is None else float(slow_period)
    duration = min(max(scenario.duration, 2.0 * periods * t_slow), max_duration)
    r = scenario.setpoint
    g = scenario.gains
    band = SETTLING_BAND * step if step > 0 else tol
    while True:
        try:
            run = simulate(scenario, duration, start=start)
        except ValueError as err:
            return Evaluation("diverged", duration=duration, slowest_period=t_slow,
                              reason=str(err))
        t, x = run.t, run.x
        half = t >= 0.5 * duration
        tail = x[half]
        x_end = float(x[-1])
        e_end = r - x_end
        quiet = float(np.max(np.abs(tail - x_end))) <= tol
        final = (abs(e_end) <= tol or g.i == 0.0
                 or abs(e_end) < g.integrator_dead_band)
        if quiet and final:
            out = np.nonzero(np.abs(x - x_end) > band)[0]
            ts = float(t[out[-1] + 1]) if out.size else 0.0
            return Evaluation("settled", steady_state_error=e_end, settling_time=ts,
                              duration=duration, slowest_period=t_slow,
                              final_state=run.final_state)
        cyc = [c for c in _cycles(t, x, r, tol) if c[0] >= 0.5 * duration]
        if len(cyc) >= 2:
            a0, a1 = cyc[-2][2], cyc[-1][2]
            if a1 > tol and abs(a1 - a0) <= SUSTAINED * a1:
                return Evaluation("hunting", amplitude=a1, period=cyc[-1][1], duration=duration,
                                  slowest_period=t_slow, final_state=run.final_state)
        if duration >= max_duration:
            why = (f"stuck at |e| = {abs(e_end):.3g} > tol with the integrator winding" if quiet
                   else "no sustained cycle and not settled (decaying or irregular)")
            return Evaluation("undecided", duration=duration, slowest_period=t_slow,
                              reason=f"{why} after {duration:.4g} s (max_duration)",
                              final_state=run.final_state)
        duration = min(2.0 * duration, max_duration)


def orbit_verdict(scenario: Scenario, horizon: float) -> dict[str, Any]:
    """:func:`lc_monitor.orbit.find_orbit` of the continuous loop: is there a stable orbit?"""
    from lc_monitor.orbit import find_orbit

    orb = find_orbit(scenario, waveform_points=0, start_time=horizon, tol=1e-7)
    return {"found": orb.found, "stable_orbit": bool(orb.found and orb.stable),
            "reason": orb.reason, "period": orb.period, "amplitude": orb.amplitude,
            "max_abs_multiplier": orb.max_multiplier if orb.multipliers else None}


@dataclass(frozen=True)
class Assessment:
    """The verdict on one loop from every check (see :func:`assess`)."""

    status: Status
    amplitude: float
    """The hunting amplitude (a sampled run's, else the orbit's) [m]; NaN when none."""
    period: float
    steady_state_error: float
    """Of the run from rest (the step), when it settles [m]."""
    settling_time: float
    from_rest: Evaluation
    switched: Evaluation | None
    """The run that switches these gains on while the original loop hunts."""
    orbit: dict[str, Any] | None
    """:func:`orbit_verdict`."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"status": self.status, "amplitude": self.amplitude, "period": self.period,
                "steady_state_error": self.steady_state_error,
                "settling_time": self.settling_time, "from_rest": self.from_rest.to_dict(),
                "switched_on_while_hunting": None if self.switched is None
                else self.switched.to_dict(), "orbit": self.orbit}


def assess(scenario: Scenario, *, hunting_start: tuple[NDArray[np.float64],
           NDArray[np.float64]] | None = None, tol: float | None = None,
           periods: float = 5.0, max_duration: float = 4000.0) -> Assessment:
    """Does the loop hunt? Every check must agree that it does not.

    A stable orbit of the continuous loop (:func:`orbit_verdict`) means hunting, whatever a
    run from rest shows (the cycle may coexist with a settling
    transient). Otherwise two sampled runs (:func:`evaluate`) decide: from rest, and switched
    on while the original loop hunts (``hunting_start``; the state on its cycle). ``settled``
    only if every one settles; ``hunting`` if one hunts; else ``diverged`` / ``undecided``.
    """
    t_slow = slowest_period(scenario)
    orbit = orbit_verdict(scenario, max(scenario.duration, 2.0 * periods * t_slow))
    kw = dict(tol=tol, periods=periods, max_duration=max_duration, slow_period=t_slow)
    if orbit is not None and orbit["stable_orbit"]:
        rest = Evaluation("hunting", amplitude=orbit["amplitude"], period=orbit["period"],
                          slowest_period=t_slow, reason="stable periodic orbit (not run)")
        return Assessment("hunting", orbit["amplitude"], orbit["period"], math.nan, math.nan,
                          rest, None, orbit)
    rest = evaluate(scenario, **kw)
    switched = None if hunting_start is None else evaluate(scenario, start=hunting_start, **kw)
    runs = [rest] + ([switched] if switched is not None else [])
    statuses = {r.status for r in runs}
    status: Status
    for status in ("hunting", "diverged", "undecided", "settled"):  # type: ignore[assignment]
        if status in statuses:
            break
    hunt = next((r for r in runs if r.status == "hunting"), None)
    return Assessment(status, hunt.amplitude if hunt else math.nan,
                      hunt.period if hunt else math.nan,
                      rest.steady_state_error if rest.status == "settled" else math.nan,
                      rest.settling_time if rest.status == "settled" else math.nan,
                      rest, switched, orbit)


# ------------------------------------------------------------------------------ the search
def _directions() -> list[NDArray[np.float64]]:
    dirs = []
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            for c in (-1, 0, 1):
                if (a, b, c) != (0, 0, 0):
                    v = np.array([a, b, c], dtype=float)
                    dirs.append(v / np.linalg.norm(v))
    scale = np.array([2.0, 3.0, 1.0]) / math.sqrt(14.0)  # (p k^2, i k^3, d k): same shape of L
    return [*dirs, scale, -scale]


@dataclass(frozen=True)
class Ray:
    """One search direction's outcome."""

    direction: tuple[float, float, float]
    s_max: float
    """Farthest log-distance along it with the kept property within tolerance."""
    boundary: float = math.nan
    """Nearest log-distance found where the loop settles (NaN: none)."""
    evaluations: int = 0


@dataclass(frozen=True)
class TuneResult:
    """The original loop, the nearest hunting-free gains, and how they were found."""

    keep: str
    tolerance: float
    original: Evaluation
    original_gains: tuple[float, float, float]
    kept_before: float
    found: bool
    gains: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    distance: float = math.nan
    kept_after: float = math.nan
    tuned: Assessment | None = None
    """The confirming checks (long runs of ``confirm_periods``, the orbit search)."""
    rays: tuple[Ray, ...] = ()
    evaluations: int = 0
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        p, i, d = self.gains
        return {
            "keep": self.keep, "tolerance": self.tolerance,
            "metric": "euclidean distance of ln(p, i, d)",
            "original": {"gains": dict(zip("pid", self.original_gains, strict=True)),
                         **self.original.to_dict(), "kept_property": self.kept_before},
            "found": self.found, "reason": self.reason,
            "tuned": None if not self.found else {
                "gains": {"p": p, "i": i, "d": d}, "distance": self.distance,
                "kept_property": self.kept_after,
                "kept_relative_change": self.kept_after / self.kept_before - 1.0,
                "checks": self.tuned.to_dict() if self.tuned else None},
            "rays": [asdict(r) for r in self.rays], "evaluations": self.evaluations,
        }


def tune(scenario: Scenario, *, keep: Keep = "phase-margin", tolerance: float = 0.1,
         max_factor: float = 30.0, bisections: int = 6, tol: float | None = None,
         periods: float = 5.0, confirm_periods: float = 10.0, max_duration: float = 4000.0,
         directions: Sequence[Sequence[float]] | None = None,
         progress: Callable[[str], None] | None = None) -> TuneResult:
    """The nearest gain set (log-gain distance) without hunting that keeps ``keep``.

    Parameters
    ----------
    scenario : Scenario
        A hunting mass/PID loop with ``p, i, d > 0``.
    keep : {"crossover", "phase-margin", "settling"}
    tolerance : float
        Relative change of the kept property allowed (default 0.1).
    max_factor : float
        Largest factor on the gains considered: rays end at ``ln(max_factor)``.
    bisections : int
        Bisection steps on each ray that crosses the boundary.
    tol, periods, max_duration
        As in :func:`evaluate` (the search's runs).
    confirm_periods : float
        The confirming run's window, in slowest periods (default 10).
    directions : sequence of 3-vectors, optional
        Search directions in ``ln(p, i, d)`` (default the module doc's 28).
    progress : callable, optional
        Called with a one-line status after each run.

    Returns
    -------
    TuneResult

    Raises
    ------
    ValueError
        On bad options, a textbook LTI scenario, or gains that are not all > 0.
    """
    if keep not in KEEP_PROPERTIES:
        raise ValueError(f"keep must be one of {', '.join(KEEP_PROPERTIES)}, got keep={keep!r}")
    if not (math.isfinite(tolerance) and 0 < tolerance < 1):
        raise ValueError(f"tolerance must be in (0, 1), got tolerance={tolerance!r}")
    if not (math.isfinite(max_factor) and max_factor > 1):
        raise ValueError(f"max_factor must be > 1, got max_factor={max_factor!r}")
    if scenario.linear_plant is not None or scenario.nonlinearity is not None:
        raise ValueError(f"scenario {scenario.name!r} is a textbook LTI case without a mass/PID "
                         "loop: nothing to tune")
    g0 = np.array(_pid(scenario))
    if np.any(g0 <= 0):
        raise ValueError(f"tune needs p, i, d > 0, got p={g0[0]}, i={g0[1]}, d={g0[2]}")
    k0 = linear_property(scenario, keep)
    if not math.isfinite(k0):
        raise ValueError(f"the linear loop of {scenario.name} has no {keep} (unstable loop?)")
    count = [0]

    hunting_start = None

    def run(s: float, u: NDArray[np.float64], window: float = periods) -> Assessment:
        p, i, d = g0 * np.exp(s * u)
        ev = assess(with_gains(scenario, p=float(p), i=float(i), d=float(d)), tol=tol,
                    periods=window, max_duration=max_duration, hunting_start=hunting_start)
        count[0] += 1
        if progress is not None:
            progress(f"tune: run {count[0]}: p={p:.4g} i={i:.4g} d={d:.4g}: {ev.status}")
        return ev

    original = evaluate(scenario, tol=tol, periods=periods, max_duration=max_duration)
    count[0] += 1
    base = dict(keep=keep, tolerance=tolerance, original=original,
                original_gains=tuple(float(v) for v in g0), kept_before=k0)
    if original.status != "hunting":
        return TuneResult(**base, found=False, evaluations=count[0],
                          reason=f"the loop does not hunt ({original.status}: nothing to tune)")
    hunting_start = original.final_state
    s_top = math.log(max_factor)
    grid = np.linspace(0.0, s_top, 121)[1:]
    dirs = [np.asarray(u, dtype=float) / np.linalg.norm(u)
            for u in (directions if directions is not None else _directions())]
    spans = []
    for u in dirs:
        s_k = 0.0
        for s in grid:
            k = linear_property(scenario, keep, g0 * np.exp(s * u))
            if not (math.isfinite(k) and abs(k / k0 - 1.0) <= tolerance):
                break
            s_k = float(s)
        spans.append((s_k, u))
    spans.sort(key=lambda su: su[0])
    best = math.inf
    best_u: NDArray[np.float64] | None = None
    rays: list[Ray] = []
    for s_k, u in spans:
        hi = min(s_k, best)
        n0 = count[0]
        if hi <= 0.0 or run(hi, u).status != "settled":
            rays.append(Ray(tuple(float(c) for c in u), s_k, evaluations=count[0] - n0))
            continue
        lo = 0.0  # hunts (the original loop)
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            if run(mid, u).status == "settled":
                hi = mid
            else:
                lo = mid
        rays.append(Ray(tuple(float(c) for c in u), s_k, hi, count[0] - n0))
        if hi < best:
            best, best_u = hi, u
    if best_u is None:
        return TuneResult(**base, found=False, rays=tuple(rays), evaluations=count[0],
                          reason=f"no gain set within a factor {max_factor:g} along the "
                          f"{len(dirs)} search directions removes the hunting while keeping "
                          f"the {keep} within {tolerance:.0%}")
    gains = g0 * np.exp(best * best_u)
    tuned_sc = with_gains(scenario, p=float(gains[0]), i=float(gains[1]), d=float(gains[2]))
    confirm = run(best, best_u, confirm_periods)
    ok = confirm.status == "settled"
    return TuneResult(**base, found=ok, gains=tuple(float(v) for v in gains),
                      distance=float(best), kept_after=linear_property(tuned_sc, keep),
                      tuned=confirm, rays=tuple(rays), evaluations=count[0],
                      reason="" if ok else f"the confirming check of the nearest settled gains "
                      f"says {confirm.status}")


# ------------------------------------------------------------------------------ the remedies
@dataclass(frozen=True)
class Remedy:
    """One classic remedy on the original loop and what it costs."""

    remedy: str
    parameter: str
    evaluation: Assessment
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"remedy": self.remedy, "parameter": self.parameter, "note": self.note,
                **self.evaluation.to_dict()}


def max_negative_slope(scenario: Scenario) -> float:
    """``max(-dF_ss/dv)`` of the sliding friction curve over ``v > 0`` [N s/m] (0: none)."""
    model = scenario.make_friction()
    v = np.geomspace(1e-7, 1e2, 4000)
    f = np.asarray(model.steady_state_force(v), dtype=float)
    slope = np.diff(f) / np.diff(v)
    return float(max(0.0, -slope.min()))


def remedies(scenario: Scenario, original: Evaluation, *, tol: float | None = None,
             periods: float = 5.0, max_duration: float = 4000.0,
             only: Sequence[str] | None = None,
             progress: Callable[[str], None] | None = None) -> list[Remedy]:
    """The classic remedies on the scenario's loop, each judged by :func:`assess`.

    ``original`` is the original loop's :func:`evaluate` (its amplitude sizes the dead band, its
    final state is where the remedies are switched on while hunting).

    Parameters chosen (the issue leaves them open): ``i / 4`` and ``i = 0``; ``d`` = 1.2 x the
    steepest negative slope of the sliding friction curve (viscous damping that outweighs the
    Stribeck dip), at least ``2 d``, at most ``0.8 x 2 m / T`` (the sampled loop's limit);
    integrator dead band ``b`` = the hunting amplitude ``A``, and ``2 A``;
    anti-windup (both control_toolbox strategies) with ``|u| <= 1.5 F_s``; Coulomb feed-forward
    ``F_c sign(v)`` with exact, -20 % and +20 % ``F_c``, velocity dead zone ``v_s / 10`` (or
    1e-4) so it is off while stuck. ``only`` picks some of them by name (default all).

    Raises
    ------
    ValueError
        If ``only`` names an unknown remedy.
    """
    from lc_monitor.stickslip import stick_slip_levels

    g = scenario.gains
    hunting_amplitude = original.amplitude if original.status == "hunting" else tol or 1e-3
    fs, fc = stick_slip_levels(scenario)
    vs = float(scenario.make_friction().params.get("v_s", 1e-3))
    slope = max_negative_slope(scenario)
    # The sampled derivative on measured velocity is stable for d T / m < 2: stay below it.
    d_limit = 1.6 * scenario.mass / scenario.control_period
    d_new = min(max(1.2 * slope, 2.0 * g.d), d_limit)
    capped = d_new == d_limit
    cases: list[tuple[str, str, dict[str, Any], str]] = [
        ("less integral action", f"i = {g.i / 4:.4g} (i / 4)", {"i": g.i / 4}, ""),
        ("no integral action", "i = 0", {"i": 0.0},
         f"error band |e| <= F_s/p = {fs / g.p:.4g}" if g.p > 0 else ""),
        ("more damping", f"d = {d_new:.4g}", {"d": d_new},
         f"1.2 x the steepest Stribeck slope {slope:.4g} (at least 2 d)"
         + (f", capped at 0.8 x the sampling limit 2 m/T = {2 * d_limit / 1.6:.4g}"
            if capped else "")),
        ("integrator dead band", f"b = {hunting_amplitude:.4g}",
         {"integrator_dead_band": hunting_amplitude}, "b = the hunting amplitude A"),
        ("integrator dead band, wider", f"b = {2 * hunting_amplitude:.4g}",
         {"integrator_dead_band": 2 * hunting_amplitude}, "b = 2 A"),
    ]
    for strat in ("back_calculation", "conditional_integration"):
        cases.append((f"anti-windup {strat}", f"|u| <= {1.5 * fs:.4g}",
                      {"antiwindup_strategy": strat, "u_clamp_min": -1.5 * fs,
                       "u_clamp_max": 1.5 * fs}, "acts only while the command saturates"))
    for err in (0.0, -0.2, 0.2):
        ff = fc * (1.0 + err)
        cases.append((f"Coulomb feed-forward {'exact' if err == 0 else f'{err:+.0%}'}",
                      f"F_c_hat = {ff:.4g}, |v| > {vs / 10:.3g}",
                      {"friction_feedforward": ff, "feedforward_velocity_dead_zone": vs / 10},
                      "u_ff = F_c_hat sign(v)"))
    if only is not None:
        unknown = set(only) - {c[0] for c in cases}
        if unknown:
            raise ValueError(f"only must name remedies of {[c[0] for c in cases]}, got "
                             f"{sorted(unknown)}")
        cases = [c for c in cases if c[0] in only]
    out = []
    for name, par, kw, note in cases:
        ev = assess(with_gains(scenario, **kw), tol=tol, periods=periods,
                    max_duration=max_duration, hunting_start=original.final_state)
        if progress is not None:
            progress(f"remedy {name}: {ev.status}")
        why = "; ".join(r.reason for r in (ev.from_rest, ev.switched)
                        if r is not None and r.reason and r.status != "hunting")
        out.append(Remedy(name, par, ev, "; ".join(t for t in (note, why) if t)))
    return out
