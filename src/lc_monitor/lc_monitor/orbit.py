"""Exact periodic orbits of the closed loop by shooting, with Floquet multipliers.

Formulation (why continuous time)
---------------------------------
The lock-step loop of :mod:`lc_monitor.simulate` samples the PID every ``T_s`` and holds the
command (ZOH). A generic sampled system of this kind has no exact periodic point: its hunting
cycle has a period that is not a multiple of ``T_s``, so the sampled map has an invariant closed
curve (a torus of the flow-plus-clock system), not a fixed point. We therefore pose the problem for
the **continuous-time closed loop**, the loop the describing-function analysis also assumes::

    m x'' = u - F_f + f_ext,      u = clip(p e + I + d D, u_min, u_max),   e = r - x,
    I' = i e (+ anti-windup),     D = -x'  (or its first-order filter, Tf D' = -x' - D),

with the friction element integrated together with the mass by the very same compiled kernels
the plant uses (:func:`friction_plant.kernels.plant_advance`, one call per substep ``h``), and the
controller evaluated at the substep midpoint (second order). This is an autonomous system, so a
hunting cycle is a genuine periodic orbit. The "long simulation" it is checked against is the same
integrator run from the scenario's initial state (:func:`simulate_continuous`); how far the
sampled ``simulate`` result lies from the orbit is reported separately (:func:`compare_sampled`).

Shooting
--------
Poincaré section: the upward crossing ``x = c`` (``c`` the mid-level of the cycle found by a short
simulation), located inside the compiled loop and linearly interpolated between substeps. The
unknowns ``q`` are the continuous state components on the section: velocity, integral term,
(derivative-filter state) and the continuous internal states of the friction element (LuGre
``z``; Dahl ``F``; GMS element forces; the paper model's force ``F`` and its reversal stack when
the crossing is in pre-slide). Discrete memory (the paper model's regime flag, direction and
stack depth) is held fixed at its value on the section; a periodic orbit must reproduce it, which
is checked. Newton iterates ``q <- q - (J - 1)^{-1} (P(q) - q)`` on the return map ``P``.

Piecewise smoothness: the paper model (reversal stack, regime flag) and the static models (stick
flag) make ``P`` only piecewise smooth. ``J`` is built by forward differences on the continuous
components with small steps (1e-6 of each component's scale); each perturbed orbit's *event
signature* (the count of discrete-state changes along it) is compared with the unperturbed one,
and a step that changes it is retried with the opposite sign and then 10x smaller, so a difference
quotient never straddles a switching surface where that can be avoided (``switch_crossed`` in the
result says when it could not).

Floquet multipliers are the eigenvalues of ``J`` at the fixed point: the nontrivial multipliers
(the trivial multiplier 1 along the flow is removed by the section). The orbit is stable iff all
of them lie inside the unit circle.

Cost (measured, bench/orbit.py)
-------------------------------
Newton starts from the stick-slip map's prediction (:mod:`lc_monitor.stickslip`), so no start-up
simulation is needed for LuGre and paper models; at ``tol = 1e-6`` a converged orbit then costs
about 6 (LuGre) to 10 (paper) integrated periods, three of them for the Jacobian that gives the
multipliers (its columns run on threads, the first one alongside each plain iteration, so on 2
cores they add one period of wall time). Hunting orbits are *strongly* attracting (sticking
collapses the state: max |mu| = 4e-4 .. 5e-2 for the shipped scenarios), so a forward simulation
from rest also settles to 1e-6 within ~4 periods: shooting is then not cheaper (ratio 0.8
against an oracle-stopped simulation, 1.0 against stopping when two cycles agree). Where the
cycle attracts slowly it is: ``canudas1995`` with ``i = 17.5`` (|mu| = 0.73) costs the
simulation 320 s of simulated time to 1e-6, the orbit 95 s (3.7x in wall time). What shooting
adds in every case is the multipliers, a residual-certified period/amplitude, and orbits a
simulation cannot reach (unstable ones).

Independent check
-----------------
The long simulation above shares the fixed-substep integrator, so it cannot see its error
(canudas1995: it agrees with the orbit to 4e-11 in period and 9e-10 in amplitude, relative, while
the orbit is off by 7.3e-7 and 1.0e-6). :func:`check_orbit` measures it two ways: the
periodic orbit of :class:`ReferenceLoop`, the loop's ODE written from the model equations in
Python and solved by ``solve_ivp`` Radau (LuGre and Dahl; the static maps, the paper model and
GMS have no smooth right-hand side), and a Richardson bound from orbits at ``h, h/2, h/4``
(every model). Measured: canudas1995 with ``i = 12``: orbit - reference period -1.578e-5 s,
bound 1.974e-5 s; amplitude +2.55e-7 m, bound 3.19e-7 m (bound / error 1.25 each, Roache's
safety factor; the bare Richardson estimate is within 0.1 % of the true error).

Example
-------
>>> from lc_monitor.scenario import load_scenario
>>> orb = find_orbit(load_scenario("paper-lugre"), waveform_points=0)
>>> round(orb.period, 4), round(orb.amplitude, 5), orb.stable
(20.807, 0.05068, True)
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from friction_plant import kernels
from lc_monitor.scenario import MAX_PERIOD_SUBSTEPS, MAX_SUBSTEPS, Scenario

__all__ = [
    "REFERENCE_MODELS",
    "ClosedLoop",
    "ContinuousRun",
    "LoopState",
    "OrbitCheck",
    "OrbitResult",
    "OverBudget",
    "ReferenceLoop",
    "ReturnMap",
    "SectionMissed",
    "check_orbit",
    "compare_sampled",
    "find_orbit",
    "set_threads",
    "simulate_continuous",
]

AMPLITUDE_CONVENTION = (
    "amplitude = half peak-to-peak of position x; peak_to_peak = full (max - min)"
)

# controller parameter vector layout (g[...])
(_G_P, _G_I, _G_D, _G_UMIN, _G_UMAX, _G_AW, _G_TT, _G_TF, _G_R, _G_FEXT, _G_M, _G_DB, _G_FF,
 _G_FFVZ) = range(14)
_AW_NONE, _AW_BACK, _AW_COND = 0.0, 1.0, 2.0
# controller state c[...]
_C_I, _C_D = 0, 1
#: Integrated periods a converged orbit typically costs (6 to 15 measured, Jacobian included):
#: the budget estimate of the search once its period is known.
EXPECTED_PERIODS = 20


@njit(cache=True)
def _command(g, x, v, integ, dfilt, ff):
    e = g[_G_R] - x
    dterm = dfilt if g[_G_TF] > 0.0 else -v
    vc = g[_G_P] * e + integ + g[_G_D] * dterm
    if ff != 0.0:  # skipped at 0: the default loop stays bit-identical
        vc += ff
    u = min(max(vc, g[_G_UMIN]), g[_G_UMAX])
    return u, vc, e


@njit(cache=True)
def _outside(a0, a1, b):
    """For ``a(s) = a0 + s (a1 - a0)`` on ``s in [0, 1]``: the measure of ``a >= b``, of
    ``a <= -b`` and the integrals of ``a`` over each (``b >= 0``)."""
    da = a1 - a0
    if da == 0.0:
        up = 1.0 if a0 >= b else 0.0
        dn = 1.0 if a0 <= -b else 0.0
        return up, dn, up * a0, dn * a0
    sb = (b - a0) / da
    sm = (-b - a0) / da
    if da > 0.0:
        u1, u2 = min(max(sb, 0.0), 1.0), 1.0
        d1, d2 = 0.0, min(max(sm, 0.0), 1.0)
    else:
        u1, u2 = 0.0, min(max(sb, 0.0), 1.0)
        d1, d2 = min(max(sm, 0.0), 1.0), 1.0
    up = u2 - u1
    dn = d2 - d1
    return up, dn, up * (a0 + da * 0.5 * (u1 + u2)), dn * (a0 + da * 0.5 * (d1 + d2))


@njit(cache=True)
def _feedforward(g, v0, v1):
    """Coulomb feed-forward ``F_c sign(v)`` outside ``|v| <= dead zone`` (lc_pid.pid.Pid),
    averaged over a substep on which ``v`` goes linearly from ``v0`` to ``v1``: the switch
    lands inside the substep, so the return map stays continuous (its Jacobian by differences
    is then meaningful) instead of jumping with the substep grid."""
    if g[_G_FF] <= 0.0:
        return 0.0
    up, dn, _, _ = _outside(v0, v1, g[_G_FFVZ])
    return g[_G_FF] * (up - dn)


@njit(cache=True)
def _banded_rate(g, e0, e1, em, u, vc):
    """The integral's mean rate over a substep with the integrator dead band ``b``: the error
    (linear from ``e0`` to ``e1``) is integrated only where ``|e| >= b`` (lc_pid.pid.Pid holds
    the integral inside the band), the switch placed inside the substep as for the
    feed-forward."""
    up, dn, iu, idn = _outside(e0, e1, g[_G_DB])
    w = up + dn
    if g[_G_AW] == _AW_BACK and g[_G_I] != 0.0:
        return g[_G_I] * (iu + idn) + w * (u - vc) / g[_G_TT]
    if g[_G_AW] == _AW_COND and u != vc and em * vc > 0.0:
        return 0.0
    return g[_G_I] * (iu + idn)


@njit(cache=True)
def _integral_rate(g, e, u, vc):
    if abs(e) < g[_G_DB]:  # integrator dead band: the integral is held (lc_pid.pid.Pid)
        return 0.0
    if g[_G_AW] == _AW_BACK and g[_G_I] != 0.0:
        return g[_G_I] * e + (u - vc) / g[_G_TT]
    if g[_G_AW] == _AW_COND and u != vc and e * vc > 0.0:
        return 0.0
    return g[_G_I] * e


@njit(cache=True)
def _discrete_code(kind, fs, v):
    # A number that changes whenever the discrete part of the state changes.
    if kind == kernels.PAPER:
        return fs[2] * 7.0 + fs[3] * 3.0 + fs[4] * 17.0
    if kind <= kernels.KARNOPP:
        return 1.0 if v == 0.0 else 0.0
    return 0.0


@njit(cache=True)
def _substep(kind, p, brk, g, fs, y, c, h):
    """One midpoint substep of the continuous closed loop; returns the applied command."""
    x = y[kernels.Y_X]
    v = y[kernels.Y_V]
    ff0 = _feedforward(g, v, v)
    u0, vc0, e0 = _command(g, x, v, c[_C_I], c[_C_D], ff0)
    a0 = (u0 + g[_G_FEXT] - y[kernels.Y_FLAST]) / g[_G_M]
    xm = x + 0.5 * h * v
    vm = v + 0.5 * h * a0
    im = c[_C_I] + 0.5 * h * _integral_rate(g, e0, u0, vc0)
    tf = g[_G_TF]
    dm = c[_C_D]
    if tf > 0.0:
        dm = c[_C_D] + (1.0 - math.exp(-0.5 * h / tf)) * (-v - c[_C_D])
    u, vc, _ = _command(g, xm, vm, im, dm, _feedforward(g, v, v + h * a0))
    kernels.plant_advance(kind, p, brk, fs, y, u, g[_G_FEXT], g[_G_M], h, 1)
    x1 = y[kernels.Y_X]
    v1 = y[kernels.Y_V]
    em = g[_G_R] - 0.5 * (x + x1)
    if g[_G_DB] > 0.0:
        c[_C_I] += h * _banded_rate(g, g[_G_R] - x, g[_G_R] - x1, em, u, vc)
    else:
        c[_C_I] += h * _integral_rate(g, em, u, vc)
    if tf > 0.0:
        c[_C_D] += (1.0 - math.exp(-h / tf)) * (-0.5 * (v + v1) - c[_C_D])
    return u


@njit(cache=True, nogil=True)  # nogil: the Jacobian's columns run on threads
def _run(kind, p, brk, g, fs, y, c, h, nmax, level, min_steps, dec, xs, fs_prev, y_prev, c_prev):
    """Integrate up to ``nmax`` substeps; stop at the first upward crossing of ``level`` after
    ``min_steps`` (``level`` NaN: never stop). Returns
    ``(steps, theta, xmax, xmin, xint, events, nrec)``: ``theta`` in (0, 1] locates the crossing
    inside the last substep (-1 if none), ``xint`` is the time integral of x, ``events`` the number
    of discrete-state changes, ``nrec`` the samples written to ``xs`` (every ``dec`` substeps).
    On a crossing, ``*_prev`` hold the state before the last substep."""
    xmax = -1e300
    xmin = 1e300
    xint = 0.0
    events = 0
    code = _discrete_code(kind, fs, y[kernels.Y_V])
    nrec = 0
    cap = xs.shape[0]
    check = not math.isnan(level)
    for k in range(nmax):
        x = y[kernels.Y_X]
        v = y[kernels.Y_V]
        near = check and x < level and (level - x) <= 2.0 * h * abs(v) + 1e-15
        if near:
            fs_prev[:] = fs
            y_prev[:] = y
            c_prev[:] = c
        _substep(kind, p, brk, g, fs, y, c, h)
        x1 = y[kernels.Y_X]
        xint += 0.5 * h * (x + x1)
        if x1 > xmax:
            xmax = x1
        if x1 < xmin:
            xmin = x1
        c1 = _discrete_code(kind, fs, y[kernels.Y_V])
        if c1 != code:
            events += 1
            code = c1
        if dec > 0 and (k + 1) % dec == 0 and nrec < cap:
            xs[nrec] = x1
            nrec += 1
        if near and k + 1 >= min_steps and x1 >= level and x1 > x:
            theta = (level - x) / (x1 - x)
            return k + 1, theta, xmax, xmin, xint, events, nrec
    return nmax, -1.0, xmax, xmin, xint, events, nrec


@njit(cache=True)
def _cycle_stats(kind, p, brk, g, fs, y, c, h, nmax, level, out_t, out_max, out_min):
    """Long run with O(1) memory per cycle: upward-crossing times of ``level`` (interpolated) and
    the max/min of x between crossings. Returns the number of crossings recorded."""
    ncap = out_t.shape[0]
    ncr = 0
    xmax = -1e300
    xmin = 1e300
    for k in range(nmax):
        x = y[kernels.Y_X]
        _substep(kind, p, brk, g, fs, y, c, h)
        x1 = y[kernels.Y_X]
        if x1 > xmax:
            xmax = x1
        if x1 < xmin:
            xmin = x1
        if x < level <= x1:
            tc = (k + (level - x) / (x1 - x)) * h
            if ncr < ncap:
                out_t[ncr] = tc
                out_max[ncr] = xmax
                out_min[ncr] = xmin
            else:
                # ring buffer: keep the most recent crossings (bounded memory)
                j = ncr % ncap
                out_t[j] = tc
                out_max[j] = xmax
                out_min[j] = xmin
            ncr += 1
            xmax = -1e300
            xmin = 1e300
    return ncr


def _refuse_unmodelled(sc: Scenario) -> None:
    """The reference ODE (solve_ivp) has no integrator dead band and no friction feed-forward,
    whose switches a variable-step solver would step across blindly: refuse them rather than
    integrate a different loop (the compiled loop and the sampled ``simulate`` have both)."""
    g = sc.gains
    if g.switching_terms:
        key = g.switching_terms[0]
        raise ValueError(f"the reference ODE does not model pid.{key}, got "
                         f"pid.{key}={getattr(g, key)!r}; use the compiled loop "
                         "(ClosedLoop, find_orbit) or the sampled simulation")


def _controller_vector(sc: Scenario) -> NDArray[np.float64]:
    g = sc.gains
    aw = {"none": _AW_NONE, "back_calculation": _AW_BACK, "conditional_integration": _AW_COND}
    tt = g.effective_tracking_time_constant if g.antiwindup_strategy == "back_calculation" else 1.0
    out = np.zeros(14)
    out[_G_P], out[_G_I], out[_G_D] = g.p, g.i, g.d
    out[_G_UMIN], out[_G_UMAX] = g.u_clamp_min, g.u_clamp_max
    out[_G_AW] = aw[g.antiwindup_strategy]
    out[_G_TT] = tt if tt > 0 else 1.0
    out[_G_TF] = g.derivative_filter_time_constant
    out[_G_R] = sc.setpoint
    out[_G_FEXT] = sc.external_force
    out[_G_M] = sc.mass
    out[_G_DB] = g.integrator_dead_band
    out[_G_FF] = g.friction_feedforward
    out[_G_FFVZ] = g.feedforward_velocity_dead_zone
    return out


@dataclass
class LoopState:
    """Full numerical state of the continuous closed loop (copied, never shared)."""

    y: NDArray[np.float64]
    fs: NDArray[np.float64]
    c: NDArray[np.float64]
    t: float = 0.0

    def copy(self) -> LoopState:
        """A deep copy."""
        return LoopState(self.y.copy(), self.fs.copy(), self.c.copy(), self.t)


class ClosedLoop:
    """The continuous-time closed loop of a scenario (mass + friction + continuous PID).

    Parameters
    ----------
    scenario : Scenario
        Mass/PID scenario (not a textbook LTI one).
    substep : float, optional
        Fixed integration step, s; default the scenario's plant substep.

    Raises
    ------
    ValueError
        If the scenario has no mass/PID loop, or ``substep`` is not positive.
    """

    def __init__(self, scenario: Scenario, substep: float | None = None) -> None:
        if scenario.linear_plant is not None or scenario.nonlinearity is not None:
            raise ValueError(
                f"scenario {scenario.name!r} is a textbook LTI case without a mass/PID loop; "
                "orbits need a friction_plant + PID scenario"
            )
        self.scenario = scenario
        self.friction = scenario.make_friction()
        self.kind = int(self.friction.kind)
        self.p = np.ascontiguousarray(self.friction.kernel_params, dtype=np.float64)
        self.breakaway = float(self.friction.breakaway_force)
        self.g = _controller_vector(scenario)
        h = scenario.plant_params().substep if substep is None else float(substep)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"substep must be finite and > 0, got substep={substep!r}")
        self.h = h
        self._xs = np.empty(0)
        self.spent = 0
        """Substeps integrated so far (all runs; at most :data:`MAX_SUBSTEPS`)."""
        self.progress: Callable[[str], None] | None = None
        """Called with a one-line status after every run (see ``stderr_lines``)."""
        self._spend = threading.Lock()  # runs come from the Jacobian's threads
        self._t0 = time.perf_counter()

    # --------------------------------------------------------------------------------------
    def initial_state(self) -> LoopState:
        """The scenario's initial state: x0, v0, virgin friction, integral 0."""
        sc = self.scenario
        y = np.zeros(kernels.Y_SIZE)
        y[kernels.Y_X] = sc.x0
        y[kernels.Y_V] = sc.v0
        fs = np.ascontiguousarray(self.friction.initial_state(x0=sc.x0), dtype=np.float64)
        c = np.zeros(2)
        c[_C_D] = -sc.v0
        return LoopState(y, fs, c)

    def probe_force(self, st: LoopState) -> float:
        """Instantaneous friction force of a state (a 1e-3 h probe step on a copy)."""
        if self.kind <= kernels.KARNOPP:
            return float(st.y[kernels.Y_FLAST])
        eps = 1e-3 * self.h
        fs = st.fs.copy()
        v = float(st.y[kernels.Y_V])
        return float(kernels.friction_step(self.kind, self.p, fs, st.y[0] + v * eps, v, eps))

    def run(
        self,
        st: LoopState,
        duration: float,
        *,
        level: float = math.nan,
        min_time: float = 0.0,
        record_every: float = 0.0,
    ) -> dict[str, Any]:
        """Advance ``st`` in place by ``duration`` or until an upward crossing of ``level``.

        Returns a dict with ``crossed`` (bool), ``state_prev`` (state before the crossing
        substep), ``theta``, ``t`` (time at the end / at the crossing), ``xmax``, ``xmin``,
        ``xint``, ``events`` and ``x`` (samples every ``record_every`` s; bounded by duration).
        """
        nmax = max(1, math.ceil(duration / self.h))
        if nmax > MAX_PERIOD_SUBSTEPS:
            raise OverBudget(f"one run of {duration:.4g} s at substep {self.h:g} s is {nmax:.3g} "
                              f"substeps (limit {MAX_PERIOD_SUBSTEPS:.3g})")
        with self._spend:
            if self.spent + nmax > MAX_SUBSTEPS:
                raise OverBudget(f"{self.spent:.3g} substeps integrated, the next run needs up "
                                  f"to {nmax:.3g} more (limit {MAX_SUBSTEPS:.3g})")
            self.spent += nmax  # reserved; what the run does not use is given back below
        dec = round(record_every / self.h) if record_every > 0 else 0
        xs = np.empty(nmax // dec + 1 if dec else 0)
        fs_prev = np.empty_like(st.fs)
        y_prev = np.empty_like(st.y)
        c_prev = np.empty_like(st.c)
        steps, theta, xmax, xmin, xint, events, nrec = _run(
            self.kind, self.p, self.breakaway, self.g, st.fs, st.y, st.c, self.h, nmax,
            float(level), int(min_time / self.h), dec, xs, fs_prev, y_prev, c_prev,
        )
        with self._spend:
            self.spent -= nmax - int(steps)
        if self.progress is not None:
            self.progress(f"orbit search: {self.spent:.3g} substeps integrated in "
                          f"{time.perf_counter() - self._t0:.0f} s (limit {MAX_SUBSTEPS:.3g})")
        t0 = st.t
        st.t = t0 + steps * self.h
        out: dict[str, Any] = {
            "crossed": theta >= 0.0,
            "theta": theta,
            "xmax": xmax,
            "xmin": xmin,
            "xint": xint,
            "events": int(events),
            "x": xs[:nrec],
            "steps": int(steps),
        }
        if theta >= 0.0:
            out["state_prev"] = LoopState(y_prev, fs_prev, c_prev, st.t - self.h)
            out["t"] = st.t - self.h + theta * self.h
        else:
            out["t"] = st.t
        return out


# ------------------------------------------------------------------------------ section layout
@dataclass(frozen=True)
class _Layout:
    """Which numbers of the loop state are the continuous section unknowns ``q``."""

    names: tuple[str, ...]
    fs_index: tuple[int, ...]      # friction-state indices of q[n_ctrl:]
    scales: NDArray[np.float64]
    n_ctrl: int                    # v, I (, D)


def _layout(loop: ClosedLoop, st: LoopState) -> _Layout:
    fp = loop.friction.params
    fb = max(loop.breakaway, 1e-9)
    v = abs(float(st.y[kernels.Y_V]))
    names = ["v", "I"]
    scales = [max(v, 1e-6), max(abs(float(st.c[_C_I])), fb)]
    if loop.g[_G_TF] > 0.0:
        names.append("D")
        scales.append(max(abs(float(st.c[_C_D])), v, 1e-6))
    idx: list[int] = []
    k = loop.kind
    if k == kernels.LUGRE:
        idx, fsc = [0], [fb / fp["sigma0"]]
        names.append("z")
    elif k == kernels.DAHL:
        idx, fsc = [1], [fb]
        names.append("F")
    elif k == kernels.GMS:
        n = loop.friction.n_state
        idx, fsc = list(range(n)), [fb] * n
        names += [f"F{i}" for i in range(n)]
    elif k == kernels.PAPER:
        n = int(st.fs[4])
        idx, fsc = [1], [fb]
        names.append("F")
        H = kernels.PAPER_HEADER
        for j in range(n):
            idx += [H + 2 * j, H + 2 * j + 1]
            fsc += [fp["Z_b"], fb]
            names += [f"z_r{j}", f"F_r{j}"]
    else:
        fsc = []
    s = np.array(scales + list(fsc), dtype=np.float64)
    return _Layout(tuple(names), tuple(idx), s, len(scales))


def _interpolate(
    prev: LoopState, after: LoopState, theta: float, level: float, paper: bool
) -> LoopState:
    """Linear interpolation of the continuous components at the crossing; discrete from after."""
    st = after.copy()
    st.y[:] = prev.y + theta * (after.y - prev.y)
    st.y[kernels.Y_X] = level
    st.c[:] = prev.c + theta * (after.c - prev.c)
    st.fs[:] = prev.fs + theta * (after.fs - prev.fs)
    if paper and np.any(prev.fs[2:5] != after.fs[2:5]):
        st.fs[:] = after.fs  # a discrete change inside the substep: take the state after it
    return st


class ReturnMap:
    """The Poincaré return map ``P`` of a loop on the section ``x = level`` (upward).

    ``P(q)`` integrates one period from the section state ``q`` (the continuous unknowns of
    :attr:`layout`, e.g. ``v, I, z`` for LuGre), with the discrete friction memory of
    ``template``; :func:`find_orbit` solves ``P(q) = q`` and :mod:`lc_monitor.continuation`
    follows that fixed point in a parameter.

    Parameters
    ----------
    loop : ClosedLoop
        The loop (its parameters fix the map).
    template : LoopState
        A state on the section: its discrete memory is held, its continuous part is ``q``.
    level : float
        Section position, m (or rad).
    t_guess : float
        Period estimate, s: a return is sought after ``0.3 t_guess`` and within
        ``4 t_guess + 10`` s (else :class:`SectionMissed`).
    """

    def __init__(self, loop: ClosedLoop, template: LoopState, level: float, t_guess: float):
        self.loop = loop
        self.template = template.copy()
        self.level = level
        self.t_guess = t_guess
        self.layout = _layout(loop, template)
        self.evaluations = 0
        self._count = threading.Lock()  # the Jacobian calls this from threads
        # Events snap to substep boundaries, so P of a model with discrete memory has jumps of
        # ~1e-7 of the scales: difference over steps much larger than that (for the paper model
        # the dominant multiplier is 0.12 / 0.076 / 0.054 / 0.050 with steps 1e-5 / 1e-4 / 1e-3 /
        # 1e-2: it settles from 1e-3 on).
        smooth = loop.kind in (kernels.LUGRE, kernels.DAHL, kernels.GMS)
        self.fd_step = 1e-6 if smooth else 1e-3

    def pack(self, st: LoopState) -> NDArray[np.float64]:
        """The section unknowns ``q`` of a loop state."""
        lay = self.layout
        q = [st.y[kernels.Y_V], st.c[_C_I]]
        if lay.n_ctrl == 3:
            q.append(st.c[_C_D])
        q += [st.fs[i] for i in lay.fs_index]
        return np.array(q, dtype=np.float64)

    def unpack(self, q: NDArray[np.float64]) -> LoopState:
        """The loop state on the section with unknowns ``q`` (discrete memory of the template)."""
        lay = self.layout
        st = self.template.copy()
        st.t = 0.0
        st.y[kernels.Y_X] = self.level
        st.y[kernels.Y_V] = q[0]
        st.c[_C_I] = q[1]
        if lay.n_ctrl == 3:
            st.c[_C_D] = q[2]
        for j, i in enumerate(lay.fs_index):
            st.fs[i] = q[lay.n_ctrl + j]
        if self.loop.kind in (kernels.PAPER, kernels.DAHL):
            st.fs[0] = self.level  # displacement-driven: previous position = current position
        # the predictor's memory is a function of the state, not an unknown
        f = self.loop.probe_force(st)
        st.y[kernels.Y_FLAST] = f
        st.y[kernels.Y_FREPORT] = f
        return st

    def __call__(self, q: NDArray[np.float64], *, record_every: float = 0.0) -> dict[str, Any]:
        """One period from the section state ``q``: the next crossing ``P(q)`` and orbit stats."""
        with self._count:
            self.evaluations += 1
        st = self.unpack(q)
        start = st.copy()
        res = self.loop.run(
            st, 4.0 * self.t_guess + 10.0, level=self.level, min_time=0.3 * self.t_guess,
            record_every=record_every,
        )
        if not res["crossed"]:
            raise SectionMissed(f"no return to the section x = {self.level:.6g} m within "
                            f"{4.0 * self.t_guess + 10.0:.3g} s")
        cross = _interpolate(res["state_prev"], st, res["theta"], self.level,
                             self.loop.kind == kernels.PAPER)
        res["q"] = self.pack(cross)
        # the last substep overshoots the section by (1 - theta) h: take it out of the integral
        over = (1.0 - res["theta"]) * self.loop.h
        res["xint"] -= over * 0.5 * (self.level + float(st.y[kernels.Y_X]))
        res["period"] = res["t"]
        res["discrete_ok"] = self._same_discrete(cross)
        res["start"] = start
        return res

    def jacobian(
        self, q: NDArray[np.float64], base: dict[str, Any]
    ) -> tuple[NDArray[np.float64], bool]:
        """Forward-difference ``dP/dq`` at ``q`` (``base`` = ``self(q)``) and whether a
        difference quotient could not avoid straddling a switching surface."""
        return _jacobian(self, q, base)

    def _same_discrete(self, st: LoopState) -> bool:
        if self.loop.kind != kernels.PAPER:
            return True
        a, b = st.fs[2:5], self.template.fs[2:5]
        return bool(np.array_equal(a, b))


class SectionMissed(Exception):
    """A return-map evaluation did not come back to the section (the message says where)."""


class OverBudget(Exception):
    """A run of the search would exceed the work budget (the message says by how much)."""


def _period_over_budget(t_guess: float, horizon: float, h: float) -> str:
    """Why a search for an orbit of period about ``t_guess`` is refused, or ``""``."""
    if t_guess > horizon:
        return (f"the predicted period {t_guess:.4g} s is longer than the {horizon:.4g} s the "
                "search integrates (orbit: lcsim.duration): a longer horizon is needed to find "
                "this orbit")
    per = (4.0 * t_guess + 10.0) / h
    if per > MAX_PERIOD_SUBSTEPS:
        return (f"refused: one period of the search (4 x {t_guess:.4g} s + 10 s at substep "
                f"{h:g} s) is {per:.3g} substeps (limit {MAX_PERIOD_SUBSTEPS:.3g})")
    if per * EXPECTED_PERIODS > MAX_SUBSTEPS:
        return (f"refused: the search is estimated at {EXPECTED_PERIODS} periods of "
                f"{per:.3g} substeps = {per * EXPECTED_PERIODS:.3g} substeps (limit "
                f"{MAX_SUBSTEPS:.3g})")
    return ""


# ---------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class OrbitResult:
    """A periodic orbit of the continuous closed loop (or why none was found).

    Amplitudes follow :data:`AMPLITUDE_CONVENTION` (``amplitude`` is half peak-to-peak).
    """

    scenario: str
    found: bool
    reason: str = ""
    period: float = math.nan
    omega: float = math.nan
    amplitude: float = math.nan
    peak_to_peak: float = math.nan
    mean: float = math.nan
    x_max: float = math.nan
    x_min: float = math.nan
    section_level: float = math.nan
    section_state: dict[str, float] = field(default_factory=dict)
    multipliers: tuple[complex, ...] = ()
    stable: bool | None = None
    iterations: int = 0
    residual: float = math.nan
    """Max over the unknowns of ``|P(q) - q| / scale`` at the returned orbit."""
    evaluations: int = 0
    """Return-map evaluations (periods integrated) by Newton and the Jacobians."""
    switch_crossed: bool = False
    substep: float = math.nan
    wall_time: float = math.nan
    start_time: float = math.nan
    """Simulated time of the short start-up simulation, s (0 when seeded by the map)."""
    start_method: str = ""
    """``"stick-slip map"`` or ``"simulation"``: where Newton started."""
    waveform_t: NDArray[np.float64] = field(default_factory=lambda: np.empty(0), repr=False)
    waveform_x: NDArray[np.float64] = field(default_factory=lambda: np.empty(0), repr=False)
    jacobian: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 0)), repr=False)
    """Return-map Jacobian ``dP/dq`` at the orbit (unknowns in :attr:`section_state` order)."""
    tol: float = math.nan
    """The Newton target the orbit was solved to."""
    section_template: LoopState | None = field(default=None, repr=False)
    """The loop state on the section (its discrete friction memory is the orbit's): with
    :attr:`section_level` and :attr:`period` it rebuilds the orbit's :class:`ReturnMap`."""
    accept_tol: float = math.nan
    """The residual up to which a stalled Newton's orbit is accepted (``found``)."""

    @property
    def converged(self) -> bool:
        """Newton reached its target: ``residual <= tol`` (an orbit can be ``found`` without it,
        accepted at ``residual <= accept_tol``)."""
        return bool(self.residual <= self.tol)

    @property
    def max_multiplier(self) -> float:
        """Largest ``|mu|`` (NaN if none)."""
        return max((abs(m) for m in self.multipliers), default=math.nan)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (multipliers as ``[re, im]`` pairs and ``abs``)."""
        return {
            "scenario": self.scenario,
            "found": self.found,
            "reason": self.reason,
            "formulation": "continuous-time closed loop (PID integrated with the plant), "
            "Poincare section x = level upward",
            "period": self.period,
            "omega": self.omega,
            "amplitude": self.amplitude,
            "peak_to_peak": self.peak_to_peak,
            "amplitude_convention": AMPLITUDE_CONVENTION,
            "mean": self.mean,
            "x_max": self.x_max,
            "x_min": self.x_min,
            "section_level": self.section_level,
            "section_state": self.section_state,
            "floquet_multipliers": [[m.real, m.imag] for m in self.multipliers],
            "floquet_abs": [abs(m) for m in self.multipliers],
            "max_abs_multiplier": self.max_multiplier if self.multipliers else None,
            "stable": self.stable,
            "iterations": self.iterations,
            "residual": self.residual,
            "tol": self.tol,
            "accept_tol": self.accept_tol,
            "converged": self.converged,
            "evaluations": self.evaluations,
            "switch_crossed": self.switch_crossed,
            "substep": self.substep,
            "start_time": self.start_time,
            "start_method": self.start_method,
            "wall_time": self.wall_time,
        }


def _cycle_from_samples(
    x: NDArray[np.float64], dt: float, ref: float
) -> tuple[float, float, float] | None:
    """Last complete cycle of samples (upward crossings of ``ref``): (period, max, min)."""
    up = np.nonzero((x[:-1] < ref) & (x[1:] >= ref))[0]
    if up.size < 3:
        return None
    a, b = up[-2], up[-1]
    seg = x[a : b + 1]
    return (b - a) * dt, float(seg.max()), float(seg.min())


def _start(loop: ClosedLoop, max_time: float) -> tuple[LoopState, float, float, float] | str:
    """Short simulation from the scenario's initial state until two successive cycles agree to
    5 %: returns (state after it, mid-level, period estimate, simulated time) or a reason."""
    st = loop.initial_state()
    ref = loop.scenario.setpoint
    chunk = max(2.0, max_time / 25.0)
    rec = 0.01
    xs: list[NDArray[np.float64]] = []
    last: tuple[float, float, float] | None = None
    while st.t < max_time:
        res = loop.run(st, min(chunk, max_time - st.t + 1e-12), record_every=rec)
        xs.append(res["x"])
        x = np.concatenate(xs)
        # bounded memory: the start-up keeps at most the last 20 000 samples
        if x.size > 20000:
            x = x[-20000:]
            xs = [x]
        cyc = _cycle_from_samples(x, rec, ref)
        if cyc is not None and cyc != last:  # a new complete cycle
            amp = 0.5 * (cyc[1] - cyc[2])
            if amp > 1e-9 and last is not None:
                amp0 = 0.5 * (last[1] - last[2])
                if abs(amp - amp0) < 0.05 * amp and abs(cyc[0] - last[0]) < 0.05 * cyc[0]:
                    return st, 0.5 * (cyc[1] + cyc[2]), cyc[0], st.t
            last = cyc
    tail = np.concatenate(xs)[-int(5.0 / rec) :] if xs else np.empty(0)
    spread = float(tail.max() - tail.min()) if tail.size else math.nan
    return (
        f"no sustained oscillation within {max_time:.4g} s of simulation of the continuous loop "
        f"(successive cycles do not repeat; x spread over the last 5 s: {spread:.3g} m): the "
        "loop settles, so there is no periodic orbit"
    )


def _seed_from_map(loop: ClosedLoop) -> tuple[LoopState, float, float] | None:
    """A section state from the stick-slip map's cycle (LuGre and paper models): the state of
    the map's upward slip where it crosses the mid-level, with the friction in steady sliding."""
    from lc_monitor.stickslip import StickSlipMap, stick_slip_cycle

    sc = loop.scenario
    if loop.kind not in (kernels.LUGRE, kernels.PAPER):
        return None
    if sc.gains.switching_terms:
        # the map's cycle is the loop's without them: a wrong period guess makes Newton's
        # return skip a crossing (measured: paper-lugre with feed-forward converged on its
        # 4.96 s cycle traversed twice)
        return None
    try:
        ss = stick_slip_cycle(sc)
    except ValueError:
        return None
    if not ss.found:
        return None
    r = sc.setpoint
    y0, y1 = ss.stick_positions[0] - r, ss.stick_positions[1] - r
    yc = 0.5 * (y0 + y1)
    mp = StickSlipMap(sc, ss.F_s, ss.F_c)
    integ0 = ss.F_s + sc.gains.p * y0 - sc.external_force
    xi0 = np.array([y0, 0.0, integ0])
    _, _, t_slip = mp.slip(y0, integ0, 1.0)
    try:
        from scipy.optimize import brentq

        tc = brentq(lambda t: float(mp.trajectory(1.0, xi0, np.array([t]))[0, 0]) - yc,
                    1e-12, t_slip)
    except ValueError:
        return None
    yv = mp.trajectory(1.0, xi0, np.array([tc]))[:, 0]
    v = float(yv[1])
    if not v > 0:
        return None
    st = loop.initial_state()
    level = r + yc
    st.y[kernels.Y_X] = level
    st.y[kernels.Y_V] = v
    st.c[_C_I] = float(yv[2])
    st.c[_C_D] = -v
    fp = loop.friction.params
    g = float(kernels.stribeck_curve(v, fp["F_c"], fp["F_s"], fp["v_s"], fp.get("delta", 2.0)))
    if loop.kind == kernels.LUGRE:
        st.fs[0] = g / fp["sigma0"]  # steady sliding: z = sgn(v) g(v) / sigma0
    else:
        st.fs[0] = level
        st.fs[1] = g  # gross sliding, no memory
        st.fs[2] = 1.0
        st.fs[3] = 1.0
        st.fs[4] = 0.0
    return st, level, ss.period


def find_orbit(
    scenario: Scenario,
    *,
    substep: float | None = None,
    tol: float = 1e-9,
    accept_tol: float = 1e-5,
    max_iterations: int = 20,
    start_time: float | None = None,
    waveform_points: int = 2000,
    seed: str = "map",
    progress: Callable[[str], None] | None = None,
) -> OrbitResult:
    """Find the periodic orbit of the scenario's continuous closed loop by shooting.

    Parameters
    ----------
    scenario : Scenario
        A mass/PID scenario.
    substep : float, optional
        Integration step, s (default the plant's substep).
    tol : float
        Target: max scaled residual ``|P(q) - q| / scale`` (default 1e-9); Newton stops there.
    accept_tol : float
        Residual up to which the orbit is accepted when Newton stalls (default 1e-5). The
        fixed-step integrator snaps events (reversals, saturation, sticking) to substep
        boundaries, so for models with discrete memory ``P`` has jumps of ~1e-7..1e-6 of the
        scales and no exact fixed point closer than that exists; period and amplitude are then
        still accurate to about the residual.
    max_iterations : int
        Newton iterations at most.
    start_time : float, optional
        Longest start-up simulation, s (default the scenario duration).
    waveform_points : int
        Samples of x over one period kept for plotting (0: none, saves one period).
    seed : {"map", "simulation"}
        Start Newton from the stick-slip map's prediction (:mod:`lc_monitor.stickslip`; LuGre and
        paper models, no start-up simulation) and fall back to a short simulation when that
        fails, or always start from the simulation.
    progress : callable, optional
        Called with a one-line status after every integrated run (the CLI rate-limits it).

    Returns
    -------
    OrbitResult
        ``found`` False with a ``reason`` when the loop settles, Newton fails, or the search is
        over the work budget once its period is known: a period longer than the start-up
        horizon, more than :data:`lc_monitor.scenario.MAX_PERIOD_SUBSTEPS` substeps per period,
        or an estimated :data:`EXPECTED_PERIODS` periods over
        :data:`lc_monitor.scenario.MAX_SUBSTEPS` (the work actually done is capped there too).

    Raises
    ------
    ValueError
        On a textbook LTI scenario, a PID integrator dead band or friction feed-forward (not
        modelled by the continuous loop), non-positive ``tol`` / ``max_iterations``, or, before any
        work, a start-up simulation (``start_time / substep``) over
        :data:`lc_monitor.scenario.MAX_SUBSTEPS` substeps or a shortest period (10 s of search)
        over :data:`lc_monitor.scenario.MAX_PERIOD_SUBSTEPS`.
    """
    if not (tol > 0.0):
        raise ValueError(f"tol must be > 0, got tol={tol!r}")
    if seed not in ("map", "simulation"):
        raise ValueError(f"seed must be 'map' or 'simulation', got seed={seed!r}")
    if int(max_iterations) < 1:
        raise ValueError(f"max_iterations must be >= 1, got max_iterations={max_iterations!r}")
    t_wall = time.perf_counter()
    loop = ClosedLoop(scenario, substep)
    loop.progress = progress
    horizon = scenario.duration if start_time is None else float(start_time)
    h = loop.h
    if horizon / h > MAX_SUBSTEPS:
        raise ValueError(f"the orbit search is refused: its start-up simulation of {horizon:g} s "
                         f"at plant.substep={h:g} s is {horizon / h:.3g} substeps (limit "
                         f"{MAX_SUBSTEPS:.3g})")
    if 10.0 / h > MAX_PERIOD_SUBSTEPS:
        raise ValueError(f"the orbit search is refused: a period of its search (at least 10 s) "
                         f"at plant.substep={h:g} s is {10.0 / h:.3g} substeps (limit "
                         f"{MAX_PERIOD_SUBSTEPS:.3g})")
    try:
        return _find_orbit(loop, scenario, tol, accept_tol, int(max_iterations), horizon,
                           waveform_points, seed, t_wall)
    except OverBudget as err:
        return OrbitResult(scenario.name, False, f"work budget exhausted: {err}", substep=loop.h,
                           wall_time=time.perf_counter() - t_wall)


def _find_orbit(loop: ClosedLoop, scenario: Scenario, tol: float, accept_tol: float,
                max_iterations: int, horizon: float, waveform_points: int, seed: str,
                t_wall: float) -> OrbitResult:
    info = None
    seeded = _seed_from_map(loop) if seed == "map" else None
    t_start = 0.0
    start_method = "stick-slip map"
    if seeded is not None:
        template, level, t_guess = seeded
        why = _period_over_budget(t_guess, horizon, loop.h)
        if why:
            return OrbitResult(scenario.name, False, f"stick-slip map seed: {why}",
                               substep=loop.h, wall_time=time.perf_counter() - t_wall)
        pmap = ReturnMap(loop, template, level, t_guess)
        try:
            q, info = _newton(pmap, pmap.pack(template), tol, max_iterations, accept_tol)
            if info["residual"] > accept_tol or not info["final"]["discrete_ok"]:
                info = None
        except SectionMissed:
            info = None
    if info is None:
        start_method = "simulation"
        started = _start(loop, horizon)
        if isinstance(started, str):
            return OrbitResult(scenario.name, False, started, substep=loop.h,
                               wall_time=time.perf_counter() - t_wall)
        st, level, t_guess, t_start = started
        why = _period_over_budget(t_guess, math.inf, loop.h)
        if why:
            return OrbitResult(scenario.name, False, f"start-up cycle: {why}",
                               substep=loop.h, wall_time=time.perf_counter() - t_wall)
        res = loop.run(st, 4.0 * t_guess + 10.0, level=level)
        if not res["crossed"]:
            return OrbitResult(scenario.name, False,
                               "the start-up cycle does not cross its mid-level",
                               substep=loop.h, wall_time=time.perf_counter() - t_wall)
        template = _interpolate(res["state_prev"], st, res["theta"], level,
                               loop.kind == kernels.PAPER)
        pmap = ReturnMap(loop, template, level, t_guess)
        try:
            q, info = _newton(pmap, pmap.pack(template), tol, max_iterations, accept_tol)
        except SectionMissed as err:
            return OrbitResult(scenario.name, False, str(err), substep=loop.h,
                               wall_time=time.perf_counter() - t_wall)
    lay = pmap.layout
    final = info["final"]
    J = info["jacobian"]
    mult = tuple(complex(m) for m in np.linalg.eigvals(J)) if J is not None else ()
    mult = tuple(sorted(mult, key=abs, reverse=True))
    period = float(final["period"])
    wx: NDArray[np.float64] = np.empty(0)
    wt: NDArray[np.float64] = np.empty(0)
    if waveform_points > 0:
        # one more period, recorded, for the waveform (plots)
        rec = period / max(10, waveform_points)
        rec = max(loop.h, round(rec / loop.h) * loop.h)
        wave = pmap(q, record_every=rec)
        wx = np.asarray(wave["x"])
        wt = rec * np.arange(1, wx.size + 1, dtype=np.float64)
    converged = info["residual"] <= accept_tol
    reason = "" if converged else (
        f"Newton did not converge (residual {info['residual']:.3g} > accept_tol="
        f"{accept_tol:g} after {info['iterations']} iterations)"
    )
    if not final["discrete_ok"]:
        converged = False
        reason = "the discrete friction state on the section does not repeat (no simple orbit)"
    amp = 0.5 * (final["xmax"] - final["xmin"])
    return OrbitResult(
        scenario=scenario.name,
        found=converged,
        reason=reason,
        period=period,
        omega=2.0 * math.pi / period,
        amplitude=amp,
        peak_to_peak=2.0 * amp,
        mean=final["xint"] / period,
        x_max=final["xmax"],
        x_min=final["xmin"],
        section_level=level,
        section_state=dict(zip(lay.names, (float(v) for v in q), strict=True)),
        multipliers=mult,
        stable=bool(all(abs(m) < 1.0 for m in mult)) if mult else None,
        iterations=info["iterations"],
        residual=info["residual"],
        evaluations=pmap.evaluations,
        switch_crossed=info["switch_crossed"],
        substep=loop.h,
        wall_time=time.perf_counter() - t_wall,
        start_time=t_start,
        start_method=start_method,
        waveform_t=wt,
        waveform_x=wx,
        jacobian=np.asarray(J, dtype=np.float64) if J is not None else np.empty((0, 0)),
        tol=float(tol),
        section_template=pmap.unpack(q),
        accept_tol=float(accept_tol),
    )


def _column(pmap: ReturnMap, q, j: int, trial: float) -> dict[str, Any]:
    dq = np.zeros(q.size)
    dq[j] = trial
    return pmap(q + dq)


def _first_step(pmap: ReturnMap, j: int) -> float:
    return float(pmap.fd_step * pmap.layout.scales[j])


_WORKERS = max(1, min(4, os.cpu_count() or 1))


def set_threads(n: int) -> None:
    """Threads a search may run its Jacobian columns on (default ``min(4, cpu_count)``; 1: none).

    A map's workers run one orbit per core already (``lc_monitor.sweep``), so they set 1: more
    threads there only contend for the same cores.

    Raises
    ------
    ValueError
        ``n`` < 1.
    """
    global _WORKERS
    if int(n) != n or n < 1:
        raise ValueError(f"threads must be an integer >= 1, got n={n!r}")
    _WORKERS = int(n)


def _jacobian(pmap: ReturnMap, q, base,
              first0: dict[str, Any] | None = None) -> tuple[NDArray[np.float64], bool]:
    """Forward-difference Jacobian of the return map at ``q`` (``first0``: column 0's first
    trial, if it was already run alongside ``P(q)``)."""
    n = q.size
    J = np.empty((n, n))
    crossed = False
    steps = [_first_step(pmap, j) for j in range(n)]
    todo = list(range(1 if first0 is not None else 0, n))
    # the first trial of every column at once (independent periods; the integrator releases the
    # GIL): on 2 cores the three columns of a LuGre loop cost two periods of wall time
    if _WORKERS > 1 and len(todo) > 1:
        with ThreadPoolExecutor(max_workers=_WORKERS) as pool:
            runs = list(pool.map(lambda j: _column(pmap, q, j, steps[j]), todo))
    else:
        runs = [_column(pmap, q, j, steps[j]) for j in todo]
    first = ([first0] if first0 is not None else []) + runs
    for j in range(n):
        ok = False
        h = steps[j]
        for k, trial in enumerate((h, -h, 0.1 * h, -0.1 * h)):
            r = first[j] if k == 0 else _column(pmap, q, j, trial)
            J[:, j] = (r["q"] - base["q"]) / trial
            if r["events"] == base["events"] and r["discrete_ok"]:
                ok = True
                break
        crossed |= not ok
    return J, crossed


def _newton(
    pmap: ReturnMap, q, tol: float, max_it: int, accept_tol: float = 0.0
) -> tuple[NDArray[np.float64], dict]:
    """Chord-Newton on ``P(q) - q``: the Jacobian is rebuilt only when convergence is slow, and
    once more at the accepted point for the Floquet multipliers."""
    scales = pmap.layout.scales
    base = pmap(q)
    resid = float(np.max(np.abs(base["q"] - q) / scales))
    it = 0
    # Hunting orbits are strongly contracting (sticking collapses the state): plain iteration
    # q <- P(q) costs one period and converges while it gains > 20x per step. The Jacobian's
    # first column at the new point runs alongside on a second core, so when that point is the
    # answer, the multipliers need one period of wall time fewer.
    col0 = None
    pool = ThreadPoolExecutor(max_workers=2) if _WORKERS > 1 else None
    try:
        while resid > tol and it < max_it:
            qn = base["q"]
            spec = pool.submit(_column, pmap, qn, 0, _first_step(pmap, 0)) if pool else None
            rn = pmap(qn)
            try:
                c0 = spec.result() if spec is not None else None
            except SectionMissed:
                c0 = None
            rn_res = float(np.max(np.abs(rn["q"] - qn) / scales))
            if rn_res > 0.05 * resid:
                if rn_res < resid:
                    q, base, resid, col0 = qn, rn, rn_res, c0
                break
            q, base, resid, col0 = qn, rn, rn_res, c0
            it += 1
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    history = [resid]
    if resid <= tol:
        J, crossed = _jacobian(pmap, q, base, col0)
        return q, {"final": base, "jacobian": J, "iterations": it, "residual": resid,
                   "switch_crossed": crossed}
    J, crossed = _jacobian(pmap, q, base)
    J_at = it
    while it < max_it and resid > tol:
        # stalled: the map's own discontinuity (fixed-step events) sets the floor
        if len(history) >= 3 and history[-1] > 0.5 * history[-3]:
            break
        # within the acceptance and converging only linearly (a finite-difference Jacobian
        # across the map's small jumps): further periods buy little accuracy
        if resid <= accept_tol and len(history) >= 2 and history[-1] > 0.3 * history[-2]:
            break
        if len(history) >= 2 and history[-1] > 0.1 * history[-2] and J_at != it:
            J, cr = _jacobian(pmap, q, base)
            crossed |= cr
            J_at = it
        it += 1
        A = J - np.eye(q.size)
        try:
            step = np.linalg.solve(A, -(base["q"] - q))
        except np.linalg.LinAlgError:
            step = np.linalg.lstsq(A, -(base["q"] - q), rcond=None)[0]
        lam = 1.0
        rn, rn_res, qn = base, math.inf, q
        for _ in range(6):  # backtracking: never accept a worse residual
            qn = q + lam * step
            try:
                rn = pmap(qn)
            except SectionMissed:
                lam *= 0.5
                continue
            rn_res = float(np.max(np.abs(rn["q"] - qn) / scales))
            if rn_res < resid or lam < 0.05:
                break
            lam *= 0.5
        if rn_res >= resid:
            break  # no progress along the Newton direction
        q, base, resid = qn, rn, rn_res
        history.append(resid)
    if J_at != it:
        J, cr = _jacobian(pmap, q, base)
        crossed |= cr
    return q, {"final": base, "jacobian": J, "iterations": it, "residual": resid,
               "switch_crossed": crossed}


# ------------------------------------------------------------------------- long simulations
@dataclass(frozen=True)
class ContinuousRun:
    """Per-cycle statistics of a long run of the continuous loop (most recent cycles)."""

    crossing_times: NDArray[np.float64]
    maxima: NDArray[np.float64]
    minima: NDArray[np.float64]
    crossings: int
    wall_time: float

    @property
    def periods(self) -> NDArray[np.float64]:
        """Durations between successive upward crossings, s."""
        return np.diff(self.crossing_times)

    @property
    def amplitudes(self) -> NDArray[np.float64]:
        """Half peak-to-peak of each complete cycle (aligned with :attr:`periods`)."""
        return 0.5 * (self.maxima[1:] - self.minima[1:])


def simulate_continuous(
    scenario: Scenario,
    duration: float,
    level: float | None = None,
    *,
    substep: float | None = None,
    keep: int = 64,
) -> ContinuousRun:
    """Run the same continuous loop as :func:`find_orbit` from the scenario's initial state.

    Parameters
    ----------
    scenario : Scenario
    duration : float
        Simulated time, s (> 0).
    level : float, optional
        Section level for the cycle statistics (default the setpoint).
    substep : float, optional
        Integration step (default the plant's).
    keep : int
        Most recent crossings kept (bounded memory).

    Returns
    -------
    ContinuousRun

    Raises
    ------
    ValueError
        If ``duration`` is not finite and positive, or ``duration / substep`` is over
        :data:`lc_monitor.scenario.MAX_PERIOD_SUBSTEPS` (one compiled run), before any work.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0, got duration={duration!r}")
    t0 = time.perf_counter()
    loop = ClosedLoop(scenario, substep)
    if duration / loop.h > MAX_PERIOD_SUBSTEPS:
        raise ValueError(f"the long simulation is refused: {duration:g} s at substep {loop.h:g} s "
                         f"is {duration / loop.h:.3g} substeps (limit {MAX_PERIOD_SUBSTEPS:.3g})")
    st = loop.initial_state()
    lvl = scenario.setpoint if level is None else float(level)
    ot, omax, omin = np.empty(keep), np.empty(keep), np.empty(keep)
    n = _cycle_stats(loop.kind, loop.p, loop.breakaway, loop.g, st.fs, st.y, st.c, loop.h,
                     math.ceil(duration / loop.h), lvl, ot, omax, omin)
    if n > keep:  # unroll the ring buffer
        j = n % keep
        ot, omax, omin = (np.roll(a, -j) for a in (ot, omax, omin))
    m = min(n, keep)
    return ContinuousRun(ot[:m].copy(), omax[:m].copy(), omin[:m].copy(), n,
                         time.perf_counter() - t0)


def compare_sampled(
    orbit: OrbitResult,
    scenario: Scenario,
    *,
    progress: Callable[[float, float], None] | None = None,
) -> dict[str, Any]:
    """Run the sampled lock-step ``simulate`` and compare its measured cycle with the orbit.

    Returns a dict with the sampled amplitude/period and their relative deviations from the
    orbit (the ZOH-sampling effect, not an error of either method). ``progress`` is passed to
    :func:`lc_monitor.simulate.simulate`.
    """
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.simulate import simulate

    sim = simulate(scenario, progress=progress)
    lc = measure_limit_cycle(sim.t, sim.x)
    out: dict[str, Any] = {
        "detected": bool(lc.detected),
        "amplitude": lc.amplitude,
        "period": lc.period,
        "omega": lc.omega,
        "mean": lc.mean,
        "duration": float(sim.t[-1]),
        "wall_time": sim.wall_time,
        "control_period": scenario.control_period,
    }
    if orbit.found and lc.detected:
        out["amplitude_rel_diff"] = lc.amplitude / orbit.amplitude - 1.0
        out["period_rel_diff"] = lc.period / orbit.period - 1.0
    return out


# --------------------------------------------------------------- independent check of an orbit
REFERENCE_MODELS = ("lugre", "dahl")
"""Friction models whose closed loop :class:`ReferenceLoop` writes as an ODE for ``solve_ivp``."""

_NO_REFERENCE = {
    "coulomb": "set-valued at v = 0 (sticking is a constraint, not an ODE)",
    "stribeck": "set-valued at v = 0 (sticking is a constraint, not an ODE)",
    "karnopp": "set-valued stick band (sticking is a constraint, not an ODE)",
    "paper": "non-local reversal memory and regime switches",
    "gms": "element stick/slip switching makes the right-hand side discontinuous in the state "
    "(Filippov sliding on each element's slip limit)",
}


class ReferenceLoop:
    """The continuous closed loop as a smooth ODE, integrated by :func:`scipy.integrate.solve_ivp`.

    Written from the model equations in Python, independently of the compiled kernels (no call to
    :mod:`friction_plant.kernels`), so that it can check :func:`find_orbit`'s fixed-substep
    integrator. State ``y = (x, v, I[, D], w)``::

        x' = v,   m v' = u + f_ext - F,   I' = i e (+ anti-windup),   (Tf D' = -v - D),
        u = clip(p e + I + d (D if Tf > 0 else -v)),   e = r - x,

    and the friction state ``w``: LuGre ``z`` with ``z' = v - sigma0 |v| z / g(v)``,
    ``F = sigma0 z + sigma1 z' + sigma2 v``, ``g(v) = F_c + (F_s - F_c) exp(-(|v|/v_s)^delta)``;
    Dahl ``F`` with ``F' = sigma0 v |1 - F sgn(v)/F_c|^a sgn(1 - F sgn(v)/F_c)``
    (``a`` = ``exponent``). Both right-hand sides are Lipschitz (Dahl for ``exponent >= 1``) with
    a kink at ``v = 0``, which the implicit Radau method with tight tolerances resolves.

    Parameters
    ----------
    scenario : Scenario
        A mass/PID scenario with a friction model in :data:`REFERENCE_MODELS`.
    method : str
        ``solve_ivp`` method (default ``"Radau"``).
    rtol : float
        Relative tolerance (default 1e-10); the absolute tolerances are ``rtol`` times the scales
        given to :meth:`return_map` / :meth:`integrate`.

    Raises
    ------
    ValueError
        If the scenario's friction model has no smooth right-hand side (static maps, the paper
        model, GMS) or ``rtol`` is not positive.
    """

    def __init__(self, scenario: Scenario, *, method: str = "Radau", rtol: float = 1e-10) -> None:
        model = scenario.friction_model
        if model not in REFERENCE_MODELS:
            why = _NO_REFERENCE.get(model, "not written as an ODE")
            raise ValueError(f"friction model {model!r} has no smooth reference ODE: {why}")
        if not (rtol > 0.0):
            raise ValueError(f"rtol must be > 0, got rtol={rtol!r}")
        self.scenario = scenario
        self.model = model
        self.method = method
        self.rtol = float(rtol)
        self.fp = dict(scenario.make_friction().params)
        _refuse_unmodelled(scenario)
        gains = scenario.gains
        self.filtered = gains.derivative_filter_time_constant > 0.0
        self.names: tuple[str, ...] = ("x", "v", "I", *(("D",) if self.filtered else ()),
                                       "z" if model == "lugre" else "F")

    @property
    def description(self) -> str:
        """``"solve_ivp <method> rtol=<rtol>"``."""
        return f"solve_ivp {self.method} rtol={self.rtol:g}"

    def friction(self, v: float, w: float) -> tuple[float, float]:
        """Friction force and the rate of the friction state ``w`` at velocity ``v``."""
        fp = self.fp
        if self.model == "lugre":
            gv = fp["F_c"] + (fp["F_s"] - fp["F_c"]) * math.exp(-((abs(v) / fp["v_s"])
                                                                  ** fp["delta"]))
            zd = v - fp["sigma0"] * abs(v) * w / gv
            return fp["sigma0"] * w + fp["sigma1"] * zd + fp["sigma2"] * v, zd
        sv = math.copysign(1.0, v) if v != 0.0 else 0.0
        s = 1.0 - w * sv / fp["F_c"]
        rate = fp["sigma0"] * v * math.copysign(abs(s) ** fp["exponent"], s)
        return w, rate

    def rhs(self, t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Right-hand side ``y'`` of the closed loop (autonomous; ``t`` unused)."""
        sc = self.scenario
        gains = sc.gains
        x, v, integ = float(y[0]), float(y[1]), float(y[2])
        dfilt = float(y[3]) if self.filtered else 0.0
        e = sc.setpoint - x
        vc = gains.p * e + integ + gains.d * (dfilt if self.filtered else -v)
        u = min(max(vc, gains.u_clamp_min), gains.u_clamp_max)
        if gains.antiwindup_strategy == "back_calculation" and gains.i != 0.0:
            di = gains.i * e + (u - vc) / gains.effective_tracking_time_constant
        elif gains.antiwindup_strategy == "conditional_integration" and u != vc and e * vc > 0.0:
            di = 0.0
        else:
            di = gains.i * e
        force, wd = self.friction(v, float(y[-1]))
        out = [v, (u + sc.external_force - force) / sc.mass, di]
        if self.filtered:
            out.append((-v - dfilt) / gains.derivative_filter_time_constant)
        out.append(wd)
        return np.array(out)

    def integrate(self, y0: ArrayLike, duration: float, scales: ArrayLike) -> Any:
        """``solve_ivp`` of the loop from ``y0`` over ``duration`` (dense output on).

        Parameters
        ----------
        y0 : array_like
            Initial state in :attr:`names` order.
        duration : float
            Simulated time, s.
        scales : array_like
            Magnitude of each state component (absolute tolerance ``rtol * scales``).

        Returns
        -------
        scipy.integrate.OdeResult
        """
        from scipy.integrate import solve_ivp

        return solve_ivp(self.rhs, (0.0, float(duration)), np.asarray(y0, dtype=np.float64),
                         method=self.method, rtol=self.rtol,
                         atol=self.rtol * np.asarray(scales, dtype=np.float64),
                         dense_output=True)

    def return_map(
        self, q: ArrayLike, level: float, t_guess: float, scales: ArrayLike
    ) -> dict[str, Any]:
        """One period from the section ``x = level`` with the other components ``q``.

        Integrates to the next upward crossing of ``level`` after ``0.3 t_guess`` (located by a
        terminal event); the extrema of ``x`` are taken at the events ``v = 0``.

        Returns
        -------
        dict
            ``q`` (the state at the return, without ``x``), ``period``, ``xmax``, ``xmin``.

        Raises
        ------
        RuntimeError
            If the solver fails or no return happens within ``3 t_guess``.
        """
        from scipy.integrate import solve_ivp

        y0 = np.concatenate(([level], np.asarray(q, dtype=np.float64)))
        atol = self.rtol * np.asarray(scales, dtype=np.float64)

        def turn(t: float, y: NDArray[np.float64]) -> float:
            return float(y[1])

        def cross(t: float, y: NDArray[np.float64]) -> float:
            return float(y[0]) - level

        cross.terminal = True  # type: ignore[attr-defined]
        cross.direction = 1.0  # type: ignore[attr-defined]
        opts: dict[str, Any] = {"method": self.method, "rtol": self.rtol, "atol": atol}
        t_min = 0.3 * t_guess
        a = solve_ivp(self.rhs, (0.0, t_min), y0, events=[turn], **opts)
        if a.status < 0:
            raise RuntimeError(f"solve_ivp failed: {a.message}")
        b = solve_ivp(self.rhs, (t_min, 3.0 * t_guess), a.y[:, -1], events=[cross, turn], **opts)
        if b.status != 1:
            raise RuntimeError(b.message if b.status < 0 else
                               f"no return to the section x = {level:.6g} m within "
                               f"{3.0 * t_guess:.3g} s")
        xs = np.concatenate(([level], a.y_events[0][:, 0], b.y_events[1][:, 0]))
        y1 = b.y_events[0][0]
        return {"q": np.asarray(y1[1:], dtype=np.float64), "period": float(b.t_events[0][0]),
                "xmax": float(xs.max()), "xmin": float(xs.min())}


@dataclass(frozen=True)
class OrbitCheck:
    """An orbit of :func:`find_orbit` checked by two methods that do not share its error.

    ``reference``: the periodic orbit of the independent ODE (:class:`ReferenceLoop`, solved by
    ``solve_ivp``) found by chord-Newton from the orbit's section state; ``period_error`` and
    ``amplitude_error`` are orbit minus reference. ``discretisation_error_*``: the substep's
    error of the orbit estimated by Richardson extrapolation from orbits at ``h, h/2, h/4`` (a
    bound with the safety factor of Roache's grid convergence index); available for every model.
    All errors are absolute, SI (s, m).
    """

    scenario: str
    friction_model: str
    substep: float
    residual: float
    """The orbit's Newton residual (scaled), for comparison."""
    period: float
    amplitude: float
    substeps: tuple[float, ...]
    periods: tuple[float, ...]
    """Orbit periods at :attr:`substeps` (the first is the checked orbit's)."""
    amplitudes: tuple[float, ...]
    order_period: float
    """Observed convergence order of the period, ``log2(|T_h - T_h/2| / |T_h/2 - T_h/4|)``."""
    order_amplitude: float
    asymptotic_period: bool
    """The periods converge monotonically with an order in [0.5, 4] (else the bound is the rough
    one, 3x the largest difference)."""
    asymptotic_amplitude: bool
    discretisation_error_period: float
    discretisation_error_amplitude: float
    reference: str | None
    """``"solve_ivp Radau rtol=1e-10"``, or None when the model has no smooth ODE."""
    reference_reason: str = ""
    reference_period: float = math.nan
    reference_amplitude: float = math.nan
    reference_section_state: dict[str, float] = field(default_factory=dict)
    reference_residual: float = math.nan
    """Scaled residual ``|P(q) - q| / scale`` of the reference orbit's last Newton iterate."""
    reference_iterations: int = 0
    reference_converged: bool | None = None
    """The reference's residual reached ``reference_tol`` (None without a reference)."""
    period_error: float = math.nan
    amplitude_error: float = math.nan
    section_state_error: dict[str, float] = field(default_factory=dict)
    bound_covers_reference: bool | None = None
    richardson_wall_time: float = math.nan
    reference_wall_time: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "compared": "orbit (fixed-substep compiled integrator) vs the periodic orbit of an "
            "independent solve_ivp ODE of the same loop; discretisation error by substep halving "
            "(Richardson, h, h/2, h/4)",
            "scenario": self.scenario,
            "friction_model": self.friction_model,
            "substep": self.substep,
            "residual": self.residual,
            "period": self.period,
            "amplitude": self.amplitude,
            "richardson": {
                "substeps": list(self.substeps),
                "periods": list(self.periods),
                "amplitudes": list(self.amplitudes),
                "order_period": self.order_period,
                "order_amplitude": self.order_amplitude,
                "asymptotic_period": self.asymptotic_period,
                "asymptotic_amplitude": self.asymptotic_amplitude,
                "discretisation_error_period": self.discretisation_error_period,
                "discretisation_error_amplitude": self.discretisation_error_amplitude,
                "wall_time": self.richardson_wall_time,
            },
            "reference": {
                "method": self.reference,
                "reason": self.reference_reason,
                "period": self.reference_period,
                "amplitude": self.reference_amplitude,
                "section_state": self.reference_section_state,
                "residual": self.reference_residual,
                "iterations": self.reference_iterations,
                "converged": self.reference_converged,
                "period_error": self.period_error,
                "amplitude_error": self.amplitude_error,
                "section_state_error": self.section_state_error,
                "bound_covers_reference": self.bound_covers_reference,
                "wall_time": self.reference_wall_time,
            },
        }


_GCI_SAFETY = 1.25  # Roache's factor for an observed order from three substeps
_GCI_ROUGH = 3.0  # ... and for data outside the asymptotic range


def _richardson(values: list[float]) -> tuple[float, float, bool]:
    """Error bound of ``values[0]`` from values at ``h, h/2, h/4``: (bound, order, asymptotic).

    ``bound = 1.25 |d1| 2^p / (2^p - 1)`` with ``d1 = q_h - q_h/2`` and the observed order ``p``
    (capped at the integrator's formal order 2, so never smaller than the p = 2 estimate); when the
    convergence is not monotone with 0.5 <= p <= 4, ``3 max(|d1|, |d2|)``.
    """
    d1 = values[0] - values[1]
    d2 = values[1] - values[2]
    if d1 == 0.0 and d2 == 0.0:
        return 0.0, math.nan, True
    order = math.log2(abs(d1) / abs(d2)) if d1 != 0.0 and d2 != 0.0 else math.nan
    if d1 * d2 > 0.0 and 0.5 <= order <= 4.0:
        p = min(order, 2.0)
        return _GCI_SAFETY * abs(d1) * 2.0**p / (2.0**p - 1.0), order, True
    return _GCI_ROUGH * max(abs(d1), abs(d2)), order, False


def _section_scales(result: OrbitResult, scenario: Scenario) -> NDArray[np.float64]:
    """Scales of the section unknowns, as :func:`find_orbit`'s Newton uses them."""
    loop = ClosedLoop(scenario, result.substep)
    st = loop.initial_state()
    ss = result.section_state
    st.y[kernels.Y_V] = ss["v"]
    st.c[_C_I] = ss["I"]
    if "D" in ss:
        st.c[_C_D] = ss["D"]
    lay = _layout(loop, st)
    if lay.names != tuple(ss):
        raise ValueError(f"section unknowns {tuple(ss)} do not match the loop's {lay.names}")
    return lay.scales


def _reference_orbit(
    result: OrbitResult, scenario: Scenario, rtol: float, tol: float, max_iterations: int
) -> dict[str, Any]:
    """Periodic orbit of :class:`ReferenceLoop` by chord-Newton from the orbit's section state.

    The chord is ``J - 1`` with ``J`` the compiled return map's Jacobian (it differs from the
    ODE's by O(h^2), so the iteration contracts by that much per step: two or three periods)."""
    ref = ReferenceLoop(scenario, rtol=rtol)
    scales = _section_scales(result, scenario)
    full_scales = np.concatenate(([max(result.amplitude, 1e-9)], scales))
    q = np.array(list(result.section_state.values()), dtype=np.float64)
    A = result.jacobian - np.eye(q.size)
    best: dict[str, Any] = {}
    for it in range(1, max_iterations + 1):
        r = ref.return_map(q, result.section_level, result.period, full_scales)
        resid = float(np.max(np.abs(r["q"] - q) / scales))
        if not best or resid < best["residual"]:
            best = {**r, "q0": q, "residual": resid, "iterations": it}
        if resid <= tol:
            break
        q = q - np.linalg.solve(A, r["q"] - q)
    best["description"] = ref.description
    best["names"] = tuple(result.section_state)
    return best


def check_orbit(
    result: OrbitResult,
    scenario: Scenario,
    *,
    rtol: float = 1e-10,
    reference_tol: float = 1e-9,
    max_iterations: int = 5,
) -> OrbitCheck:
    """Check an orbit against truths that do not share its fixed-substep integrator.

    Two independent estimates of the orbit's error:

    * **reference** (LuGre, Dahl): the periodic orbit of :class:`ReferenceLoop` (the same loop
      written as an ODE from the model equations, integrated by ``solve_ivp`` Radau with
      ``rtol``), found by chord-Newton started on the orbit's section state with the orbit's
      Jacobian, until its scaled residual is below ``reference_tol``. Comparing fixed points, not
      one period from the orbit's state: the return time depends on the section state to first
      order, so a single period from the orbit's (slightly wrong) state reproduces the orbit's
      period error only in part (canudas1995 with ``i = 12``: 2.5e-6 s of the true 1.58e-5 s).
    * **Richardson**: orbits at ``h/2`` and ``h/4`` (``h`` the orbit's substep) give the observed
      order and an error bound of the ``h`` result (see :func:`_richardson`); every model.

    Parameters
    ----------
    result : OrbitResult
        A found orbit of ``scenario`` (with its Jacobian, as :func:`find_orbit` returns it).
    scenario : Scenario
        The scenario it was found for.
    rtol : float
        ``solve_ivp`` relative tolerance of the reference (default 1e-10).
    reference_tol : float
        Newton target of the reference orbit (scaled residual, default 1e-9).
    max_iterations : int
        Reference periods integrated at most (default 5).

    Returns
    -------
    OrbitCheck

    Raises
    ------
    ValueError
        If ``result`` is not a found orbit with its Jacobian, or an orbit at ``h/2`` or ``h/4``
        is not found, or (before any work) those orbits are estimated over
        :data:`lc_monitor.scenario.MAX_SUBSTEPS` substeps.
    """
    if not result.found or result.jacobian.size == 0 or not math.isfinite(result.tol):
        raise ValueError("check_orbit needs a found orbit with its Jacobian and tol "
                         "(as find_orbit returns it)")
    tol = result.tol
    # the orbits at h/2 and h/4 cost about 2 + 4 times the one at h
    cost = 6.0 * max(result.evaluations, 1) * result.period / result.substep
    if cost > MAX_SUBSTEPS:
        raise ValueError(f"the orbit check is refused: the orbits at substeps h/2 and h/4 are "
                         f"estimated at {cost:.3g} substeps (limit {MAX_SUBSTEPS:.3g})")
    t0 = time.perf_counter()
    periods, amps = [result.period], [result.amplitude]
    substeps = (result.substep, 0.5 * result.substep, 0.25 * result.substep)
    for h in substeps[1:]:
        o = find_orbit(scenario, substep=h, tol=tol, waveform_points=0)
        if not o.found:
            raise ValueError(f"no orbit at substep {h:g} s for the Richardson estimate: {o.reason}")
        periods.append(o.period)
        amps.append(o.amplitude)
    bT, pT, okT = _richardson(periods)
    bA, pA, okA = _richardson(amps)
    t1 = time.perf_counter()
    common: dict[str, Any] = {
        "scenario": result.scenario, "friction_model": scenario.friction_model,
        "substep": result.substep, "residual": result.residual, "period": result.period,
        "amplitude": result.amplitude, "substeps": substeps, "periods": tuple(periods),
        "amplitudes": tuple(amps), "order_period": pT, "order_amplitude": pA,
        "asymptotic_period": okT, "asymptotic_amplitude": okA, "discretisation_error_period": bT,
        "discretisation_error_amplitude": bA, "richardson_wall_time": t1 - t0,
    }
    if scenario.friction_model not in REFERENCE_MODELS:
        why = _NO_REFERENCE.get(scenario.friction_model, "not written as an ODE")
        return OrbitCheck(**common, reference=None,
                          reference_reason=f"the {scenario.friction_model} model has no smooth "
                          f"ODE: {why}")
    ref = _reference_orbit(result, scenario, rtol, reference_tol, int(max_iterations))
    amp = 0.5 * (ref["xmax"] - ref["xmin"])
    dT = result.period - ref["period"]
    dA = result.amplitude - amp
    names = ref["names"]
    return OrbitCheck(
        **common,
        reference=ref["description"],
        reference_period=ref["period"],
        reference_amplitude=amp,
        reference_section_state=dict(zip(names, (float(v) for v in ref["q0"]), strict=True)),
        reference_residual=ref["residual"],
        reference_iterations=ref["iterations"],
        reference_converged=bool(ref["residual"] <= reference_tol),
        period_error=dT,
        amplitude_error=dA,
        section_state_error={n: result.section_state[n] - float(v)
                             for n, v in zip(names, ref["q0"], strict=True)},
        bound_covers_reference=bool(abs(dT) <= bT and abs(dA) <= bA),
        reference_wall_time=time.perf_counter() - t1,
    )
