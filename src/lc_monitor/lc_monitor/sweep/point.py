"""One point of a gain map: hunting or not, and the numbers a control engineer reads off it.

Methods (``MapSettings.method``)
--------------------------------
* ``orbit``: :func:`lc_monitor.orbit.find_orbit` with ``lcsim orbit``'s defaults (so a point's
  amplitude is what ``lcsim orbit`` prints for it); when that search gives up for a reason other
  than the loop settling (a period longer than the scenario's duration), once more over the
  map's ``horizon``. A stable orbit is hunting (amplitude = half peak-to-peak, period, max
  ``|mu|`` of its Floquet multipliers).
* ``stickslip``: :func:`lc_monitor.stickslip.stick_slip_cycle`; a stable fixed point is hunting
  (``max_abs_multiplier`` is ``|P'(y*)|`` of the 1-D cycle map). Fast, approximate.
* ``simulate``: the sampled lock-step loop of :mod:`lc_monitor.simulate` (same step order), run in
  chunks into the incremental :class:`lc_monitor.measure.LimitCycleDetector`; hunting once it
  reports a cycle sustained over ``cycles`` completed cycles.

When a method finds no (stable) cycle, "no hunting" is not concluded from that: the loop is then
run from the scenario's initial state (the continuous loop of :mod:`lc_monitor.orbit` for
``orbit`` and ``stickslip``, the sampled loop for ``simulate``) until it **settles** or the
``horizon`` ends. Settled means the position stayed within ``tol`` of its final value (``tol =
settle_tolerance * |r - x0|``, or ``settle_tolerance`` itself when the loop starts at its
setpoint) for ``hold`` seconds, and, with integral action, for at least ``2 F_s / (i tol)``: a
mass stuck at an error ``|e| >= tol`` has its command ramped by at least ``i tol`` per second and
breaks away within that time (the applied force changes by at most ``2 F_s``), so a stick-slip
cycle that sticks at or outside ``tol`` from the setpoint would have moved on, and a loop still
creeping towards its setpoint is not taken as settled early. Without integral action a stuck
loop stays stuck (its command is constant), so its settled state, steady-state error included,
is exact. Otherwise the point is ``undecided`` (never "no"):
hunting periods grow like ``1/i`` (80 s at ``i = 1`` in canudas1995), so a short run proves
nothing. A loop whose state becomes non-finite, or whose position goes farther than 100 times
the step ``|r - x0|`` (at least ``tol``) from the setpoint, is ``diverged`` (an oscillation that
grows without bound: above the linear stability limit ``i > p d / m`` the friction holds a
bounded cycle only for a while).

What "settled" cannot see: a cycle smaller than ``tol`` whose period is longer than the
method's reach (the orbit's ``horizon``) stays inside the band. With ``orbit``, a settled run
is therefore checked against the stick-slip map (no limit in period): when it predicts a stable
cycle smaller than ``tol`` the point is ``undecided``, with both reasons (canudas1995 at
``F_s/F_c = 1.01``: 1.3 mm, 752 s). A larger predicted cycle does not overrule the run, which
would have shown it (the map neglects pre-slide damping and can predict a cycle where the loop
settles: paper-lugre at d = 26). ``stickslip`` calls its own stable cycle hunting.

The settling time is the last time the position was farther than ``tol`` from its final value
(0 if never); the steady-state error is ``r - x`` at the end of the settled run (exact without
integral action; with it, what is left when the run stops, within ``tol`` of the limit).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from lc_monitor.scenario import Scenario

__all__ = ["METHODS", "RESULT_FIELDS", "STATUSES", "MapSettings", "evaluate_point", "warm"]

METHODS: tuple[str, ...] = ("orbit", "stickslip", "simulate")
STATUSES: tuple[str, ...] = ("hunting", "settled", "undecided", "diverged")
RESULT_FIELDS: tuple[str, ...] = (
    "status", "hunting", "amplitude", "period", "max_abs_multiplier", "steady_state_error",
    "settling_time", "reason", "wall_time",
)
"""What :func:`evaluate_point` returns, in table order."""

_SETTLES = "no sustained oscillation"  # find_orbit's reason when its start-up run settles
_DIVERGE = 100.0  # an excursion this many steps from the setpoint is instability, not hunting
_CHUNK = 20.0  # s of simulated time per settle-check chunk (bounded memory)
_RECORD = 0.01  # s between the recorded positions of the continuous loop's settle check


@dataclass(frozen=True)
class MapSettings:
    """How every point of a map is judged (part of each point's cache key)."""

    method: Literal["orbit", "stickslip", "simulate"] = "orbit"
    horizon: float | None = None
    """Longest settle run, s (default ``10 x`` the scenario's ``lcsim.duration``)."""
    settle_tolerance: float = 0.02
    """Band half-width as a fraction of the step ``|r - x0|`` (2 %: the classic settling band)."""
    hold: float = 10.0
    """Shortest time inside the band that counts as settled, s."""
    cycles: int = 5
    """``simulate``: completed cycles the detector must have sustained to call it hunting."""
    orbit_tol: float = 1e-9
    """``orbit``: Newton's target (``lcsim orbit``'s default)."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        for name in ("settle_tolerance", "hold", "orbit_tol"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0, got {name}={val!r}")
        if self.horizon is not None and not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"horizon must be finite and > 0, got horizon={self.horizon!r}")
        if int(self.cycles) != self.cycles or self.cycles < 2:
            raise ValueError(f"cycles must be an integer >= 2, got cycles={self.cycles!r}")

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain data."""
        return asdict(self)


def _empty(status: str, reason: str) -> dict[str, Any]:
    out: dict[str, Any] = dict.fromkeys(RESULT_FIELDS)
    out["status"] = status
    out["hunting"] = {"hunting": True, "settled": False}.get(status)
    out["reason"] = reason
    return out


def _band(sc: Scenario, settings: MapSettings) -> float:
    step = abs(sc.setpoint - sc.x0)
    return settings.settle_tolerance * step if step > 0 else settings.settle_tolerance


def _check(sc: Scenario, settings: MapSettings) -> _Band:
    from lc_monitor.stickslip import stick_slip_levels

    fs, _ = stick_slip_levels(sc)
    return _Band(sc.setpoint, _band(sc, settings), settings.hold, sc.gains.i, fs)


class _Band:
    """Streaming settle check around the latest position.

    Keeps the samples since the position last was more than ``band`` from the latest one (at
    most ``horizon / record interval`` of them), so the settling time is exact to a sample.
    """

    def __init__(self, r: float, band: float, hold_min: float, i: float, fs: float) -> None:
        self.r, self.band, self.hold_min, self.i, self.fs = r, band, hold_min, i, fs
        self.last_out = 0.0
        self.t = 0.0
        self.x_end = math.nan
        self._t = np.empty(0)
        self._x = np.empty(0)

    def feed(self, t: np.ndarray, x: np.ndarray) -> None:
        if x.size == 0:
            return
        ts = np.concatenate((self._t, t))
        xs = np.concatenate((self._x, x))
        self.x_end = float(xs[-1])
        far = np.nonzero(np.abs(xs - self.x_end) > self.band)[0]
        if far.size:
            self.last_out = float(ts[far[-1]])
            ts, xs = ts[far[-1] + 1:], xs[far[-1] + 1:]
        self._t, self._x = ts, xs
        self.t = float(t[-1])

    @property
    def hold(self) -> float:
        """Time within the band needed: ``hold_min``, and with integral action the time in which
        a stick at ``band`` from the setpoint breaks away (``2 F_s / (i band)``)."""
        if self.i <= 0:
            return self.hold_min
        return max(self.hold_min, 2.0 * self.fs / (self.i * self.band))

    @property
    def settled(self) -> bool:
        return math.isfinite(self.x_end) and self.t - self.last_out >= self.hold


def _diverged(sc: Scenario, x: np.ndarray, band: float, t: float) -> str:
    """Why the positions show a diverging loop, or ``""``."""
    if not np.all(np.isfinite(x)):
        return f"the loop diverges (non-finite state by t = {t:.4g} s)"
    bound = _DIVERGE * max(abs(sc.setpoint - sc.x0), band)
    far = float(np.max(np.abs(sc.setpoint - x))) if x.size else 0.0
    if far > bound:
        return (f"the loop diverges (|r - x| = {far:.3g} > {bound:.3g}, 100 steps, by "
                f"t = {t:.4g} s)")
    return ""


def _settled(result: dict[str, Any], chk: _Band, note: str) -> dict[str, Any]:
    result.update(
        status="settled", hunting=False, steady_state_error=chk.r - chk.x_end,
        settling_time=chk.last_out,
        reason=f"{note}settled (no cycle larger than {chk.band:.3g}): x within {chk.band:.3g} "
        "of its final value for the last "
        f"{chk.t - chk.last_out:.4g} s (needed {chk.hold:.4g} s)",
    )
    return result


def _settle_continuous(sc: Scenario, settings: MapSettings, horizon: float,
                       result: dict[str, Any], note: str) -> dict[str, Any]:
    """Run the continuous loop from rest until it settles or the horizon ends."""
    from lc_monitor.orbit import ClosedLoop

    loop = ClosedLoop(sc)
    st = loop.initial_state()
    chk = _check(sc, settings)
    band = chk.band
    rec = max(loop.h, round(_RECORD / loop.h) * loop.h)
    chunk = max(rec, round(_CHUNK / rec) * rec)
    while st.t < horizon - 1e-9:
        t0 = st.t
        res = loop.run(st, min(chunk, horizon - t0), record_every=rec)
        x = np.asarray(res["x"])
        why = _diverged(sc, x, band, st.t)
        if why:
            result.update(status="diverged", hunting=None, reason=note + why)
            return result
        chk.feed(t0 + rec * np.arange(1, x.size + 1), x)
        if chk.settled:
            return _settled(result, chk, note)
    result.update(status="undecided", hunting=None,
                  reason=f"{note}not settled within the {horizon:.4g} s horizon "
                  f"(last moved by more than {band:.3g} at t = {chk.last_out:.4g} s)")
    return result


def _simulate(sc: Scenario, settings: MapSettings, horizon: float) -> dict[str, Any]:
    """The sampled lock-step loop (simulate.py's step order), chunk by chunk."""
    from lc_monitor.measure import LimitCycleDetector

    result = _empty("undecided", "")
    plant = sc.make_plant()
    pid = sc.make_pid()
    det = LimitCycleDetector()
    period, period_ns = sc.control_period, sc.control_period_ns
    chk = _check(sc, settings)
    band = chk.band
    n_total = math.ceil(horizon / period)
    per_chunk = max(1, round(_CHUNK / period))
    state = plant.state
    r = sc.setpoint
    k = 0
    prev_ns = 0
    while k < n_total:
        n = min(per_chunk, n_total - k)
        ts = np.empty(n)
        xs = np.empty(n)
        for j in range(n):
            ns = (k + j) * period_ns
            dt = (ns - prev_ns) * 1e-9
            prev_ns = ns
            ts[j] = ns * 1e-9
            xs[j] = state.x
            u = pid.update(r, state.x, dt, measurement_rate=state.v)
            if not (math.isfinite(u) and math.isfinite(state.x) and math.isfinite(state.v)):
                result.update(status="diverged", hunting=None,
                              reason=f"the loop diverges (non-finite state at t = {ts[j]:.4g} s)")
                return result
            state = plant.step(u, period)
            det.update(ts[j], xs[j])
        k += n
        m = det.result()
        if m.detected and det.sustained and det.total_cycles >= settings.cycles:
            result.update(status="hunting", hunting=True, amplitude=float(m.amplitude),
                          period=float(m.period),
                          reason=f"sustained cycle ({det.total_cycles} cycles, the detector's "
                          f"last {m.cycles} agree)")
            return result
        why = _diverged(sc, xs, band, ts[-1])
        if why:
            result.update(status="diverged", hunting=None, reason=why)
            return result
        chk.feed(ts, xs)
        if chk.settled:
            return _settled(result, chk, "")
    result.update(reason=f"no sustained cycle and not settled within the {horizon:.4g} s horizon "
                  f"(last moved by more than {band:.3g} at t = {chk.last_out:.4g} s)")
    return result


def evaluate_point(scenario: Scenario, settings: MapSettings) -> dict[str, Any]:
    """Judge one loop: hunting (amplitude, period, max |mu|), settled (steady-state error,
    settling time), undecided or diverged.

    Parameters
    ----------
    scenario : Scenario
        A mass/PID loop.
    settings : MapSettings

    Returns
    -------
    dict
        :data:`RESULT_FIELDS`; numbers are None where they do not apply (``amplitude`` of a
        settled loop, ``steady_state_error`` of a hunting one).

    Raises
    ------
    ValueError
        A textbook LTI scenario (no mass/PID loop).
    """
    t0 = time.perf_counter()
    horizon = settings.horizon if settings.horizon is not None else 10.0 * scenario.duration
    if settings.method == "simulate":
        out = _simulate(scenario, settings, horizon)
    else:
        out = _cycle_or_settle(scenario, settings, horizon)
    out["wall_time"] = time.perf_counter() - t0
    return out


def _cycle_or_settle(sc: Scenario, settings: MapSettings, horizon: float) -> dict[str, Any]:
    result = _empty("undecided", "")
    if settings.method == "orbit":
        from lc_monitor.orbit import find_orbit

        orb = find_orbit(sc, tol=settings.orbit_tol, waveform_points=0)
        if not orb.found and horizon > sc.duration and not orb.reason.startswith(_SETTLES):
            # a cycle slower than lcsim orbit's search (its period over the scenario's
            # duration: small i, F_s close to F_c): search again over the map's horizon
            orb = find_orbit(sc, tol=settings.orbit_tol, waveform_points=0, start_time=horizon)
        if orb.found and orb.stable:
            result.update(status="hunting", hunting=True, amplitude=orb.amplitude,
                          period=orb.period, max_abs_multiplier=orb.max_multiplier,
                          reason="stable periodic orbit")
            return result
        note = (f"unstable orbit (max |mu| {orb.max_multiplier:.3g}); " if orb.found
                else f"no orbit ({orb.reason}); ")
    else:
        from lc_monitor.stickslip import stick_slip_cycle

        try:
            ss = stick_slip_cycle(sc)
        except ValueError as err:
            note = f"no stick-slip map ({err}); "
        else:
            if ss.found and ss.stable:
                result.update(status="hunting", hunting=True, amplitude=ss.amplitude,
                              period=ss.period, max_abs_multiplier=abs(ss.multiplier),
                              reason="stable stick-slip fixed point")
                return result
            note = (f"unstable stick-slip cycle (|P'| {abs(ss.multiplier):.3g}); " if ss.found
                    else f"no stick-slip cycle ({ss.reason}); ")
    out = _settle_continuous(sc, settings, horizon, result, note)
    # the stick-slip method's own map said no stable cycle: only the orbit's verdict is checked
    hidden = (_inside_band(sc, settings)
              if settings.method == "orbit" and out["status"] == "settled" else "")
    if hidden:
        out.update(status="undecided", hunting=None, steady_state_error=None,
                   settling_time=None, reason=f"{hidden}; {out['reason']}")
    return out


def _inside_band(sc: Scenario, settings: MapSettings) -> str:
    """Why a settled verdict cannot be trusted: the stick-slip map predicts a stable cycle
    smaller than the settle band (which a settle run cannot see), or ``""``."""
    from lc_monitor.stickslip import stick_slip_cycle

    try:
        ss = stick_slip_cycle(sc)
    except ValueError:
        return ""
    band = _band(sc, settings)
    if not (ss.found and ss.stable and ss.amplitude < band):
        return ""
    return (f"the stick-slip map predicts a stable cycle of {ss.amplitude:.3g} (period "
            f"{ss.period:.4g} s) inside the settle band {band:.3g}, which no run from rest "
            "within it can show and the orbit search did not find")


def warm() -> None:
    """Load (or compile once) the compiled kernels a point uses, so a worker's first point is
    not charged for it: numba's on-disk cache (``cache=True``) is then read, not rebuilt."""
    import importlib

    from lc_monitor.orbit import ClosedLoop, simulate_continuous
    from lc_monitor.scenario import load_scenario

    for name in ("lc_monitor.stickslip", "lc_monitor.measure"):  # scipy's imports, once
        importlib.import_module(name)
    sc = load_scenario("canudas1995")
    loop = ClosedLoop(sc)
    loop.run(loop.initial_state(), 0.01, record_every=0.001)
    simulate_continuous(sc, 0.01)
    sc.make_plant().step(0.0, sc.control_period)
