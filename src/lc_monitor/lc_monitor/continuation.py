"""Pseudo-arclength continuation of the hunting periodic orbit in one scalar scenario key.

Formulation
-----------
The orbit of :func:`lc_monitor.orbit.find_orbit` is a fixed point ``q = P(q; lam)`` of the
Poincaré return map on the section ``x = r(lam) + c`` (upward; ``c`` the start orbit's section
offset from the setpoint, so a setpoint key moves the section with the loop). ``lam`` is any
scalar key of the scenario (``pid.i``, ``plant.friction.F_s``, ``plant.mass``, ``pid.setpoint``,
...), set with the ``--set`` machinery of :mod:`lc_monitor.scenario`, so every value is validated
as a scenario would be. With ``y = (q / S, lam / S_lam)`` (``S`` the start orbit's section scales,
``S_lam`` the start value's magnitude) the branch is the curve ``G(y) = (P(q; lam) - q) / S = 0``
in ``n + 1`` unknowns, followed by arclength ``s``:

* **tangent** ``t``: the null vector of ``DG = [S^-1 (J - 1) S, S^-1 dP/dlam S_lam]`` (SVD),
  oriented along the previous one (``J = dP/dq`` by forward differences, the return map's own
  :meth:`~lc_monitor.orbit.ReturnMap.jacobian`; ``dP/dlam`` one more difference);
* **predictor** ``y + ds t``; **corrector**: chord Newton on ``[G(y); t . (y - y_pred)] = 0`` with
  the last point's ``DG`` (non-singular at a fold, where natural continuation in ``lam`` fails);
* **step control**: ``ds`` grows 1.5x after a corrector of <= 3 periods, shrinks after a slow
  one (> 5), halves on a failure or when the tangent turns by more than 25 degrees.

Floquet multipliers are the eigenvalues of ``J``; a point is stable iff max ``|mu| < 1``.

Bifurcations
------------
* ``fold`` (saddle-node of cycles: the hunting boundary, where the stable hunting cycle meets its
  unstable companion): the ``lam`` component of the tangent changes sign; refined by the secant
  (Illinois) method on that component along the corrector's hyperplanes.
* ``period_doubling``: the most negative real multiplier crosses -1; located by linear
  interpolation of that multiplier.
* ``neimark_sacker``: a complex pair leaves or enters the unit circle (interpolated).
* ``grazing``: the orbit's count of discrete friction events per period changes between two points
  (static and paper models: a stick phase or a reversal appears or disappears). The return map
  is only piecewise smooth there; a turn of the branch at such a place is reported as
  ``nonsmooth_turn`` and not as a fold.
* ``lost``: the corrector fails at the smallest step, or the orbit leaves the range it can be
  followed in. The reason says why: the section loses the orbit (no return), the period grows
  without bound (over ``max_period``), the amplitude shrinks to the equilibrium (below 1e-3 of the
  start's) or grows without bound (over 100x), the crossing velocity at the section falls below
  1 % of the start's (a stick phase reaches the section level), the discrete memory on the
  section changes, the residual stalls at the map's own jumps (models with discrete memory), or
  the scenario is invalid at the next value.

Cost: a branch point costs about ``n + 4`` integrated periods (``n`` unknowns: 3 for LuGre), the
Jacobian's columns on threads (the compiled integrator releases the GIL). ``lcsim bench continue``
measures points per second.

Example
-------
paper-lugre in the integral gain, from 1 cm below the setpoint (the start orbit is then the
attractor, the hunting cycle), up through its fold and back along the unstable companion:

>>> from lc_monitor.scenario import load_scenario
>>> sc = load_scenario("paper-lugre", ["pid.i=19.5", "plant.substep=0.0005", "plant.x0=0.99"])
>>> br = continue_orbit(sc, "pid.i", 20.0, max_points=60)
>>> [(b.kind, round(b.value, 3)) for b in br.bifurcations], br.points[0].stable, br.end
([('fold', 19.818)], True, 'left')
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Collection
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from lc_monitor.orbit import (
    AMPLITUDE_CONVENTION,
    ClosedLoop,
    LoopState,
    OrbitResult,
    OverBudget,
    ReturnMap,
    SectionMissed,
    find_orbit,
)
from lc_monitor.scenario import (
    MAX_SUBSTEPS,
    Scenario,
    apply_overrides,
    scenario_from_sections,
    show,
    yaml_number,
)

__all__ = [
    "BIFURCATION_KINDS",
    "Bifurcation",
    "Branch",
    "BranchPoint",
    "ParameterFamily",
    "continue_orbit",
]

BifurcationKind = Literal["fold", "period_doubling", "neimark_sacker", "grazing",
                          "nonsmooth_turn", "lost"]
BIFURCATION_KINDS: tuple[str, ...] = ("fold", "period_doubling", "neimark_sacker", "grazing",
                                      "nonsmooth_turn", "lost")
"""What :attr:`Bifurcation.kind` can be (see the module docstring)."""

_MIN_COS = 0.9  # successive tangents turning by more than 25 degrees: the step is too long
_LOOP_CACHE = 8  # loops kept by value (bounded memory; a step uses at most three values)


# ---------------------------------------------------------------------------- the family
class ParameterFamily:
    """A scenario with one scalar key as the parameter: its scenario and loop at any value.

    Parameters
    ----------
    scenario : Scenario
        One loop (a mass/PID scenario; a multi-joint file's joint via ``joint_sections``).
    key : str
        A scenario key as ``--set`` takes it: ``pid.i``, ``plant.mass``, ``friction.F_s``
        (= ``plant.friction.F_s``), ``pid.setpoint``, ...

    Raises
    ------
    ValueError
        A key the scenario does not have or that is not a number (naming it), or one the
        continuous closed loop does not depend on (e.g. ``plant.control_period``).
    """

    def __init__(self, scenario: Scenario, key: str) -> None:
        if not isinstance(key, str) or not key.strip():
            raise ValueError(f"the parameter must be a scenario key like pid.i, got {show(key)}")
        k = key.strip()
        if k.startswith("friction."):
            k = "plant." + k
        parts = k.split(".")
        if len(parts) < 2 or not all(parts):
            raise ValueError(f"parameter {k} must look like SECTION.KEY (pid.i, plant.mass, "
                             "friction.F_s, ...)")
        joint = scenario.sections.get("plant", {}).get("ros__parameters", {}).get("joint_name")
        if len(parts) >= 3 and joint is not None and parts[1] == joint:
            k = ".".join([parts[0], *parts[2:]])  # pid.elbow.i on the elbow's own loop
        flat = scenario.flat_parameters()
        if k not in flat:
            # the --set machinery says what is wrong with the key (unknown section or key)
            try:
                apply_overrides(dict(scenario.sections), [f"{k}=0.0"])
            except ValueError as err:
                why = str(err).split(": ", 1)[-1]
                raise ValueError(f"parameter {k}: {why}") from None
            raise ValueError(f"parameter {k} has no value in scenario {scenario.name}: give its "
                             f"start value with --set {k}=VALUE")
        val = flat[k]
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
            raise ValueError(f"parameter {k} must be a finite number to be continued, got "
                             f"{k}={show(val)}")
        self.key = k
        self.start = float(val)
        self.name = scenario.name
        self._sections = dict(scenario.sections)
        self._loops: OrderedDict[float, ClosedLoop] = OrderedDict()
        self._gone = 0  # substeps of loops dropped from the cache
        self._loops[self.start] = ClosedLoop(scenario)
        self._check_enters()

    def scenario(self, value: float) -> Scenario:
        """The scenario with the key set to ``value`` (ValueError if it is invalid there)."""
        if not math.isfinite(value):
            raise ValueError(f"{self.key} must be finite, got {self.key}={value!r}")
        secs = apply_overrides(self._sections, [f"{self.key}={yaml_number(value)}"])
        return scenario_from_sections(secs, self.name)

    def loop(self, value: float) -> ClosedLoop:
        """The continuous closed loop at ``value`` (a few kept, most recent first out last)."""
        value = float(value)
        lp = self._loops.get(value)
        if lp is None:
            lp = ClosedLoop(self.scenario(value))
            self._loops[value] = lp
            while len(self._loops) > _LOOP_CACHE:
                self._gone += self._loops.popitem(last=False)[1].spent
        else:
            self._loops.move_to_end(value)
        return lp

    def level(self, value: float, offset: float) -> float:
        """The section position at ``value``: the setpoint there plus ``offset``."""
        return float(self.loop(value).scenario.setpoint) + offset

    def spent(self) -> int:
        """Substeps integrated by every loop of the family so far."""
        return self._gone + sum(lp.spent for lp in self._loops.values())

    def _check_enters(self) -> None:
        base = self._loops[self.start]
        delta = 1e-3 * max(abs(self.start), 1.0)
        err: ValueError | None = None
        for v in (self.start + delta, self.start - delta):
            try:
                other = ClosedLoop(self.scenario(v))
            except ValueError as e:
                err = e
                continue
            same = (np.array_equal(other.g, base.g) and np.array_equal(other.p, base.p)
                    and other.h == base.h and other.kind == base.kind)
            if same:
                raise ValueError(f"parameter {self.key} does not enter the continuous closed "
                                 "loop whose orbit is continued (gains, friction, mass, "
                                 "setpoint, external force, substep do)")
            return
        raise ValueError(f"parameter {self.key} cannot be varied from {self.start:g}: {err}")


# ------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class BranchPoint:
    """One periodic orbit on the branch (amplitudes: :data:`AMPLITUDE_CONVENTION`)."""

    value: float
    """The parameter's value."""
    amplitude: float
    period: float
    multipliers: tuple[complex, ...]
    """Nontrivial Floquet multipliers, largest ``|mu|`` first."""
    residual: float
    """Scaled fixed-point residual ``max |P(q) - q| / S`` at the point."""
    events: int
    """Discrete friction events per period (stick/slip, reversals; 0 for smooth models)."""
    smooth: bool
    """No difference quotient of the Jacobian straddled a switching surface."""
    tangent_value: float
    """The parameter component of the unit tangent (its sign change marks a fold)."""
    section_state: dict[str, float] = field(default_factory=dict)
    section_level: float = math.nan
    refined: str = ""
    """``"fold"`` for a point placed by the fold refinement, ``"end"`` for the point corrected at
    the target value, else empty."""

    @property
    def max_abs_multiplier(self) -> float:
        """Largest ``|mu|``."""
        return max((abs(m) for m in self.multipliers), default=math.nan)

    @property
    def stable(self) -> bool:
        """All multipliers inside the unit circle."""
        return bool(self.multipliers) and self.max_abs_multiplier < 1.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "value": self.value,
            "amplitude": self.amplitude,
            "period": self.period,
            "max_abs_multiplier": self.max_abs_multiplier,
            "stable": self.stable,
            "floquet_multipliers": [[m.real, m.imag] for m in self.multipliers],
            "residual": self.residual,
            "events_per_period": self.events,
            "smooth": self.smooth,
            "tangent_value": self.tangent_value,
            "section_level": self.section_level,
            "section_state": self.section_state,
            "refined": self.refined,
        }


@dataclass(frozen=True)
class Bifurcation:
    """A bifurcation (or the loss of the orbit) located on the branch."""

    kind: BifurcationKind
    value: float
    """The parameter's value there (for ``lost``: the last value with an orbit)."""
    description: str
    amplitude: float = math.nan
    period: float = math.nan
    max_abs_multiplier: float = math.nan
    between: tuple[float, float] = (math.nan, math.nan)
    """The values of the two branch points it lies between."""
    refined: bool = False
    """Placed by a refinement (fold: secant on the tangent); else interpolated."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "kind": self.kind,
            "value": self.value,
            "amplitude": self.amplitude,
            "period": self.period,
            "max_abs_multiplier": self.max_abs_multiplier,
            "between": list(self.between),
            "refined": self.refined,
            "description": self.description,
        }


@dataclass(frozen=True)
class Branch:
    """A continued branch of periodic orbits and the bifurcations found on it."""

    scenario: str
    key: str
    start: float
    to: float
    points: tuple[BranchPoint, ...]
    bifurcations: tuple[Bifurcation, ...]
    end: str
    """``reached`` (the target value), ``left`` (the branch turned and left the interval
    between start and target on the start side), ``lost``, ``max_points``, ``budget`` or
    ``stopped`` (at a kind of ``stop_at``)."""
    end_reason: str
    evaluations: int
    """Return-map evaluations (periods integrated)."""
    wall_time: float
    friction_model: str = ""
    position_unit: str = "m"

    @property
    def folds(self) -> list[Bifurcation]:
        """The smooth folds (saddle-nodes of cycles), in branch order."""
        return [b for b in self.bifurcations if b.kind == "fold"]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: ``branch`` (points), ``bifurcations`` and how the run ended."""
        return {
            "scenario": self.scenario,
            "parameter": self.key,
            "start": self.start,
            "to": self.to,
            "friction_model": self.friction_model,
            "formulation": "pseudo-arclength continuation of the fixed point of the Poincare "
            "return map (continuous-time closed loop, section x = setpoint + offset upward)",
            "amplitude_convention": AMPLITUDE_CONVENTION,
            "branch": [p.to_dict() for p in self.points],
            "bifurcations": [b.to_dict() for b in self.bifurcations],
            "end": self.end,
            "end_reason": self.end_reason,
            "evaluations": self.evaluations,
            "wall_time": self.wall_time,
        }


# ------------------------------------------------------------------------------- the solver
class _Failure(Exception):
    """A corrector that did not reach a point (the message is the reason)."""


@dataclass
class _State:
    """A converged point with what the next step needs."""

    y: NDArray[np.float64]          # scaled (q / S, lam / S_lam)
    tangent: NDArray[np.float64]
    A: NDArray[np.float64]          # DG at the point (n x n+1)
    base: dict[str, Any]            # P(q) run at the point
    template: LoopState
    J: NDArray[np.float64]
    smooth: bool
    residual: float


class _Continuation:
    def __init__(self, family: ParameterFamily, orbit: OrbitResult, *, tol: float,
                 accept_tol: float, max_corrector: int,
                 progress: Callable[[str], None] | None) -> None:
        if orbit.section_template is None:
            raise ValueError("the start orbit has no section template (use find_orbit's result)")
        self.f = family
        self.offset = orbit.section_level - family.loop(family.start).scenario.setpoint
        self.template0 = orbit.section_template.copy()
        pm = self._map(family.start, self.template0, orbit.period)
        self.names = pm.layout.names
        self.S = pm.layout.scales.copy()
        self.n = self.S.size
        self.S_lam = max(abs(family.start), 1e-12)
        self.fd_step = pm.fd_step
        self.tol = tol
        self.accept_tol = accept_tol
        self.max_corrector = max_corrector
        self.progress = progress
        self.evaluations = 0
        self.t_guess = orbit.period
        self.start_amplitude = orbit.amplitude
        self.start_period = orbit.period
        self.start_velocity = float(orbit.section_state["v"])
        self.pool = ThreadPoolExecutor(max_workers=1)

    # -- maps
    def _map(self, lam: float, template: LoopState, t_guess: float) -> ReturnMap:
        loop = self.f.loop(lam)
        return ReturnMap(loop, template, self.f.level(lam, self.offset), t_guess)

    def lam(self, y: NDArray[np.float64]) -> float:
        return float(y[-1] * self.S_lam)

    def q(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(y[:-1] * self.S, dtype=np.float64)

    def evaluate(self, y: NDArray[np.float64], template: LoopState
                 ) -> tuple[ReturnMap, dict[str, Any], NDArray[np.float64]]:
        """P at y: the map, its run and the scaled residual G(y)."""
        lam = self.lam(y)
        try:
            pm = self._map(lam, template, self.t_guess)
        except ValueError as err:
            raise _Failure(f"the scenario is invalid at {self.f.key}={lam:.6g}: {err}") from None
        q = self.q(y)
        try:
            res = pm(q)
        except SectionMissed as err:
            raise _Failure(f"the section loses the orbit at {self.f.key}={lam:.6g} ({err}): the "
                           "cycle no longer crosses it, or its period grows without bound"
                           ) from None
        self.evaluations += 1
        if not res["discrete_ok"]:
            raise _Failure(f"the discrete friction memory on the section changes at "
                           f"{self.f.key}={lam:.6g} (a sticking or grazing transition): the "
                           "return map changes its form there")
        return pm, res, (res["q"] - q) / self.S

    def derivatives(self, pm: ReturnMap, y: NDArray[np.float64], base: dict[str, Any]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
        """(J, DG, smooth) at a converged y."""
        lam = self.lam(y)
        q = self.q(y)
        dlam = self.fd_step * max(abs(lam), self.S_lam)
        fut = self.pool.submit(self._lam_column, pm, q, lam, dlam, base)
        J, crossed = pm.jacobian(q, base)
        col, ok = fut.result()
        self.evaluations += self.n + 1
        A = np.empty((self.n, self.n + 1))
        A[:, :-1] = (J - np.eye(self.n)) * self.S[None, :] / self.S[:, None]
        A[:, -1] = col * self.S_lam / self.S
        return J, A, not crossed and ok

    def _lam_column(self, pm: ReturnMap, q: NDArray[np.float64], lam: float, dlam: float,
                    base: dict[str, Any]) -> tuple[NDArray[np.float64], bool]:
        col = np.zeros(self.n)
        for trial in (dlam, -dlam, 0.1 * dlam, -0.1 * dlam):
            other = self._map(lam + trial, pm.template, self.t_guess)
            r = other(q)
            col = (r["q"] - base["q"]) / trial
            if r["events"] == base["events"] and r["discrete_ok"]:
                return col, True
        return col, False

    @staticmethod
    def null_vector(A: NDArray[np.float64], prev: NDArray[np.float64] | None) -> NDArray:
        t = np.linalg.svd(A)[2][-1]
        t = t / np.linalg.norm(t)
        if prev is not None and float(t @ prev) < 0.0:
            t = -t
        return t

    # -- corrector
    def correct(self, yp: NDArray[np.float64], t: NDArray[np.float64], A: NDArray[np.float64],
                template: LoopState, fixed_lam: bool = False
                ) -> tuple[NDArray[np.float64], ReturnMap, dict[str, Any], float, int]:
        """Chord Newton from the predictor ``yp`` on the hyperplane ``t . (y - yp) = 0`` (or at
        fixed lam). Returns (y, map, run, residual, iterations)."""
        M = np.vstack([A, t if not fixed_lam else np.eye(self.n + 1)[-1]])
        y = yp.copy()
        hist: list[float] = []
        for it in range(1, self.max_corrector + 1):
            pm, res, g = self.evaluate(y, template)
            r = float(np.max(np.abs(g)))
            hist.append(r)
            if not math.isfinite(r):
                raise _Failure(f"the corrector diverges at {self.f.key}={self.lam(y):.6g}")
            if r <= self.tol:
                return y, pm, res, r, it
            # the map's own jumps (fixed-step events) set a floor: accept a stalled small one
            if r <= self.accept_tol and len(hist) >= 2 and hist[-1] > 0.3 * hist[-2]:
                return y, pm, res, r, it
            if len(hist) >= 3 and hist[-1] > 0.7 * hist[-2]:
                break
            h = 0.0 if fixed_lam else float(t @ (y - yp))
            rhs = -np.concatenate([g, [h]])
            try:
                dy = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:
                dy = np.linalg.lstsq(M, rhs, rcond=None)[0]
            y = y + dy
        why = ""
        if self.fd_step > 1e-6:
            # models with discrete memory: fixed-step events make P jump (orbit.ReturnMap)
            why = ("; this model's return map jumps by ~1e-6..1e-5 of the scales where "
                   "fixed-step events snap to substeps, a residual floor it cannot go below "
                   "(a smaller plant.substep lowers it)")
        raise _Failure(f"the corrector does not converge at {self.f.key}={self.lam(y):.6g} "
                       f"(residual {hist[-1]:.3g} after {len(hist)} periods){why}")

    def point_state(self, y: NDArray[np.float64], pm: ReturnMap, res: dict[str, Any],
                    resid: float, prev_t: NDArray[np.float64] | None) -> _State:
        J, A, smooth = self.derivatives(pm, y, res)
        t = self.null_vector(A, prev_t)
        return _State(y, t, A, res, pm.unpack(self.q(y)), J, smooth, resid)

    def to_point(self, st: _State, refined: str = "") -> BranchPoint:
        res = st.base
        mult = sorted((complex(m) for m in np.linalg.eigvals(st.J)), key=abs, reverse=True)
        lam = self.lam(st.y)
        return BranchPoint(
            value=lam,
            amplitude=0.5 * (res["xmax"] - res["xmin"]),
            period=float(res["period"]),
            multipliers=tuple(mult),
            residual=st.residual,
            events=int(res["events"]),
            smooth=st.smooth,
            tangent_value=float(st.tangent[-1]),
            section_state=dict(zip(self.names, (float(v) for v in self.q(st.y)), strict=True)),
            section_level=self.f.level(lam, self.offset),
            refined=refined,
        )

    def spent(self) -> int:
        return self.f.spent()


def _crossing(a: BranchPoint, b: BranchPoint, which: str) -> tuple[float, float] | None:
    """Linear interpolation in the parameter of a multiplier crossing between two points:
    (value, fraction) for ``which`` = "pd" (a real multiplier through -1) or "ns" (a complex
    pair through the unit circle)."""
    def real_neg(p: BranchPoint) -> float:
        re = [m.real for m in p.multipliers if abs(m.imag) < 1e-12 and m.real < 0]
        return min(re, default=0.0)

    def cpx(p: BranchPoint) -> float:
        return max((abs(m) for m in p.multipliers if abs(m.imag) >= 1e-12), default=0.0)

    fa, fb = (real_neg(a) + 1.0, real_neg(b) + 1.0) if which == "pd" else (cpx(a) - 1, cpx(b) - 1)
    if fa * fb >= 0.0:
        return None
    s = fa / (fa - fb)
    return a.value + s * (b.value - a.value), s


def continue_orbit(
    scenario: Scenario,
    key: str,
    to: float,
    *,
    orbit: OrbitResult | None = None,
    step: float = 0.05,
    max_step: float = 0.5,
    min_step: float = 1e-4,
    max_points: int = 200,
    tol: float = 1e-8,
    accept_tol: float = 1e-5,
    max_corrector: int = 8,
    max_period: float | None = None,
    max_period_factor: float = 50.0,
    refine: bool = True,
    max_work: float | None = None,
    stop_at: Collection[str] = (),
    progress: Callable[[str], None] | None = None,
) -> Branch:
    """Follow the scenario's periodic orbit in ``key`` from its value in the scenario to ``to``.

    Parameters
    ----------
    scenario : Scenario
        A mass/PID scenario with a hunting orbit (found by :func:`~lc_monitor.orbit.find_orbit`).
    key : str
        The parameter, a scalar scenario key as ``--set`` takes it (``pid.i``, ``pid.d``,
        ``plant.mass``, ``friction.F_s``, ``pid.setpoint``, ...). Its scenario value is the
        start.
    to : float
        Target value (the branch may turn at a fold before it and come back).
    orbit : OrbitResult, optional
        The start orbit (default: ``find_orbit(scenario, tol=tol)``).
    step, max_step, min_step : float
        Initial, largest and smallest arclength step in the scaled unknowns (a step of 0.05 is a
        5 % change of the parameter where the orbit moves little).
    max_points : int
        Branch points at most (bounded memory and work).
    tol, accept_tol : float
        Corrector target and the residual accepted when it stalls at the map's own jumps
        (scaled residual, as :func:`find_orbit`'s).
    max_corrector : int
        Corrector periods per attempt at most.
    max_period : float, optional
        The orbit is declared lost (period growing without bound) beyond this period, s
        (default ``max_period_factor`` times the start period).
    max_period_factor : float
        The default ``max_period`` in start periods.
    refine : bool
        Refine folds by the secant method on the tangent (else interpolate).
    max_work : float, optional
        Work budget in integrator substeps (default the CLI's ``MAX_SUBSTEPS``); checked
        between points, so the last point may overrun it by one corrector.
    stop_at : collection of str
        Bifurcation kinds (:data:`BIFURCATION_KINDS`) at which to stop: the branch ends
        ``stopped`` at the first one found (``lcsim map`` stops at the hunting boundary
        rather than follow the unstable companion back).
    progress : callable, optional
        Called with a one-line status after every point.

    Returns
    -------
    Branch

    Raises
    ------
    ValueError
        A bad key (unknown, not a number, not entering the loop), a non-finite ``to`` or one
        equal to the start, bad step settings, or no periodic orbit at the start value.
    """
    t_wall = time.perf_counter()
    family = ParameterFamily(scenario, key)
    if isinstance(to, bool) or not isinstance(to, int | float) or not math.isfinite(to):
        raise ValueError(f"the target value must be a finite number, got to={show(to)}")
    to = float(to)
    if to == family.start:
        raise ValueError(f"the target {family.key}={to:g} equals the start value: nothing to "
                         "continue")
    if not (0.0 < min_step <= step <= max_step):
        raise ValueError(f"steps must satisfy 0 < min_step <= step <= max_step, got "
                         f"min_step={min_step!r}, step={step!r}, max_step={max_step!r}")
    if int(max_points) < 2:
        raise ValueError(f"max_points must be >= 2, got max_points={max_points!r}")
    unknown = sorted(set(stop_at) - set(BIFURCATION_KINDS))
    if unknown:
        raise ValueError(f"stop_at: unknown bifurcation kind(s) {', '.join(unknown)} (known: "
                         f"{', '.join(BIFURCATION_KINDS)})")
    if not (math.isfinite(max_period_factor) and max_period_factor > 1.0):
        raise ValueError(f"max_period_factor must be finite and > 1, got {max_period_factor!r}")
    if max_work is not None and not (math.isfinite(max_work) and max_work > 0):
        raise ValueError(f"max_work must be finite and > 0, got max_work={max_work!r}")
    if orbit is None:
        orbit = _start_orbit(scenario, tol)
    if not orbit.found:
        raise ValueError(f"no periodic orbit to continue at {family.key}={family.start:g}: "
                         f"{orbit.reason}")
    cont = _Continuation(family, orbit, tol=tol, accept_tol=accept_tol,
                         max_corrector=int(max_corrector), progress=progress)
    try:
        return _follow(cont, family, orbit, scenario, to, step, max_step, min_step,
                       int(max_points), max_period, max_period_factor, refine, t_wall,
                       MAX_SUBSTEPS if max_work is None else float(max_work), frozenset(stop_at))
    finally:
        cont.pool.shutdown(wait=True)


def _start_orbit(scenario: Scenario, tol: float) -> OrbitResult:
    """The hunting orbit to start from: find_orbit's, or when that is unstable (its Newton,
    seeded by the stick-slip map, can land on the unstable companion) the attractor reached from
    the scenario's initial state (``seed="simulation"``) if that one is stable."""
    orbit = find_orbit(scenario, tol=tol, waveform_points=0)
    if orbit.found and orbit.stable:
        return orbit
    other = find_orbit(scenario, tol=tol, waveform_points=0, seed="simulation")
    return other if other.found and (other.stable or not orbit.found) else orbit


def _follow(cont: _Continuation, family: ParameterFamily, orbit: OrbitResult,
            scenario: Scenario, to: float, step: float, max_step: float, min_step: float,
            max_points: int, max_period: float | None, max_period_factor: float, refine: bool,
            t_wall: float,
            budget: float, stop_at: frozenset[str]) -> Branch:
    key = family.key
    lam0 = family.start
    direction = 1.0 if to > lam0 else -1.0
    lo, hi = min(lam0, to), max(lam0, to)
    T_max = max_period_factor * orbit.period if max_period is None else float(max_period)
    q0 = np.array(list(orbit.section_state.values()), dtype=np.float64)
    y0 = np.concatenate([q0 / cont.S, [lam0 / cont.S_lam]])
    pm0, res0, g0 = cont.evaluate(y0, cont.template0)
    st = cont.point_state(y0, pm0, res0, float(np.max(np.abs(g0))), None)
    if st.tangent[-1] * direction < 0.0:
        st.tangent = -st.tangent
    if abs(st.tangent[-1]) < 1e-9:
        raise ValueError(f"the start orbit is at a fold in {key} (the branch is vertical): "
                         "start slightly off it")
    points: list[BranchPoint] = [cont.to_point(st)]
    states: list[_State] = [st]
    bifs: list[Bifurcation] = []
    ds = step
    end, end_reason = "max_points", f"{max_points} points computed"
    last_fail = ""
    while len(points) < max_points:
        if cont.spent() > budget:
            end, end_reason = "budget", f"work budget of {budget:.3g} substeps used"
            break
        prev = states[-1]
        yp = prev.y + ds * prev.tangent
        try:
            y, pm, res, resid, its = cont.correct(yp, prev.tangent, prev.A, prev.template)
            new = cont.point_state(y, pm, res, resid, prev.tangent)
            turn = float(new.tangent @ prev.tangent)
            # at the smallest step a sharp bend is the branch's own (a stick phase coming or
            # going makes LuGre's map nearly non-smooth): accepted up to a right angle
            if turn < (_MIN_COS if ds > min_step * 1.000001 else 0.0):
                raise _Failure(f"the tangent turns by more than 25 degrees in one step at "
                               f"{key}={cont.lam(y):.6g}")
        except (_Failure, OverBudget) as err:
            last_fail = str(err)
            if ds <= min_step * 1.000001:
                pt = points[-1]
                bifs.append(Bifurcation(
                    "lost", pt.value, f"the orbit is lost after {key}={pt.value:.6g}: "
                    f"{last_fail}", pt.amplitude, pt.period, pt.max_abs_multiplier,
                    (pt.value, pt.value)))
                end, end_reason = "lost", last_fail
                break
            ds = max(min_step, 0.5 * ds)
            continue
        cont.t_guess = float(res["period"])
        pt = cont.to_point(new)
        a, sa = points[-1], states[-1]
        # what the new point says before it is added
        lost = ""
        if pt.period > T_max:
            lost = (f"the period grows without bound ({pt.period:.4g} s at {key}={pt.value:.6g},"
                    f" over {T_max:.4g} s): the orbit approaches sticking forever")
        elif pt.amplitude > 100.0 * cont.start_amplitude:
            lost = (f"the orbit grows without bound (amplitude {pt.amplitude:.4g} at "
                    f"{key}={pt.value:.6g}, over 100x the start's)")
        elif abs(pt.section_state["v"]) < 1e-2 * abs(cont.start_velocity):
            lost = (f"the orbit crosses the section x = {pt.section_level:.6g} ever more slowly "
                    f"(v = {pt.section_state['v']:.3g} at {key}={pt.value:.6g}, under 1 % of the "
                    "start's): a stick phase reaches the section level, where the return map "
                    "becomes singular")
        elif pt.amplitude < 1e-3 * cont.start_amplitude:
            lost = (f"the orbit shrinks onto the equilibrium (amplitude {pt.amplitude:.3g} at "
                    f"{key}={pt.value:.6g})")
        n_bifs = len(bifs)
        _find_bifurcations(cont, sa, new, a, pt, bifs, refine, points, states)
        points.append(pt)
        states.append(new)
        hit = next((b for b in bifs[n_bifs:] if b.kind in stop_at), None)
        if hit is not None:
            end, end_reason = "stopped", f"stopped at the {hit.kind} at {key}={hit.value:.6g}"
            break
        if cont.progress is not None:
            cont.progress(f"continuation: {len(points)} points, {key}={pt.value:.6g}, "
                          f"amplitude {pt.amplitude:.5g}, period {pt.period:.5g} s, "
                          f"max |mu| {pt.max_abs_multiplier:.3g}")
        if lost:
            bifs.append(Bifurcation("lost", pt.value, lost, pt.amplitude, pt.period,
                                    pt.max_abs_multiplier, (a.value, pt.value)))
            end, end_reason = "lost", lost
            break
        if (pt.value - to) * direction >= 0.0:
            # passed the target: correct a point exactly at it (fixed parameter)
            end, end_reason = "reached", f"{key}={to:g} reached"
            frac = (to - a.value) / (pt.value - a.value)
            yt = sa.y + frac * (new.y - sa.y)
            yt[-1] = to / cont.S_lam
            try:
                y, pm, res, resid, _ = cont.correct(yt, new.tangent, new.A, new.template,
                                                    fixed_lam=True)
                fin = cont.point_state(y, pm, res, resid, new.tangent)
                points[-1] = cont.to_point(fin, refined="end")
            except (_Failure, OverBudget) as err:
                end_reason += f" (the point exactly at it failed: {err}; the last one is past it)"
            break
        if pt.value < lo - 1e-12 * cont.S_lam or pt.value > hi + 1e-12 * cont.S_lam:
            end, end_reason = "left", (f"the branch turned and left [{lo:g}, {hi:g}] on the "
                                       f"start side at {key}={pt.value:.6g}")
            break
        ds = min(max_step, ds * (1.5 if its <= 3 else 1.0 if its <= 5 else 0.6))
    return Branch(
        scenario=scenario.name, key=key, start=lam0, to=to, points=tuple(points),
        bifurcations=tuple(bifs), end=end, end_reason=end_reason,
        evaluations=cont.evaluations, wall_time=time.perf_counter() - t_wall,
        friction_model=scenario.friction_model, position_unit=scenario.units.position,
    )


def _find_bifurcations(cont: _Continuation, sa: _State, sb: _State, a: BranchPoint,
                       b: BranchPoint, bifs: list[Bifurcation], refine: bool,
                       points: list[BranchPoint], states: list[_State]) -> None:
    key = cont.f.key
    between = (a.value, b.value)
    nonsmooth = a.events != b.events or not (a.smooth and b.smooth)
    if a.events != b.events:
        bifs.append(Bifurcation(
            "grazing", 0.5 * (a.value + b.value),
            f"the orbit's discrete friction events per period change from {a.events} to "
            f"{b.events} between {key}={a.value:.6g} and {b.value:.6g} (a stick phase or a "
            "reversal appears or disappears): the return map is not smooth there",
            b.amplitude, b.period, b.max_abs_multiplier, between))
    if a.tangent_value * b.tangent_value < 0.0:
        if nonsmooth:
            bifs.append(Bifurcation(
                "nonsmooth_turn", 0.5 * (a.value + b.value),
                f"the branch turns between {key}={a.value:.6g} and {b.value:.6g} where the "
                "return map is not smooth (switching events change or the Jacobian straddles "
                "a switching surface): not a smooth fold", b.amplitude, b.period,
                b.max_abs_multiplier, between))
        else:
            fold = _refine_fold(cont, sa, sb) if refine else None
            if fold is not None:
                fp = cont.to_point(fold, refined="fold")
                points.append(fp)
                states.append(fold)
                mu1 = min(fp.multipliers, key=lambda m: abs(m - 1.0))
                # both neighbours lie on the side of the fold where the pair of cycles exists
                side = "below" if a.value < fp.value else "above"
                kinds = " and ".join(sorted({"stable" if p.stable else "unstable"
                                             for p in (a, b)}))
                bifs.append(Bifurcation(
                    "fold", fp.value,
                    f"saddle-node of cycles: {kinds} cycles meet; the pair exists only {side} "
                    f"{key}={fp.value:.6g} (multiplier nearest +1: {mu1.real:.4g})",
                    fp.amplitude, fp.period, fp.max_abs_multiplier, between, refined=True))
            else:
                # Hermite interpolation of lam(s) would need the arclength; the chord is enough
                w = a.tangent_value / (a.tangent_value - b.tangent_value)
                v = a.value + w * (b.value - a.value)
                bifs.append(Bifurcation(
                    "fold", v, f"saddle-node of cycles near {key}={v:.6g} (interpolated on the "
                    "tangent between the two points: the refinement did not converge)",
                    a.amplitude + w * (b.amplitude - a.amplitude),
                    a.period + w * (b.period - a.period), math.nan, between))
    for which, kind, what in (("pd", "period_doubling", "a real multiplier crosses -1"),
                              ("ns", "neimark_sacker", "a complex pair of multipliers crosses "
                               "the unit circle")):
        cr = _crossing(a, b, which)
        if cr is None:
            continue
        v, w = cr
        note = " (the return map is not smooth here)" if nonsmooth else ""
        bifs.append(Bifurcation(
            kind, v, f"{what} near {key}={v:.6g} (interpolated between {a.value:.6g} and "
            f"{b.value:.6g}){note}", a.amplitude + w * (b.amplitude - a.amplitude),
            a.period + w * (b.period - a.period), 1.0, between))


def _refine_fold(cont: _Continuation, sa: _State, sb: _State) -> _State | None:
    """Secant (Illinois) on the tangent's parameter component along the hyperplanes through
    ``sa.y + sigma sa.tangent``: the point where it vanishes, or None if the refinement fails."""
    t0 = sa.tangent
    s_b = float(t0 @ (sb.y - sa.y))
    fa, fb = float(sa.tangent[-1]), float(sb.tangent[-1] * np.sign(sb.tangent @ t0))
    lo, hi, flo, fhi = 0.0, s_b, fa, fb
    best: _State | None = None
    side = 0
    for _ in range(6):
        s = lo - flo * (hi - lo) / (fhi - flo)
        try:
            y, pm, res, resid, _ = cont.correct(sa.y + s * t0, t0, sa.A, sa.template)
            st = cont.point_state(y, pm, res, resid, t0)
        except (_Failure, OverBudget):
            return best
        f = float(st.tangent[-1])
        if best is None or abs(f) < abs(float(best.tangent[-1])):
            best = st
        if abs(f) < 1e-5 or abs(hi - lo) < 1e-7:
            break
        if f * flo > 0.0:
            lo, flo = s, f
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = s, f
            if side == 1:
                flo *= 0.5
            side = 1
    # accepted only where the tangent is vertical (else the secant lost the fold: a sharp bend)
    if best is None or abs(float(best.tangent[-1])) > 1e-3:
        return None
    return best
