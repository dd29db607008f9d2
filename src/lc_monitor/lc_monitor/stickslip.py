"""A better-than-DF prediction of PID hunting: the stick-slip (event) map.

Why the describing function fails here
--------------------------------------
Seen from the friction element, the mass + PID loop is ``G_x(jw) = X/(-F) = jw / ((i - d w^2) +
j (p w - m w^3))``. A passive friction element has a position-input describing function
``N = (b1 + j a1)/A`` with ``a1 >= 0`` (its force-displacement loop encloses non-negative area),
so ``-1/N`` lies in the closed third quadrant, which ``G_x(jw)`` never enters for these gains:
the single-sinusoid DF finds no solution although the loop hunts. Hunting is stick-slip: the mass
is stuck while the integral term ramps the command up to the breakaway force, then slips, fast,
past the setpoint and sticks again; the position is a staircase, not a sinusoid.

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
>>> ss = stick_slip_cycle(load_scenario("canudas1995"))   # doctest: +SKIP
>>> ss.amplitude, ss.omega                                 # doctest: +SKIP
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import brentq

from friction_plant import kernels
from lc_monitor.scenario import Scenario

__all__ = [
    "DFCheck",
    "StickSlipMap",
    "StickSlipResult",
    "df_check",
    "loop_gx",
    "position_df",
    "refine_df_roots",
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
            return np.array([(expm(M * tk) @ x0)[:3] for tk in np.atleast_1d(t)]).T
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
        On a textbook LTI scenario, ``i = 0`` or ``scan < 8``.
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


# ------------------------------------------------------------------ the single-sinusoid DF check
def loop_gx(scenario: Scenario, omega: Any) -> NDArray[np.complex128]:
    """``G_x(jw) = X/(-F) = jw / ((i - d w^2) + j (p w - m w^3))`` of the mass + PID loop."""
    w = np.asarray(omega, dtype=np.float64)
    g = scenario.gains
    return 1j * w / ((g.i - g.d * w**2) + 1j * (g.p * w - scenario.mass * w**3))


@njit(cache=True)
def _drive_sine(kind, p, S, A, W, samples, periods, b1, a1):
    """Drive row ``b`` of ``S`` with ``x = A_b sin(W_b t)`` through the model's compiled kernel
    (chord velocity per step); accumulate the fundamental of the last period (O(1) memory)."""
    for b in range(A.shape[0]):
        dt = 2.0 * math.pi / W[b] / samples
        sb = S[b]
        acc_s = 0.0
        acc_c = 0.0
        for per in range(periods):
            for n in range(samples):
                th0 = 2.0 * math.pi * n / samples
                th1 = 2.0 * math.pi * (n + 1) / samples
                x1 = A[b] * math.sin(th1)
                v = (x1 - A[b] * math.sin(th0)) / dt
                f = kernels.friction_step(kind, p, sb, x1, v, dt)
                if per == periods - 1:
                    mid = 0.5 * (th0 + th1)
                    acc_s += f * math.sin(mid)
                    acc_c += f * math.cos(mid)
        b1[b] = 2.0 * acc_s / samples
        a1[b] = 2.0 * acc_c / samples


def position_df(
    model: Any, amplitude: Any, omega: Any, *, periods: int = 3, samples: int = 2048
) -> NDArray[np.complex128]:
    """Position-input DF ``N = (b1 + j a1)/A`` of a friction model (``x = A sin wt``).

    A light compiled driver for scans and plots (the reference implementation with error
    control is :func:`lc_monitor.describing.numerical_df`): every (A, w) pair is one row of a
    batch stepped through the model's kernel with ``samples`` steps per period (chord velocity),
    ``periods`` periods from the virgin state; the fundamental is taken over the last one
    (midpoint rule on the step means).

    Parameters
    ----------
    model : FrictionModel
    amplitude, omega : array_like
        Broadcast against each other; ``> 0``.

    Returns
    -------
    ndarray of complex
        ``N`` with the broadcast shape.

    Raises
    ------
    ValueError
        If an amplitude or frequency is not positive.
    """
    A, W = np.broadcast_arrays(np.asarray(amplitude, dtype=np.float64),
                               np.asarray(omega, dtype=np.float64))
    if np.any(~(A > 0)):
        raise ValueError(f"amplitude must be > 0, got amplitude={amplitude!r}")
    if np.any(~(W > 0)):
        raise ValueError(f"omega must be > 0, got omega={omega!r}")
    a, w = np.ascontiguousarray(A.ravel()), np.ascontiguousarray(W.ravel())
    S = np.ascontiguousarray(model.initial_state(batch=a.size))
    b1 = np.empty(a.size)
    a1 = np.empty(a.size)
    _drive_sine(model.kind, model.kernel_params, S, a, w, int(samples), int(periods), b1, a1)
    return ((b1 + 1j * a1) / a).reshape(A.shape)


def refine_df_roots(
    phi: Any, A: NDArray[np.float64], W: NDArray[np.float64], values: NDArray[np.complex128],
    *, max_candidates: int = 12,
) -> list[tuple[float, float, float]]:
    """Verified roots of ``phi(A, w) = 1 + G N`` from a grid scan.

    ``values[iw, iA]`` is ``phi`` on the grid; cells where both ``Re`` and ``Im`` change sign are
    candidates (a sign change alone can be a jump of ``N``, not a root), each polished by a
    least-squares solve in ``(ln A, ln w)`` and kept only if ``|phi| < 1e-8`` inside the grid.
    Returns ``[(A, w, |phi|), ...]``.
    """
    from scipy.optimize import least_squares

    def changes(f: NDArray[np.float64]) -> NDArray[np.bool_]:
        c = np.sign(f)
        return np.ptp(np.stack([c[:-1, :-1], c[1:, :-1], c[:-1, 1:], c[1:, 1:]]), axis=0) > 0

    cand = np.argwhere(changes(values.real) & changes(values.imag))[:max_candidates]
    roots: list[tuple[float, float, float]] = []
    lo = np.log([A[0], W[0]])
    hi = np.log([A[-1], W[-1]])
    for iw, ia in cand:
        u0 = np.log([math.sqrt(A[ia] * A[ia + 1]), math.sqrt(W[iw] * W[iw + 1])])

        def f(u: NDArray[np.float64]) -> NDArray[np.float64]:
            z = complex(phi(math.exp(u[0]), math.exp(u[1])))
            return np.array([z.real, z.imag])

        try:
            sol = least_squares(f, u0, bounds=(lo, hi), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        except ValueError:
            continue
        res = float(np.hypot(*sol.fun))
        if res < 1e-8:
            a, w = float(np.exp(sol.x[0])), float(np.exp(sol.x[1]))
            if not any(abs(a / r[0] - 1) < 1e-6 and abs(w / r[1] - 1) < 1e-6 for r in roots):
                roots.append((a, w, res))
    return roots


@dataclass(frozen=True)
class DFCheck:
    """Does the position-input DF of the scenario's friction predict a cycle?"""

    has_solution: bool
    roots: tuple[tuple[float, float, float], ...]
    """Verified solutions ``(A, w, |1 + G N|)``."""
    min_residual: float
    """Smallest ``|1 + G_x(jw) N(A, w)|`` on the grid."""
    at_amplitude: float
    at_omega: float
    passive: bool
    """``a1 >= 0`` everywhere on the grid (the F-x loops enclose non-negative area)."""
    g_enters_second_quadrant: bool
    reason: str


def df_check(
    scenario: Scenario,
    *,
    amplitudes: Any = None,
    omegas: Any = None,
) -> DFCheck:
    """Scan ``1 + G_x(jw) N(A, w)`` for the scenario's friction on an (A, w) grid.

    A solution is reported where both ``Re`` and ``Im`` of ``1 + G N`` change sign inside a grid
    cell. With a passive element (``a1 >= 0``, ``b1 >= 0``) ``-1/N`` lies in the second
    quadrant, which ``G_x`` enters only if ``p/m < i/d``: then no solution exists at all.
    """
    model = scenario.make_friction()
    A = np.geomspace(1e-5, 0.5, 36) if amplitudes is None else np.asarray(amplitudes, float)
    W = np.geomspace(0.05, 20.0, 24) if omegas is None else np.asarray(omegas, float)
    N = position_df(model, A[None, :], W[:, None])  # (nw, nA)
    G = loop_gx(scenario, W)[:, None]
    phi = 1.0 + G * N
    k = np.unravel_index(int(np.argmin(np.abs(phi))), phi.shape)

    def phi_at(a: float, w: float) -> complex:
        return complex(1.0 + loop_gx(scenario, w) * position_df(model, a, w))

    roots = refine_df_roots(phi_at, A, W, phi)
    has = bool(roots)
    passive = bool(np.all(N.imag >= -1e-9 * np.abs(N)))
    gq = loop_gx(scenario, np.geomspace(1e-3, 1e3, 4000))
    second = bool(np.any((gq.real < 0) & (gq.imag > 0)))
    if has:
        reason = f"DF solution(s) at (A, w) = {[(r[0], r[1]) for r in roots]}"
    elif passive and not second:
        reason = ("no intersection: the friction is passive (a1 >= 0), so -1/N lies in the "
                  "second quadrant, and G_x(jw) never enters it (p/m > i/d)")
    else:
        reason = "no intersection on the scanned grid"
    return DFCheck(has, tuple(roots), float(np.abs(phi[k])), float(A[k[1]]), float(W[k[0]]),
                   passive, second, reason)
