"""A better-than-DF prediction of PID hunting: the stick-slip (event) map.

Why the describing function fails here
--------------------------------------
Seen from the friction element, the mass + PID loop is (:func:`lc_monitor.loop.pid_loop`)
``G_x(jw) = X/(-F) = jw / ((i - d w^2) + j (p w - m w^3))``, so with ``D`` that denominator
``Re G_x = w^2 (p - m w^2)/|D|^2`` and ``Im G_x = w (i - d w^2)/|D|^2``. A passive friction
element driven in position has ``Im N >= 0`` (``a1 >= 0``: its force-displacement loop encloses
non-negative area), so ``-1/N`` lies in the closed upper half-plane: in the second quadrant where
``Re N > 0``, in the first where ``Re N < 0`` (LuGre and the paper model have such points).
``G_x(jw)`` is in the closed upper half-plane only for ``w <= sqrt(i/d)``, so ``1 + G_x N = 0``
needs ``w <= sqrt(i/d)``; and where moreover ``w < sqrt(p/m)`` (all of ``w <= sqrt(i/d)`` when
``p/m > i/d``, as in the shipped hunting scenarios), ``Re G_x > 0``, so it needs ``Re N < 0`` too,
a negative in-phase stiffness at those low frequencies. The sign argument alone does not exclude
a solution: the paper model and LuGre do have ``Re N < 0`` at a few (A, w) there, but
``|1 + G_x N|`` stays large at those points, and :func:`lc_monitor.predict.predict_scenario`
finds no solution of the single-sinusoid DF although the loop hunts (both are tested). Hunting
is stick-slip: the mass is stuck while the integral term ramps the command up to the breakaway
force, then slips, fast, past the setpoint and sticks again; the position is a staircase, not a
sinusoid.

Why not multi-harmonic balance
------------------------------
We tried it first (unknowns ``w``, the integral's mean and the harmonics of ``x`` up to K = 31, the
friction obtained by driving the model's kernel with the truncated ``x(t)``): the truncated
waveform ripples by ~1e-4 m during the stuck phase, more than the pre-slide range of the stiff
contacts (``F_s/sigma0`` = 1.5e-5 m for canudas1995), so the friction the ripple produces is
spurious and the residual is non-smooth; Newton stalled at 0.02-0.4 N for every K, even when
seeded with the exact orbit. The waveform needs a method that has the stick phase built in.

Method (the classical stick-slip analysis)
------------------------------------------
The friction is reduced to its two static levels: stiction ``F_s`` (the model's breakaway force)
and the sliding level ``F_c`` (``F_c`` parameter; ``F_s`` when there is none). With ``y = x - r``:

* **slip** (direction ``s``): ``y' = v``, ``m v' = -p y + I - d v - s F_c + f_ext``, ``I' = -i y``,
  a linear system with constant input, propagated exactly with the matrix exponential; the slip
  ends at the first ``v = 0`` (bracketed on a fine grid, then Brent);
* **stick**: ``y`` constant, the applied force ``a = -p y + I + f_ext`` ramps linearly
  (``I' = -i y``) until ``|a| = F_s`` (closed form), then the next slip starts.

The state at breakaway is fixed by ``y`` alone (``I = s F_s + p y - f_ext``), so one cycle is a
1-D map ``y -> P(y)`` (two half-cycles); a hunting cycle is a nontrivial fixed point (Brent on a
scanned bracket), stable iff ``|P'(y*)| < 1``. The amplitude is half the distance between the two
stuck positions (the extremes of ``x``); the period is the sum of the two stick and two slip
durations. No simulation is used. What it neglects: pre-slide compliance (``sigma0``, ``Z_b``),
frictional lag and the shape of the Stribeck dip (replaced by a jump ``F_s -> F_c``); the errors
against the exact orbit (:mod:`lc_monitor.orbit`) are reported, not assumed. Command clamps and
the derivative filter are not modelled (the method says so when they are set).

Example
-------
>>> from lc_monitor.scenario import load_scenario
>>> ss = stick_slip_cycle(load_scenario("paper"))
>>> ss.found, round(ss.amplitude, 4), round(ss.omega, 3)
(True, 0.0538, 0.32)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import brentq

from lc_monitor.scenario import Scenario

__all__ = [
    "MAX_SCAN_SAMPLES",
    "StickSlipMap",
    "StickSlipResult",
    "stick_slip_cycle",
    "stick_slip_levels",
]

METHOD = "stick-slip event map (static F_s/F_c friction, exact linear slip phases)"


def stick_slip_levels(scenario: Scenario) -> tuple[float, float]:
    """The static friction levels ``(F_s, F_c)`` the method uses for a scenario's model."""
    model = scenario.make_friction()
    fs = float(model.breakaway_force)
    fc = float(model.params.get("F_c", fs))
    return fs, min(fc, fs)


@dataclass(frozen=True)
class StickSlipResult:
    """Predicted hunting cycle (amplitude = half peak-to-peak of x), or why there is none."""

    scenario: str
    found: bool
    reason: str = ""
    amplitude: float = math.nan
    peak_to_peak: float = math.nan
    period: float = math.nan
    omega: float = math.nan
    stick_positions: tuple[float, float] = (math.nan, math.nan)
    stick_time: float = math.nan
    """Total stuck time per cycle, s."""
    slip_time: float = math.nan
    multiplier: float = math.nan
    """``P'(y*)`` of the 1-D cycle map."""
    stable: bool | None = None
    F_s: float = math.nan
    F_c: float = math.nan
    notes: tuple[str, ...] = ()
    wall_time: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "method": METHOD,
            "found": self.found,
            "reason": self.reason,
            "amplitude": self.amplitude,
            "peak_to_peak": self.peak_to_peak,
            "period": self.period,
            "omega": self.omega,
            "stick_positions": list(self.stick_positions),
            "stick_time": self.stick_time,
            "slip_time": self.slip_time,
            "multiplier": self.multiplier,
            "stable": self.stable,
            "F_s": self.F_s,
            "F_c": self.F_c,
            "notes": list(self.notes),
            "wall_time": self.wall_time,
        }


#: Most grid samples the slip scans of one map may evaluate (about 0.1 us each: 3e7 are about
#: 3 s). The grid step is 1/50 of the fastest time scale, so the count grows with the ratio of
#: the loop's time scales: the shipped scenarios need 1.6e5, ``pid.d = 100`` 9e6, ``pid.d =
#: 1000`` (a unit mass) 3e8.
MAX_SCAN_SAMPLES = 30_000_000


class StickSlipMap:
    """Exact stick and slip phases of the static-friction loop."""

    def __init__(self, sc: Scenario, fs: float, fc: float) -> None:
        g = sc.gains
        self.m, self.p, self.i, self.d = sc.mass, g.p, g.i, g.d
        self.fext = sc.external_force
        self.fs, self.fc = fs, fc
        m = self.m
        # slow-mode time scale for the slip grid
        self.A = np.array(
            [[0.0, 1.0, 0.0], [-self.p / m, -self.d / m, 1.0 / m], [-self.i, 0.0, 0.0]]
        )
        lam = np.abs(np.linalg.eigvals(self.A))
        fast = float(lam.max()) if lam.size else 1.0
        slow = float(lam[lam > 0].min()) if np.any(lam > 0) else 1.0
        self.dt = 0.02 / max(fast, 1e-9)
        self.t_max = 20.0 / max(slow, 1e-9)
        self.ratio = fast / slow
        self.scanned = 0
        """Grid samples the slip scans evaluated so far (at most :data:`MAX_SCAN_SAMPLES`)."""
        self._prop: dict[float, Any] = {}

    def _aug(self, s: float) -> NDArray[np.float64]:
        M = np.zeros((4, 4))
        M[:3, :3] = self.A
        M[1, 3] = (self.fext - s * self.fc) / self.m
        return M

    def _modal(self, s: float) -> tuple[Any, ...] | None:
        """Modal form ``xi(t) = xi_p + V e^{L t} V^-1 (xi_0 - xi_p)`` (None if defective)."""
        if s not in self._prop:
            b = np.array([0.0, (self.fext - s * self.fc) / self.m, 0.0])
            lam, V = np.linalg.eig(self.A)
            if np.linalg.cond(V) > 1e8:
                self._prop[s] = None
            else:
                self._prop[s] = (np.linalg.solve(self.A, -b), lam, V, np.linalg.inv(V))
        return self._prop[s]

    def trajectory(self, s: float, xi0: NDArray[np.float64], t: NDArray[np.float64]):
        """Slip states ``(y, v, I)`` (rows) at times ``t`` (columns) from ``xi0``, direction s."""
        md = self._modal(s)
        if md is None:  # repeated eigenvalues: the matrix exponential of the augmented system
            M = self._aug(s)
            x0 = np.append(xi0, 1.0)
            tt = np.atleast_1d(t)
            steps = np.diff(tt)
            if tt.size > 2 and np.all(np.abs(steps - steps[0]) <= 1e-12 * abs(tt[-1])):
                # a uniform grid (the slip scan): one exponential per step, not per point
                # (512 matrix exponentials per scan chunk took seconds)
                E = expm(M * steps[0])
                out = np.empty((tt.size, 4))
                out[0] = expm(M * tt[0]) @ x0
                for k in range(1, tt.size):
                    out[k] = E @ out[k - 1]
                return out[:, :3].T
            return np.array([(expm(M * tk) @ x0)[:3] for tk in tt]).T
        xp, lam, V, Vi = md
        c = Vi @ (xi0 - xp)
        E = np.exp(np.outer(lam, np.atleast_1d(t)))  # (3, nt)
        return (xp[:, None] + np.real(V @ (c[:, None] * E)))

    def slip(self, y: float, integ: float, s: float) -> tuple[float, float, float]:
        """Slip from rest at ``(y, I)`` in direction ``s``: returns ``(y, I, duration)`` at stop."""
        xi0 = np.array([y, 0.0, integ])
        t0 = 0.0
        n = 512
        while t0 < self.t_max:
            self.scanned += n
            if self.scanned > MAX_SCAN_SAMPLES:
                raise ValueError(
                    f"the stick-slip map is refused: its slip scans passed {MAX_SCAN_SAMPLES:.0e} "
                    f"grid samples (the loop's time scales are {self.ratio:.3g} apart; the "
                    "shipped scenarios need 1.6e+05 samples)"
                )
            t = t0 + self.dt * np.arange(1, n + 1, dtype=np.float64)
            v = self.trajectory(s, xi0, t)[1]
            bad = np.nonzero(s * v <= 0.0)[0]
            if bad.size:
                k = int(bad[0])
                a = t0 if k == 0 else float(t[k - 1])
                tau = brentq(lambda tt: float(self.trajectory(s, xi0, np.array([tt]))[1, 0]),
                             a if a > 0 else 1e-12 * self.dt, float(t[k]), xtol=1e-14, rtol=1e-13)
                end = self.trajectory(s, xi0, np.array([tau]))[:, 0]
                return float(end[0]), float(end[2]), tau
            t0 = float(t[-1])
        raise _NoStop

    def stick(self, y: float, integ: float) -> tuple[float, float, float] | None:
        """Stuck at ``y``: time until breakaway, ``I`` then, and the slip direction (None: the
        loop rests here forever, i.e. at ``y = 0`` with the force inside the stiction band)."""
        a = -self.p * y + integ + self.fext
        if abs(a) > self.fs:
            return 0.0, integ, math.copysign(1.0, a)
        rate = -self.i * y  # da/dt
        if rate == 0.0:
            return None
        s = math.copysign(1.0, rate)
        t = (s * self.fs - a) / rate
        return t, integ + rate * t, s

    def cycle(self, y0: float, s0: float) -> dict[str, float] | None:
        """Two half-cycles from breakaway at ``y0`` in direction ``s0``."""
        integ = s0 * self.fs + self.p * y0 - self.fext
        y, s = y0, s0
        stick_t = slip_t = 0.0
        stops = []
        for _ in range(2):
            y, integ, ts = self.slip(y, integ, s)
            slip_t += ts
            stops.append(y)
            st = self.stick(y, integ)
            if st is None:
                return None
            tk, integ, s = st
            stick_t += tk
        return {"y": y, "stick": stick_t, "slip": slip_t, "stop1": stops[0], "stop2": stops[1],
                "s": s}


class _NoStop(Exception):
    pass


def stick_slip_cycle(scenario: Scenario, *, scan: int = 60) -> StickSlipResult:
    """Predict the hunting cycle of a mass + PID + friction scenario by the stick-slip map.

    Parameters
    ----------
    scenario : Scenario
        A mass/PID scenario.
    scan : int
        Grid points used to bracket fixed points of the cycle map (>= 8).

    Returns
    -------
    StickSlipResult
        ``found`` False with a reason when the map has no nontrivial fixed point (the loop
        settles), e.g. for Coulomb friction (``F_s = F_c``).

    Raises
    ------
    ValueError
        On a textbook LTI scenario, ``i = 0``, an integrator dead band or a friction
        feed-forward (the map has neither), ``scan < 8``, or when the slip scans pass
        :data:`MAX_SCAN_SAMPLES` grid samples.
    """
    t0 = time.perf_counter()
    if scenario.linear_plant is not None or scenario.nonlinearity is not None:
        raise ValueError(
            f"scenario {scenario.name!r} is a textbook LTI case without a mass/PID loop"
        )
    if int(scan) != scan or scan < 8:
        raise ValueError(f"scan must be an integer >= 8, got scan={scan!r}")
    g = scenario.gains
    if g.i <= 0.0:
        raise ValueError(f"the stick-slip map needs integral action, got i={g.i!r}")
    notes = []
    if math.isfinite(g.u_clamp_min) or math.isfinite(g.u_clamp_max):
        notes.append("command clamps are not modelled")
    if g.derivative_filter_time_constant > 0:
        notes.append("the derivative filter is not modelled")
    left = [f"pid.{k}" for k in g.switching_terms]
    if left:
        # not a note: the cycle they change or remove would be reported as if they were absent
        raise ValueError(f"the stick-slip map does not model {' or '.join(left)} (the exact "
                         "orbit does)")
    fs, fc = stick_slip_levels(scenario)
    mp = StickSlipMap(scenario, fs, fc)
    # breakaway below the setpoint, slipping up (s0 = +1): y0 < 0
    y_scale = max(fs, 1e-12) / max(g.p, g.i, 1e-12)
    ys = -y_scale * np.geomspace(1e-3, 50.0, int(scan))

    def defect(y0: float) -> float:
        c = mp.cycle(y0, 1.0)
        if c is None or c["s"] != 1.0:
            return math.nan
        return c["y"] - y0

    vals = []
    for y0 in ys:
        try:
            vals.append(defect(float(y0)))
        except _NoStop:
            vals.append(math.nan)
    roots = []
    for k in range(len(ys) - 1):
        a, b = vals[k], vals[k + 1]
        if math.isfinite(a) and math.isfinite(b) and a * b < 0:
            roots.append(brentq(defect, float(ys[k]), float(ys[k + 1]), xtol=1e-14, rtol=1e-12))
    common: dict[str, Any] = {"F_s": fs, "F_c": fc, "notes": tuple(notes)}
    if not roots:
        why = (
            "the cycle map has no nontrivial fixed point: every stick-slip cycle is smaller than "
            "the one before, so the loop settles"
        )
        if fc >= fs:
            why += " (F_c = F_s: no stiction drop, the integral creeps the mass to rest)"
        return StickSlipResult(scenario.name, False, why, wall_time=time.perf_counter() - t0,
                               **common)
    # several fixed points: the largest stable one is what a simulation from rest meets
    cands = []
    for y0 in roots:
        c = mp.cycle(y0, 1.0)
        assert c is not None
        h = 1e-6 * abs(y0)
        der = (defect(y0 + h) - defect(y0 - h)) / (2 * h) + 1.0
        cands.append((y0, c, der))
    stable_c = [c for c in cands if abs(c[2]) < 1.0]
    y0, c, der = min(stable_c or cands, key=lambda c: c[0])
    lo = min(y0, c["stop2"], c["stop1"])
    hi = max(y0, c["stop1"], c["stop2"])
    period = c["stick"] + c["slip"]
    r = scenario.setpoint
    return StickSlipResult(
        scenario=scenario.name,
        found=True,
        amplitude=0.5 * (hi - lo),
        peak_to_peak=hi - lo,
        period=period,
        omega=2 * math.pi / period,
        stick_positions=(r + y0, r + c["stop1"]),
        stick_time=c["stick"],
        slip_time=c["slip"],
        multiplier=der,
        stable=bool(abs(der) < 1.0),
        wall_time=time.perf_counter() - t0,
        **common,
    )
