"""Limit-cycle prediction: every solution of ``G(jw) N(A, w) = -1`` in a box, with stability.

Method
------
1. Scan: ``Phi(A, w) = 1 + G(jw) N(A, w)`` on a log-spaced grid of the box; a grid cell whose
   corners show sign changes of both ``Re Phi`` and ``Im Phi`` holds a candidate root.
2. Newton in ``(ln A, ln w)`` from each candidate (Jacobian from ``dG/dw`` and the derivatives
   of ``N``), roots outside the box dropped, duplicates merged. For a tabulated numerical DF the
   root is then *polished* with direct evaluations of the numerical DF (not the interpolant).
3. Stability (Loeb's criterion, generalised to ``N(A, w)``): a cycle perturbed to ``A + dA``
   grows at the rate ``Re(ds)`` with ``Phi_A dA + Phi_s ds = 0`` and ``Phi_s = -j Phi_w``
   (``N(A, s/j)`` continued analytically), so it is stable iff
   ``Re(Phi_A conj(Phi_s)) = Re(j Phi_A conj(Phi_w)) > 0``. The normalised value (the sine of
   the angle between ``Phi_A`` and ``Phi_s``) is reported as ``loeb``. For ``N(A)`` and a ``G``
   crossing the negative real axis this is the classical rule (stable when ``-1/N`` moves out of
   the region encircled by ``G`` as A grows).
4. Reliability (filter hypothesis): ``filter_n = |G(jnw)|/|G(jw)|`` and the element's own
   harmonic content ``h_n = |c_n|/|c_1|`` (n = 3, 5) give the relative size of the harmonics fed
   back, ``r_n = filter_n h_n``; ``distortion = sqrt(r_3² + r_5²)`` and the estimate is flagged
   ``reliable`` when ``distortion < RELIABILITY_THRESHOLD`` (0.1). The numbers are in the result.

5. Validity: ``passive`` says the element absorbs energy at the root: the work it takes from the
   motion per cycle, ``pi A_x² Im N_x`` (position-input form; for velocity input
   ``N_x = j w N_v``), is >= 0 (within :data:`PASSIVITY_RTOL` of ``|N|``). ``valid`` requires a
   finite root with ``|1 + G N|`` <= :data:`VALID_RESIDUAL`, inside the describing function's
   own domain (a table's tabulated range, the printed eq. 23's ``A > Z_b``), and, for a friction
   element (a force on the mass, which cannot supply energy), ``passive``. A textbook
   input-output element (a relay with hysteresis, backlash) may have ``Im N < 0`` and still be
   valid: it is not a force on a mass and may be powered. ``invalid_reason`` says what failed.

"No intersection" is a result (:class:`NoIntersection`), with a one-line reason. When the closest
approach of ``G`` and ``-1/N`` lies on (or within one grid cell of) an edge of the box, or the
valley of ``|1 + G N|`` runs into an edge (the edge's least value within :data:`EDGE_RTOL` of the
closest approach's: canudas1995's lies two cells inside the ``omega_min`` edge, on such a valley),
:func:`predict_scenario` extends the box that way (x :data:`BOX_EXTENSION_FACTOR`, at most
:data:`MAX_BOX_EXTENSIONS` times per edge) and scans again; if it is still there,
``NoIntersection.on_edge`` names the edge: the verdict then says nothing about just beyond it.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline, RectBivariateSpline

from lc_monitor.describing import (
    Element,
    Input,
    check_input,
    make_element,
    numerical_df,
)
from lc_monitor.loop import LoopModel, scenario_loops

RELIABILITY_THRESHOLD = 0.1
PASSIVITY_RTOL = 1e-6
"""``Im N_x >= -PASSIVITY_RTOL |N_x|`` counts as passive (a memoryless element's numerical DF has
``Im N`` at round-off level, not exactly 0)."""
VALID_RESIDUAL = 1e-6
"""Largest ``|1 + G N|`` at a root for it to count as a solution (Newton ends near 1e-12)."""
BOX_EXTENSION_FACTOR = 10.0
EDGE_RTOL = 0.05
"""A closest approach is on an edge when the edge's least ``|1 + G N|`` is within this fraction of
it (its valley runs into the edge), or when it is within one grid cell of the edge."""
MAX_BOX_EXTENSIONS = 2
"""Box extensions per edge when the closest approach of a no-intersection sits on that edge."""
EDGES = ("amplitude_min", "amplitude_max", "omega_min", "omega_max")
DEFAULT_BOX: dict[str, tuple[float, float]] = {"amplitude": (1e-4, 1.0), "omega": (0.03, 30.0)}


# ---------------------------------------------------------------------------------------------
# Describing-function sources
# ---------------------------------------------------------------------------------------------


class DFSource:
    """``N(A, w)`` of one element for one input, with derivatives and harmonic content.

    Subclasses implement :meth:`N`; derivatives default to central differences in ``ln A`` and
    ``ln w``.
    """

    method: str = "df"
    input: str = "position"
    rate_independent: bool = True
    label: str = ""
    model: Any = None  # the steppable element, for direct evaluation and harmonics

    def N(self, A: ArrayLike, omega: ArrayLike) -> NDArray[np.complex128]:
        raise NotImplementedError

    def dN(self, A: float, omega: float, rel: float = 1e-6) -> tuple[complex, complex]:
        """``(dN/dA, dN/dw)`` at one point."""
        fa = self.N(np.array([A * (1 + rel), A * (1 - rel)]), omega)
        dA = complex((fa[0] - fa[1]) / (2 * rel * A))
        if self.rate_independent and self.input == "position":
            return dA, 0j
        fw = self.N(A, np.array([omega * (1 + rel), omega * (1 - rel)]))
        return dA, complex((fw[0] - fw[1]) / (2 * rel * omega))

    def harmonic_ratio(self, A: float, omega: float) -> tuple[float, float] | None:
        """``(|c3|/|c1|, |c5|/|c1|)`` of the element at ``(A, w)``, ``None`` if unknown."""
        if self.model is None:
            return None
        r = numerical_df(self.model, A, omega, input=check_input(self.input), rtol=1e-6)
        h = r.harmonic_ratio
        return float(h[0]), float(h[1])

    def refine(self, A: float, omega: float) -> tuple[complex, complex, complex] | None:
        """Direct (non-interpolated) ``N, dN/dA, dN/dw`` at a point, or ``None``."""
        return None

    def covers(self, A: float, omega: float) -> bool:
        """Whether ``(A, w)`` (the element's input amplitude) lies in the DF's own domain."""
        return bool(np.isfinite(complex(self.N(A, omega))))


class AnalyticSource(DFSource):
    """An :class:`~lc_monitor.describing.Element` with an analytic describing function."""

    method = "df-analytic"

    def __init__(self, element: Element, input: str = "position") -> None:
        self.element = element
        self.model = element
        inp = check_input(input)
        self.input = inp
        self.rate_independent = element.rate_independent
        self.label = f"{element.name} {dict(element.params)}"
        if element.analytic(1.0, 1.0, input=inp) is None:
            raise ValueError(f"nonlinearity {element.name!r} has no analytic DF for "
                             f"input={input!r}")

    def N(self, A, omega):
        return np.asarray(self.element.analytic(A, omega, input=self.input), complex)


class FunctionSource(DFSource):
    """``N`` given as a function ``fn(A, w)`` (e.g. the paper's eq. 23 as printed)."""

    def __init__(self, fn: Callable[[Any, Any], Any], *, method: str, input: str = "position",
                 rate_independent: bool = True, label: str = "", model: Any = None) -> None:
        self.fn, self.method, self.input = fn, method, check_input(input)
        self.rate_independent, self.label, self.model = rate_independent, label, model

    def N(self, A, omega):
        A, omega = np.broadcast_arrays(np.asarray(A, float), np.asarray(omega, float))
        return np.asarray(self.fn(A, omega), complex)


class TableSource(DFSource):
    """A numerical DF tabulated on a log grid and interpolated (complex log, cubic splines).

    Always tabulated for position input (in ``A`` only for rate-independent models): a velocity
    input ``v = A sin wt`` is the motion ``x = (A/w) sin(wt - pi/2)``, so for any model, with or
    without memory or rate dependence, ``N_v(A, w) = N_x(A/w, w) / (j w)`` exactly.
    """

    method = "df-numerical"

    def __init__(self, model: Any, input: str, amplitudes: NDArray[np.float64],
                 omegas: NDArray[np.float64] | None, *, rtol: float = 1e-7) -> None:
        self.model = model
        self.input = check_input(input)
        self.rate_independent = bool(getattr(model, "rate_independent", False))
        self.label = f"{getattr(model, 'name', type(model).__name__)} (numerical DF)"
        self.rtol = rtol
        t0 = time.perf_counter()
        self._via_position = self.input == "velocity"
        inp: Input = "position"
        if self.rate_independent:
            self.amplitudes = np.asarray(amplitudes, float)
            r = numerical_df(model, self.amplitudes, 1.0, input=inp, rtol=rtol)
            self.table = r.N
            self._harm = r.harmonic_ratio
            self.periodic = bool(np.all(r.periodic))
            self._spl = self._fit1(self.amplitudes, r.N)
        else:
            assert omegas is not None
            self.amplitudes = np.asarray(amplitudes, float)
            self.omegas = np.asarray(omegas, float)
            AA, WW = np.meshgrid(self.amplitudes, self.omegas, indexing="ij")
            r = numerical_df(model, AA, WW, input=inp, rtol=rtol)
            self.table = r.N
            self._harm = r.harmonic_ratio
            self.periodic = bool(np.all(r.periodic))
            L = np.log(r.N)
            ph = np.unwrap(np.unwrap(L.imag, axis=0), axis=1)
            la, lw = np.log(self.amplitudes), np.log(self.omegas)
            self._spl2 = (RectBivariateSpline(la, lw, L.real), RectBivariateSpline(la, lw, ph))
        self.build_time = time.perf_counter() - t0

    @staticmethod
    def _fit1(A: NDArray[np.float64], N: NDArray[np.complex128]):
        if np.all(np.abs(N) > 0):
            L = np.log(N)
            la = np.log(A)
            return ("log", CubicSpline(la, L.real), CubicSpline(la, np.unwrap(L.imag)))
        return ("lin", CubicSpline(np.log(A), N.real), CubicSpline(np.log(A), N.imag))

    def _n1(self, A):
        kind, sr, si = self._spl
        la = np.log(np.clip(A, self.amplitudes[0], self.amplitudes[-1]))
        if kind == "log":
            return np.exp(sr(la) + 1j * si(la))
        return sr(la) + 1j * si(la)

    def _nx(self, A, omega):
        if self.rate_independent:
            return self._n1(A)
        la = np.log(np.clip(A, self.amplitudes[0], self.amplitudes[-1]))
        lw = np.log(np.clip(omega, self.omegas[0], self.omegas[-1]))
        sr, si = self._spl2
        return np.exp(sr.ev(la, lw) + 1j * si.ev(la, lw))

    def N(self, A, omega):
        A, omega = np.broadcast_arrays(np.asarray(A, float), np.asarray(omega, float))
        if self._via_position:
            # same motion, phase referred to v: N_v(A, w) = N_x(A/w, w) / (j w), exact
            return self._nx(A / omega, omega) / (1j * omega)
        return self._nx(A, omega)

    def covers(self, A: float, omega: float) -> bool:
        """Whether ``(A, w)`` lies inside the tabulated range."""
        a = A / omega if self._via_position else A
        ok = bool(self.amplitudes[0] <= a <= self.amplitudes[-1])
        if not self.rate_independent:
            ok = ok and self.omegas[0] <= omega <= self.omegas[-1]
        return bool(ok)

    def refine(self, A: float, omega: float, rel: float = 1e-5):
        pts_A = np.array([A, A * (1 + rel), A * (1 - rel), A, A])
        pts_w = np.array([omega, omega, omega, omega * (1 + rel), omega * (1 - rel)])
        if self.rate_independent and self.input == "position":
            pts_A, pts_w = pts_A[:3], np.ones(3)
        r = numerical_df(self.model, pts_A, pts_w, input=check_input(self.input),
                         rtol=min(self.rtol, 1e-8))
        n = r.N
        dA = (n[1] - n[2]) / (2 * rel * A)
        dW = 0j if n.size == 3 else (n[3] - n[4]) / (2 * rel * omega)
        return complex(n[0]), complex(dA), complex(dW)


_TABLES: OrderedDict[tuple, TableSource] = OrderedDict()
_TABLES_MAX = 16  # bounded memory: a table is ~10^4 complex numbers plus splines


def table_source(model: Any, input: str, box: dict[str, tuple[float, float]], *,
                 per_decade: int = 10, rtol: float = 1e-4) -> TableSource:
    """The tabulated DF of ``model`` for ``input`` covering ``box`` (cached by parameters).

    The cache key is the model name and full parameter set, the input and the grid, so a gain
    change (which changes only ``G``) re-uses the table.
    """
    a_lo, a_hi = box["amplitude"]
    w_lo, w_hi = box["omega"]
    rate_ind = bool(getattr(model, "rate_independent", False))
    key = (getattr(model, "name", type(model).__name__),
           tuple(sorted(dict(getattr(model, "params", {})).items())), a_lo, a_hi,
           None if rate_ind else (w_lo, w_hi), per_decade, rtol)
    if key in _TABLES:
        _TABLES.move_to_end(key)
        src = _TABLES[key]
    else:
        na = max(8, math.ceil(per_decade * math.log10(a_hi / a_lo)) + 1)
        amps = np.geomspace(a_lo / 1.05, a_hi * 1.05, na)
        omegas = None
        if not rate_ind:
            nw = max(6, math.ceil(per_decade * 0.75 * math.log10(w_hi / w_lo)) + 1)
            omegas = np.geomspace(w_lo / 1.05, w_hi * 1.05, nw)
        src = TableSource(model, "position", amps, omegas, rtol=rtol)
        _TABLES[key] = src
        while len(_TABLES) > _TABLES_MAX:
            _TABLES.popitem(last=False)
    return src if input == "position" else _retag(src, input)


def _retag(src: TableSource, input: str) -> TableSource:
    """A velocity-input view of a position table (shares the data)."""
    view = object.__new__(TableSource)
    view.__dict__.update(src.__dict__)
    view.input = input
    view._via_position = input == "velocity"
    return view


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LimitCycleEstimate:
    """One predicted limit cycle (a solution of ``1 + G(jw) N(A, w) = 0``)."""

    amplitude: float
    """Amplitude of the element's input (position or velocity, in the loop's units)."""
    omega: float
    """Angular frequency [rad/s]."""
    period: float
    """``2 pi / omega`` [s]."""
    stable: bool
    """Loeb criterion verdict."""
    reliable: bool
    """Filter hypothesis satisfied (``distortion < RELIABILITY_THRESHOLD``)."""
    method: str
    """``df-analytic``, ``df-numerical``, ``df-paper-eq23`` ..."""
    input: str
    """``"position"`` or ``"velocity"``."""
    position_amplitude: float
    """Position amplitude (``amplitude / omega`` for velocity input)."""
    loeb: float
    """Normalised Loeb value in [-1, 1]; > 0 stable."""
    N: complex
    G: complex
    residual: float
    """``|1 + G N|`` at the reported point."""
    filter_3: float
    filter_5: float
    harmonic_3: float
    harmonic_5: float
    distortion: float
    passive: bool
    """The element absorbs energy at the root: ``Im N_x >= 0`` (see the module docstring)."""
    valid: bool
    """Finite, converged, inside the DF's domain and, for a friction element, passive."""
    invalid_reason: str
    """Why ``valid`` is False (empty when valid)."""
    label: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (complex numbers as ``[re, im]``)."""
        d = asdict(self)
        for k in ("N", "G"):
            d[k] = [float(d[k].real), float(d[k].imag)]
        for k, v in list(d.items()):
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


@dataclass(frozen=True)
class NoIntersection:
    """No solution of ``1 + G N = 0`` in the box, with a one-line reason."""

    method: str
    input: str
    reason: str
    closest_amplitude: float
    closest_omega: float
    closest_residual: float
    label: str = ""
    on_edge: str | None = None
    """The box edge(s) the closest approach lies on after the extensions (``"omega_min"``,
    ``"amplitude_max"``, ..., joined by ``+`` at a corner), ``None`` when it lies inside."""
    box: dict[str, tuple[float, float]] = field(default_factory=dict)
    """The box actually searched (after any extensions)."""
    extensions: int = 0
    """How many times the box was extended (x :data:`BOX_EXTENSION_FACTOR` per edge and step)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict."""
        d = asdict(self)
        d["box"] = {k: list(v) for k, v in self.box.items()}
        return d


@dataclass(frozen=True)
class PredictionResult:
    """All predictions of a scenario (or of one G/N pair)."""

    scenario: str
    estimates: tuple[LimitCycleEstimate, ...]
    no_intersection: tuple[NoIntersection, ...]
    box: dict[str, tuple[float, float]]
    loops: dict[str, LoopModel] = field(repr=False, default_factory=dict)
    sources: tuple[DFSource, ...] = field(repr=False, default=())
    elapsed: float = 0.0
    position_unit: str = ""
    """Unit of the position amplitudes (``m``, ``rad``; ``""`` for a dimensionless loop)."""
    velocity_unit: str = ""
    """Unit of velocity (``m/s``, ``rad/s``; ``""`` for a dimensionless loop)."""
    force_unit: str = ""
    """Unit of the friction force (``N``, ``N·m``; ``""`` for a dimensionless loop)."""
    notes: tuple[str, ...] = ()
    """What the describing functions' loop leaves out of the scenario's PID."""

    def to_dict(self) -> dict[str, Any]:
        """``{"scenario", "predictions": [...], "no_intersection": [...], "box", ...}``."""
        return {
            "notes": list(self.notes),
            "scenario": self.scenario,
            "predictions": [e.to_dict() for e in self.estimates],
            "no_intersection": [n.to_dict() for n in self.no_intersection],
            "box": {k: list(v) for k, v in self.box.items()},
            "loops": {k: v.to_dict() for k, v in self.loops.items()},
            "elapsed": self.elapsed,
            "position_unit": self.position_unit,
        }


# ---------------------------------------------------------------------------------------------
# Root finding
# ---------------------------------------------------------------------------------------------


def _check_box(box: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for key in ("amplitude", "omega"):
        if key not in box:
            raise ValueError(f"box needs '{key}': [lo, hi], got box={box!r}")
        lo, hi = (float(v) for v in box[key])
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"box.{key} must satisfy 0 < lo < hi (non-empty), got "
                             f"box.{key}=[{lo}, {hi}]")
        out[key] = (lo, hi)
    return out


_QUADRANTS = {
    (True, True): "upper-right quadrant",
    (False, True): "upper-left quadrant",
    (False, False): "lower-left quadrant",
    (True, False): "lower-right quadrant",
}


def _quadrants(z: NDArray[np.complex128]) -> set[tuple[bool, bool] | str]:
    """Open quadrants (as (Re>0, Im>0)) and axes (as names) that the points ``z`` occupy."""
    z = z[np.isfinite(z)]
    scale = np.max(np.abs(z)) if z.size else 0.0
    z = z[np.abs(z) > 1e-9 * max(scale, 1e-300)]
    out: set[tuple[bool, bool] | str] = set()
    for r, i in zip(z.real, z.imag, strict=True):
        m = math.hypot(r, i)
        if abs(i) <= 1e-9 * m:
            out.add("positive real axis" if r > 0 else "negative real axis")
        elif abs(r) <= 1e-9 * m:
            out.add("positive imaginary axis" if i > 0 else "negative imaginary axis")
        else:
            out.add((bool(r > 0), bool(i > 0)))
    return out


def _region_name(q: tuple[bool, bool] | str) -> str:
    return q if isinstance(q, str) else _QUADRANTS[q]


def _meets(qn: set, qg: set) -> bool:
    """Whether a locus in regions ``qn`` can meet a curve visiting regions ``qg``."""
    if qn & qg:
        return True
    axes = {"positive real axis": [(True, True), (True, False)],
            "negative real axis": [(False, True), (False, False)],
            "positive imaginary axis": [(True, True), (False, True)],
            "negative imaginary axis": [(True, False), (False, False)]}
    # a continuous G passing between the two quadrants beside an axis crosses that axis
    for a, (q1, q2) in axes.items():
        if a in qn and q1 in qg and q2 in qg:
            return True
    return False



def _finite_min(values: NDArray[np.float64]) -> float:
    """Smallest finite value; inf when there is none (an edge of the box where 1 + G N is
    undefined everywhere, e.g. N beyond the float range, holds no minimum)."""
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else math.inf

def find_limit_cycles(
    G: LoopModel,
    source: DFSource,
    box: dict[str, tuple[float, float]],
    *,
    n_amplitude: int = 160,
    n_omega: int = 240,
    polish: bool = True,
    require_passive: bool = False,
    unit: str = "",
) -> tuple[list[LimitCycleEstimate], NoIntersection | None]:
    """All solutions of ``1 + G(jw) N(A, w) = 0`` with ``A`` (position amplitude) and ``w`` in box.

    Parameters
    ----------
    G
        The linear part for the source's input.
    source
        The describing function.
    box
        ``{"amplitude": (lo, hi), "omega": (lo, hi)}``; the amplitude is the *position* amplitude
        (for velocity input the element sees ``w A``), so both inputs are searched over the same
        motions.
    n_amplitude, n_omega
        Scan grid size (log-spaced).
    polish
        Re-solve with direct numerical DF evaluations when the source is a table.
    require_passive
        The element is a friction force on the mass: a root where it would supply energy
        (``passive`` False) is not ``valid``.
    unit
        Unit of the position amplitude in the messages (``""``: dimensionless).

    Returns
    -------
    (estimates, no_intersection)
        ``no_intersection`` is ``None`` when at least one root was found.

    Raises
    ------
    ValueError
        On an empty or invalid box.
    """
    box = _check_box(box)
    if G.input != source.input:
        raise ValueError(f"G is for input={G.input!r} but the DF for input={source.input!r}")
    vel = source.input == "velocity"
    la_lo, la_hi = np.log(box["amplitude"])
    lw_lo, lw_hi = np.log(box["omega"])
    la = np.linspace(la_lo, la_hi, n_amplitude)
    lw = np.linspace(lw_lo, lw_hi, n_omega)
    if G.dt is not None:  # stay below the Nyquist frequency of a sampled loop
        lw = lw[lw < math.log(0.999 * G.nyquist_omega)]
        if lw.size < 2:
            raise ValueError("box.omega lies above the Nyquist frequency of the sampled loop")
    Xg, Wg = np.exp(la)[:, None], np.exp(lw)[None, :]
    Ain = Xg * Wg if vel else np.broadcast_to(Xg, (la.size, lw.size))
    Nn = source.N(Ain, np.broadcast_to(Wg, Ain.shape))
    Gw = G(np.exp(lw))
    Phi = 1.0 + Gw[None, :] * Nn

    def sign_change(f):
        s = np.sign(f)
        c = np.stack([s[:-1, :-1], s[1:, :-1], s[:-1, 1:], s[1:, 1:]])
        return (c.max(axis=0) > 0) & (c.min(axis=0) < 0)

    cand = np.argwhere(sign_change(Phi.real) & sign_change(Phi.imag))

    def phi_and_jac(u, v, direct=False):
        X, w = math.exp(u), math.exp(v)
        A = X * w if vel else X
        g, dg = complex(G(w)), complex(G.derivative(w))
        ref = source.refine(A, w) if direct else None
        if ref is not None:
            n, nA, nW = ref
        else:
            n = complex(source.N(A, w))
            nA, nW = source.dN(A, w)
        # d/du at fixed v: dA/du = A; d/dv: dw/dv = w and, for velocity input, dA/dv = A too.
        phi = 1.0 + g * n
        phi_u = g * nA * A
        phi_v = (dg * n + g * nW) * w + (g * nA * A if vel else 0.0)
        return phi, phi_u, phi_v, n, g

    roots: list[tuple[float, float]] = []
    du, dv = la[1] - la[0], lw[1] - lw[0]
    for i, j in cand:
        u, v = la[i] + 0.5 * du, lw[j] + 0.5 * dv
        ok = False
        for _ in range(60):
            phi, pu, pv, _, _ = phi_and_jac(u, v)
            J = np.array([[pu.real, pv.real], [pu.imag, pv.imag]])
            try:
                step = np.linalg.solve(J, [-phi.real, -phi.imag])
            except np.linalg.LinAlgError:
                break
            lim = 4.0 * max(du, dv)
            nrm = float(np.hypot(*step))
            if nrm > lim:
                step = step * (lim / nrm)
            u, v = u + step[0], v + step[1]
            if nrm < 1e-13:
                ok = True
                break
        if not ok and abs(phi_and_jac(u, v)[0]) > 1e-9:
            continue
        roots.append((u, v))
    # Polish with direct evaluations (tables), then deduplicate and keep those in the box.
    out_roots: list[tuple[float, float]] = []
    for u, v in roots:
        if polish and isinstance(source, TableSource):
            for _ in range(6):
                phi, pu, pv, _, _ = phi_and_jac(u, v, direct=True)
                J = np.array([[pu.real, pv.real], [pu.imag, pv.imag]])
                step = np.linalg.solve(J, [-phi.real, -phi.imag])
                u, v = u + step[0], v + step[1]
                if float(np.hypot(*step)) < 1e-11:
                    break
        eps = 1e-9
        if not (la[0] - eps <= u <= la[-1] + eps and lw[0] - eps <= v <= lw[-1] + eps):
            continue
        if any(abs(u - a) < 1e-6 and abs(v - b) < 1e-6 for a, b in out_roots):
            continue
        out_roots.append((u, v))
    estimates = []
    for u, v in sorted(out_roots):
        direct = polish and isinstance(source, TableSource)
        phi, pu, pv, n, g = phi_and_jac(u, v, direct=direct)
        # Loeb: stable iff Re(Phi_A conj(Phi_s)) > 0 with Phi_s = -j Phi_w; in (ln A, ln w) the
        # positive factors A and w do not change the sign. For velocity input Phi_v carries
        # dA/dv = A; the amplitude perturbation at fixed w is Phi_u.
        pw = pv - (pu if vel else 0.0)
        s_val = (pu * 1j * np.conj(pw)).real
        loeb = float(s_val / max(abs(pu) * abs(pw), 1e-300))
        X, w = math.exp(u), math.exp(v)
        A = X * w if vel else X
        g1 = abs(g)
        w3, w5 = 3 * w, 5 * w
        f3 = float(abs(G(w3)) / g1) if w3 < G.nyquist_omega else math.inf
        f5 = float(abs(G(w5)) / g1) if w5 < G.nyquist_omega else math.inf
        hr = source.harmonic_ratio(A, w)
        h3, h5 = (math.nan, math.nan) if hr is None else hr
        dist = math.hypot(f3 * h3, f5 * h5) if hr is not None else math.nan
        passive, valid, why = _validity(source, A, w, complex(n), float(abs(phi)), vel,
                                        require_passive, unit)
        estimates.append(LimitCycleEstimate(
            amplitude=A, omega=w, period=2 * math.pi / w, stable=loeb > 0,
            reliable=bool(math.isfinite(dist) and dist < RELIABILITY_THRESHOLD),
            method=source.method, input=source.input, position_amplitude=X, loeb=loeb,
            N=complex(n), G=complex(g), residual=float(abs(phi)), filter_3=f3, filter_5=f5,
            harmonic_3=h3, harmonic_5=h5, distortion=dist, passive=passive, valid=valid,
            invalid_reason=why, label=source.label,
        ))
    if estimates:
        return estimates, None
    k = np.unravel_index(np.argmin(np.abs(Phi)), Phi.shape)
    ca, cw = float(np.exp(la[k[0]])), float(np.exp(lw[k[1]]))
    # On an edge: the closest grid point is within one cell of it, or the valley of |1 + G N|
    # reaches it (the edge's own minimum is within EDGE_RTOL of the closest approach's).
    mag = np.abs(Phi)
    m0 = float(mag[k])
    edges = [name for name, idx, line in (
        ("amplitude_min", k[0] <= 1, mag[0, :]), ("amplitude_max", k[0] >= la.size - 2, mag[-1, :]),
        ("omega_min", k[1] <= 1, mag[:, 0]), ("omega_max", k[1] >= lw.size - 2, mag[:, -1]))
        if idx or _finite_min(line) <= (1.0 + EDGE_RTOL) * m0]
    on_edge = "+".join(edges) or None
    u = f" {unit}" if unit else ""
    inv = -1.0 / Nn[np.abs(Nn) > 0]
    qn, qg = _quadrants(inv.ravel()), _quadrants(Gw)
    name = "G_x" if source.input == "position" else "G_v"
    wr = f"w in [{math.exp(lw[0]):.3g}, {math.exp(lw[-1]):.3g}] rad/s"
    if not qn:
        reason = "N is zero over the whole box (the element never responds), so 1 + G N != 0"
    elif not _meets(qn, qg):
        where = " and ".join(sorted(_region_name(q) for q in qn))
        reason = (f"{name}(jw) never enters the {where} where -1/N lies "
                  f"({wr}, A in [{box['amplitude'][0]:.3g}, {box['amplitude'][1]:.3g}]{u})")
    else:
        reason = (f"{name}(jw) and -1/N share a quadrant but do not cross in the box; closest "
                  f"|1+GN| = {float(np.abs(Phi[k])):.3g} at A = {ca:.4g}{u}, w = {cw:.4g} rad/s")
    return [], NoIntersection(method=source.method, input=source.input, reason=reason,
                              closest_amplitude=ca, closest_omega=cw,
                              closest_residual=float(np.abs(Phi[k])), label=source.label,
                              on_edge=on_edge, box=dict(box))


def _validity(source: DFSource, A: float, omega: float, n: complex, residual: float, vel: bool,
              require_passive: bool, unit: str) -> tuple[bool, bool, str]:
    """``(passive, valid, invalid_reason)`` of a root (see the module docstring)."""
    nx = n * 1j * omega if vel else n  # N_x = j w N_v: the same motion, phase referred to x
    passive = bool(math.isfinite(nx.imag) and nx.imag >= -PASSIVITY_RTOL * abs(nx))
    why: list[str] = []
    if not (math.isfinite(A) and math.isfinite(omega) and np.isfinite(n)):
        why.append("not finite")
    elif residual > VALID_RESIDUAL:
        why.append(f"|1+GN| = {residual:.3g} > {VALID_RESIDUAL:g}: not converged")
    elif not source.covers(A, omega):
        why.append("outside the describing function's domain")
    if require_passive and not passive:
        X = A / omega if vel else A
        energy = math.pi * X * X * nx.imag
        why.append(f"Im N_x = {nx.imag:.4g} < 0: the friction element would supply "
                   f"{-energy:.3g} J per cycle (not passive)")
    return passive, not why, "; ".join(why)


# ---------------------------------------------------------------------------------------------
# Scenarios
# ---------------------------------------------------------------------------------------------


def scenario_sources(scenario: Any, inputs: Sequence[str], box: dict[str, tuple[float, float]],
                     *, paper_eq23: bool = True) -> list[DFSource]:
    """The describing functions to try for a scenario (numerical, analytic, the paper's eq. 23)."""
    if scenario.nonlinearity is not None:
        name, params = scenario.nonlinearity
        el = make_element(name, **params)
        if el.analytic(1.0, 1.0, input="position") is not None:
            return [AnalyticSource(el, "position")]
        return [table_source(el, "position", box)]
    model = scenario.make_friction()
    out: list[DFSource] = []
    for inp in inputs:
        out.append(table_source(model, inp, box))
    if paper_eq23 and getattr(model, "name", "") == "paper" and "position" in inputs:
        from lc_monitor import paper_audit as paper_df

        p = dict(model.params)
        out.append(FunctionSource(
            lambda A, w: paper_df.eq23_printed(A, F_s=p["F_s"], Z_b=p["Z_b"], out_of_range="nan"),
            method="df-paper-eq23", input="position", rate_independent=True,
            label="paper eq. 23 as printed", model=model))
    return out


def _extend(box: dict[str, tuple[float, float]], edges: Sequence[str], G: LoopModel
            ) -> dict[str, tuple[float, float]] | None:
    """The box grown x :data:`BOX_EXTENSION_FACTOR` past ``edges``; ``None`` if it cannot grow
    (only the Nyquist frequency of a sampled loop bounds it from outside)."""
    out = dict(box)
    grown = False
    for edge in edges:
        key, side = edge.rsplit("_", 1)
        lo, hi = out[key]
        if side == "min":
            out[key] = (lo / BOX_EXTENSION_FACTOR, hi)
            grown = True
        elif key == "amplitude" or hi < 0.999 * G.nyquist_omega:
            out[key] = (lo, min(hi * BOX_EXTENSION_FACTOR, 0.999 * G.nyquist_omega))
            grown = True
    return out if grown else None


def _solve_extending(G: LoopModel, source: DFSource, box: dict[str, tuple[float, float]], *,
                     polish: bool, require_passive: bool, unit: str
                     ) -> tuple[list[LimitCycleEstimate], NoIntersection | None, DFSource]:
    """:func:`find_limit_cycles`, extending the box while the closest approach is on an edge.

    Each extension keeps the scan's grid density per decade; a table source is re-tabulated on
    the extended box. Returns the estimates, the final no-intersection and the source used.
    """
    def points(key: str, n: int) -> int:  # n points on the original box, same density
        span = math.log(cur[key][1] / cur[key][0]) / math.log(box[key][1] / box[key][0])
        return n if cur[key] == box[key] else max(n, math.ceil(n * span))

    cur, steps = box, {e: 0 for e in EDGES}
    total = 0
    first_edge = ""
    while True:
        n_a, n_w = points("amplitude", 160), points("omega", 240)
        est, miss = find_limit_cycles(G, source, cur, n_amplitude=n_a, n_omega=n_w,
                                      polish=polish, require_passive=require_passive, unit=unit)
        if miss is None or miss.on_edge is None:
            break
        edges = [e for e in miss.on_edge.split("+") if steps[e] < MAX_BOX_EXTENSIONS]
        nxt = _extend(cur, edges, G) if edges else None
        if nxt is None:
            break
        for e in edges:
            steps[e] += 1
        first_edge = first_edge or miss.on_edge
        total += 1
        cur = nxt
        if isinstance(source, TableSource):
            source = table_source(source.model, source.input, cur)
    if miss is not None:
        reason = miss.reason
        if miss.on_edge is not None:
            reason += (f"; this closest approach lies on the box's {miss.on_edge} edge"
                       f"{f' after {total} extension(s)' if total else ''}: the scan says "
                       "nothing about just beyond it")
        elif total:
            reason += (f" (the closest approach in the scenario's box lay on its {first_edge} "
                       f"edge; box extended x{BOX_EXTENSION_FACTOR:g} {total} time(s))")
        miss = replace(miss, reason=reason, extensions=total)
    return est, miss, source


def predict_scenario(scenario: Any, *, inputs: Sequence[str] = ("position", "velocity"),
                     sampled: bool = False, box: dict[str, tuple[float, float]] | None = None,
                     paper_eq23: bool = True, polish: bool = True) -> PredictionResult:
    """Predict the limit cycles of a scenario with every applicable describing function.

    Parameters
    ----------
    scenario
        A :class:`lc_monitor.scenario.Scenario` (mass + PID + friction, or a textbook
        ``linear_plant`` + ``nonlinearity``).
    inputs
        Friction inputs to analyse (``"position"``, ``"velocity"``); a textbook case has one.
    sampled
        Use the sampled controller (ZOH, discrete PID at the control period).
    box
        Search box (position amplitude [m], omega [rad/s]); default the scenario's ``box`` or
        :data:`DEFAULT_BOX`.
    paper_eq23
        For the ``paper`` model, also solve with the paper's eq. 23 as printed.
    polish
        Polish table roots with direct numerical DF evaluations.

    Returns
    -------
    PredictionResult

    Raises
    ------
    ValueError
        On an unknown input, an empty box, or an invalid scenario.

    Examples
    --------
    >>> from lc_monitor.scenario import load_scenario
    >>> r = predict_scenario(load_scenario("textbook-saturation"))
    >>> e = r.estimates[0]
    >>> round(e.amplitude, 3), round(e.omega, 3), e.stable
    (3.344, 1.414, True)
    """
    t0 = time.perf_counter()
    for inp in inputs:
        check_input(inp)
    if not inputs:
        raise ValueError("inputs must name at least one of 'position', 'velocity', got inputs=()")
    bx = _check_box(box or scenario.box or DEFAULT_BOX)
    textbook = scenario.linear_plant is not None
    loops = scenario_loops(scenario, inputs=("position",) if textbook else tuple(inputs),
                           sampled=sampled)
    sources = scenario_sources(scenario, tuple(loops), bx, paper_eq23=paper_eq23)
    unit = scenario.units.position
    estimates: list[LimitCycleEstimate] = []
    misses: list[NoIntersection] = []
    for k, src in enumerate(sources):
        est, miss, src = _solve_extending(loops[src.input], src, bx, polish=polish,
                                          require_passive=not textbook, unit=unit)
        sources[k] = src
        estimates.extend(est)
        if miss is not None:
            misses.append(miss)
    return PredictionResult(
        scenario=scenario.name, estimates=tuple(estimates),
        no_intersection=tuple(misses), box=bx, loops=loops, sources=tuple(sources),
        elapsed=time.perf_counter() - t0, position_unit=unit,
        velocity_unit=scenario.units.velocity, force_unit=scenario.units.force,
        notes=_df_notes(scenario),
    )


def _df_notes(scenario: Any) -> tuple[str, ...]:
    """The PID features the describing functions' linear loop ``G`` does not contain (the
    exact orbit models them)."""
    g = getattr(scenario, "gains", None)
    if g is None:
        return ()
    left = [f"pid.{k}" for k in g.switching_terms]
    if not left:
        return ()
    return (f"the describing functions' loop G is the PID without {' and '.join(left)} (a "
            f"second nonlinearity); the exact orbit includes {'it' if len(left) == 1 else 'them'}",)


# ---------------------------------------------------------------------------------------------
# All predictions of a cycle: exact orbit, stick-slip map, describing function
# ---------------------------------------------------------------------------------------------

ORBIT_METHOD = "exact-orbit"
"""Method name of the exact periodic orbit (shooting, :func:`lc_monitor.orbit.find_orbit`)."""
STICK_SLIP_METHOD = "stick-slip-map"
"""Method name of the stick-slip event map (:func:`lc_monitor.stickslip.stick_slip_cycle`)."""
ORBIT_START_TIME = 200.0
"""Longest start-up simulation of the continuous loop, s, when the stick-slip map cannot seed
the shooting: with at most ``ORBIT_MAX_ITERATIONS`` Newton steps (a period each, plus the
Jacobian's columns) this bounds the orbit's cost (well under a second for the shipped
scenarios)."""
ORBIT_MAX_ITERATIONS = 20


@dataclass(frozen=True)
class CyclePredictions:
    """Every prediction of a scenario's cycle, each labelled by its method.

    ``orbit`` (the exact periodic orbit with its Floquet multipliers: the headline where the
    model admits one) and ``stick_slip`` (the fast estimate) are ``None`` for a textbook loop,
    which has no mass/PID loop to shoot on; ``df`` is the describing-function verdict.
    """

    df: PredictionResult
    orbit: Any = None
    """:class:`lc_monitor.orbit.OrbitResult` or ``None``."""
    stick_slip: Any = None
    """:class:`lc_monitor.stickslip.StickSlipResult` or ``None``."""
    stick_slip_error: str = ""
    """Why the stick-slip map could not be applied (its ``ValueError``), else empty."""

    @property
    def error_vs_orbit(self) -> dict[str, float] | None:
        """The stick-slip map's relative error against the orbit (amplitude, period, omega),
        ``None`` unless both found a cycle."""
        o, ss = self.orbit, self.stick_slip
        if o is None or ss is None or not (o.found and ss.found):
            return None
        return {"amplitude": float(ss.amplitude / o.amplitude - 1.0),
                "period": float(ss.period / o.period - 1.0),
                "omega": float(ss.omega / o.omega - 1.0)}

    def to_dict(self) -> dict[str, Any]:
        """The :meth:`PredictionResult.to_dict` keys plus ``"orbit"`` and ``"stick_slip"``
        sections (``null`` for a textbook loop; ``stick_slip.error_vs_orbit``)."""
        d = self.df.to_dict()
        d["orbit"] = None
        if self.orbit is not None:
            d["orbit"] = {"method": ORBIT_METHOD, **self.orbit.to_dict()}
        d["stick_slip"] = None
        if self.stick_slip is not None:
            ss = self.stick_slip.to_dict()
            d["stick_slip"] = {**ss, "method": STICK_SLIP_METHOD, "description": ss["method"],
                               "error_vs_orbit": self.error_vs_orbit}
        elif self.stick_slip_error:
            d["stick_slip"] = {"method": STICK_SLIP_METHOD, "found": False,
                               "reason": self.stick_slip_error, "error_vs_orbit": None}
        return d


def predict_cycles(scenario: Any, *, progress: Callable[[str], None] | None = None,
                   **df_options: Any) -> CyclePredictions:
    """The exact orbit, the stick-slip map and the describing-function verdict of a scenario.

    Parameters
    ----------
    scenario
        A :class:`lc_monitor.scenario.Scenario`.
    progress
        Status sink of the orbit search (:func:`lc_monitor.orbit.find_orbit`).
    **df_options
        Keyword arguments of :func:`predict_scenario`.

    Returns
    -------
    CyclePredictions
        For a textbook loop only the DF part is filled in.

    Raises
    ------
    ValueError
        From :func:`predict_scenario`.
    """
    df = predict_scenario(scenario, **df_options)
    if scenario.linear_plant is not None or \
            scenario.nonlinearity is not None:
        return CyclePredictions(df=df)
    from lc_monitor.orbit import find_orbit
    from lc_monitor.stickslip import stick_slip_cycle

    orbit = find_orbit(scenario, waveform_points=0, start_time=ORBIT_START_TIME,
                       max_iterations=ORBIT_MAX_ITERATIONS, progress=progress)
    try:
        ss, why = stick_slip_cycle(scenario), ""
    except ValueError as err:  # e.g. no integral action: the map does not apply
        ss, why = None, str(err)
    return CyclePredictions(df=df, orbit=orbit, stick_slip=ss, stick_slip_error=why)


# ---------------------------------------------------------------------------------------------
# Plot
# ---------------------------------------------------------------------------------------------


def plot_prediction(result: PredictionResult, path: str | None = None, *, ax: Any = None,
                    input: str | None = None, n_marks: int = 6) -> Any:
    """Nyquist plot of ``G`` with the ``-1/N`` locus (amplitude marks) and the intersections.

    The loop is written as its polynomials in the legend (under the plot); a few amplitudes of
    each locus (the decades of the box, at most ``n_marks``) are marked and labelled with their
    unit where a label fits without covering another (:func:`lc_monitor.plotting.place_labels`);
    the predicted cycles are marked (square, red = stable, blue = unstable) and labelled first.

    Parameters
    ----------
    result
        From :func:`predict_scenario`.
    path
        Save the figure there (PNG/SVG by extension) when given.
    ax
        Draw into this matplotlib axes instead of a new figure.
    input
        Only this input's loop and loci (default: all, one subplot per input).
    n_marks
        Largest number of amplitude marks per locus.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if ax is None and path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from lc_monitor.plotting import label, legend_below, place_labels, unit_ratio

    inputs = [input] if input else list(result.loops)
    axes: list[Any]
    if ax is None:
        fig, grid = plt.subplots(1, len(inputs), figsize=(6.4 * len(inputs), 6.6), squeeze=False,
                                 layout="constrained")
        axes = list(grid[0])
    else:
        fig, axes = ax.figure, [ax]
    w_lo, w_hi = result.box["omega"]
    a_lo, a_hi = result.box["amplitude"]
    xu = result.position_unit
    unit = f" {xu}" if xu else ""
    # decades of the box, thinned to at most n_marks
    decades = [10.0 ** k for k in range(math.ceil(math.log10(a_lo) - 1e-9),
                                        math.floor(math.log10(a_hi) + 1e-9) + 1)]
    if len(decades) < 2:
        decades = list(np.geomspace(a_lo, a_hi, 3))
    stride = max(1, math.ceil(len(decades) / max(n_marks, 1)))
    marks = np.asarray(decades[::stride], float)
    pending: list[tuple[Any, list[tuple[float, float]], list[str], str]] = []
    for a_, inp in zip(axes, inputs, strict=False):
        G = result.loops[inp]
        w = np.geomspace(w_lo, min(w_hi, 0.999 * G.nyquist_omega), 800)
        g = G(w)
        name = G.formula if G.dt is None else G.label
        a_.plot(g.real, g.imag, "k-", lw=1.5, label=name)
        pts = [e for e in result.estimates if e.input == inp]
        extent = [np.abs(g)]
        r = float(np.nanmax(np.concatenate(extent))) * 1.2 or 1.0
        for src in (s for s in result.sources if s.input == inp):
            ws = sorted({e.omega for e in pts if e.method == src.method})
            ws = ws or [math.sqrt(w_lo * w_hi)]
            for wv in ws[:3]:
                X = np.geomspace(a_lo, a_hi, 400)
                A = X * wv if inp == "velocity" else X
                # N = 0 (no force) or NaN (outside the table) has no -1/N: those points are left
                # out of the locus, not warned about
                with np.errstate(divide="ignore", invalid="ignore"):
                    loc = -1.0 / src.N(A, np.full_like(A, wv))
                    nm = src.N(marks * wv if inp == "velocity" else marks,
                               np.full(marks.size, wv))
                    lm = -1.0 / nm
                ok = np.isfinite(loc)
                lab = f"-1/N, {src.method}" + ("" if src.rate_independent
                                                else f" at ω = {wv:.3g} rad/s")
                (line,) = a_.plot(loc.real[ok], loc.imag[ok], "--", lw=1.2, label=lab)
                seen = [(xm, z) for xm, z in zip(marks, lm, strict=True)
                        if np.isfinite(z) and abs(z.real) < r and abs(z.imag) < r]
                pending.append((a_, [(z.real, z.imag) for _, z in seen],
                                [f"A = {xm:.2g}{unit}" for xm, _ in seen], line.get_color()))
        for e in pts:
            z = e.G
            a_.plot(z.real, z.imag, "s", ms=7, mfc="none", mec="red" if e.stable else "blue")
        a_.set_xlim(-r, r)
        a_.set_ylim(-r, r)
        a_.axhline(0, color="0.8", lw=0.8)
        a_.axvline(0, color="0.8", lw=0.8)
        gu = unit_ratio(xu if inp == "position" else result.velocity_unit, result.force_unit)
        sym = "G" if G.label.startswith("H(") else ("G_x" if inp == "position" else "G_v")
        a_.set_xlabel(label(f"Re {sym}(jω)", gu))
        a_.set_ylabel(label(f"Im {sym}(jω)", gu))
        a_.set_title(f"{result.scenario}: {inp} input")
        a_.plot([], [], "s", ms=7, mfc="none", mec="red", label="predicted cycle, stable")
        if any(not e.stable for e in pts):
            a_.plot([], [], "s", ms=7, mfc="none", mec="blue", label="predicted cycle, unstable")
        legend_below(a_)
    for a_, inp in zip(axes, inputs, strict=False):
        pts = [e for e in result.estimates if e.input == inp]
        place_labels(a_, [(e.G.real, e.G.imag) for e in pts],
                     [f"{e.method}\nA = {e.position_amplitude:.4g}{unit}, ω = {e.omega:.4g} "
                      f"rad/s\n{'stable' if e.stable else 'unstable'}"
                      f"{'' if e.reliable else ', unreliable'}{'' if e.valid else ', INVALID'}"
                      for e in pts], fontsize=8)
    for a_, xy, texts, color in pending:
        placed = place_labels(a_, xy, texts, fontsize=7, color=color)
        for ann in placed:  # a mark only where its amplitude is labelled
            a_.plot(*ann.xy, "o", ms=3.5, color=color)
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig
