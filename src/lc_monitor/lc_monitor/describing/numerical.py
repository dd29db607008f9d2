"""Describing functions: analytic ones for the textbook elements, and a numerical one for any
steppable element (our friction models included), with memory and rate dependence.

Sign convention (used everywhere in lcsim)
------------------------------------------
The element is driven by ``e(t) = A sin(wt)`` in its *input variable* (position ``x`` or velocity
``v``). Its steady periodic output ``y(t)`` has the Fourier fundamental
``b1 sin(wt) + a1 cos(wt)`` with

    b1 = (1/pi) ∫_0^{2pi} y sin(theta) dtheta,   a1 = (1/pi) ∫_0^{2pi} y cos(theta) dtheta,

and the describing function is the phasor ratio

    N(A, w) = (b1 + j a1) / A.

``Re N`` is the in-phase gain, ``Im N > 0`` a phase lead. For a friction force driven in position,
the dissipated energy per cycle is ``∮F dx = pi A a1``, so a passive (dissipative) element has
``Im N > 0`` and ``-1/N`` lies in the upper-left quadrant (``b1 >= 0``); driven in velocity,
``∮F v dt = pi A b1 / w``, so ``Re N > 0`` and ``-1/N`` lies in the left half-plane. The loop is
closed as ``F = N x`` (or ``N v``) with ``1 + G(jw) N(A, w) = 0``.

Elements
--------
Every element here, and every :class:`friction_plant.models.FrictionModel`, has the same stepping
interface: ``initial_state(batch)``, ``step(state, x, v, dt) -> output`` over a leading batch axis.
Textbook elements read ``x`` (their input, whatever it is physically); friction elements read what
their law needs (Coulomb and viscous read ``v``). :func:`make_element` builds them by name.

Numerical describing function
-----------------------------
:func:`numerical_df` drives any element with ``x = X sin(psi)``, ``v = X w cos(psi)`` (``X = A`` for
position input, ``X = A/w`` for velocity input, so the motion always starts at rest position 0
moving up), steps it period by period until the output at the panel boundaries repeats to
``periodic_rtol`` (the verdict and the residual are returned), then integrates one steady period by
composite Gauss-Lobatto on panels whose edges include the input reversals (``psi = pi/2, 3pi/2``),
refined adaptively by bisection where a panel disagrees with its two halves: the panel containing a
jump of the output (relay switching, breakaway) is halved until the jump is pinned to the tolerance,
the smooth panels converge at Gauss order ``2k``. Every (amplitude, panel) pair refines on its own,
stacked along the batch axis, so one call handles many amplitudes at the cost of a few hundred
batched steps. This is what python-control's ``describing_function`` does with 100 equally spaced
samples (first order on a jump, a few percent off on a relay); here the analytic DFs are met to
1e-9 relative.

LuGre has a faster exact route (``method="auto"``, its default). Its ``z`` obeys a linear ODE for
a given input, so the half-period map ``z(0) -> z(pi)`` is affine, ``z(pi) = p + q z(0)`` with
``q = exp(-∫ sigma0 |v|/g(v) dt)``, and the odd symmetry of the model makes the periodic orbit
satisfy ``z(pi) = -z(0)``: ``z(0) = -p/(1+q)`` is solved, not settled to, and only half a period
is integrated (Radau IIA collocation, order 5 and L-stable, with step doubling; the unknown
``z(0)`` is carried through as ``z = p + q z(0)``). ``sigma1 z'`` enters the fundamental by parts
as ``jn sigma1 w ∫ z e^{-jn psi}``, so the stiff ``z'`` is never differentiated numerically.
``method="step"`` steps LuGre like every other model: the two agree to the tolerance (tested).

The paper model has one too where it saturates (:mod:`lc_monitor.describing.paper`): its
pre-slide branch is an explicit function of ``x``, the saturation point follows from the reversal
force, and the gross-sliding lag is linear, so the half cycle is quadrature of known functions
plus a fixed point in the reversal force. It agrees with
:func:`lc_monitor.paper_audit.event_driven` to 1e-12, where the stepping engine, whose
held-velocity lag steps see ``w tau`` only through the step rules, drifts to
1e-4 at ``w tau = 0.4``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from friction_plant.kernels import GMS as _GMS_KIND
from friction_plant.kernels import friction_step, stribeck_curve
from lc_monitor.describing.fourier import harmonics

Input = Literal["position", "velocity"]
INPUTS: tuple[str, ...] = ("position", "velocity")
HARMONICS: tuple[int, ...] = (1, 3, 5)
METHODS: tuple[str, ...] = ("auto", "step")


class Steppable(Protocol):
    """What :func:`numerical_df` needs: the FrictionModel stepping contract."""

    def initial_state(self, batch: int | None = None) -> NDArray[np.float64]: ...

    def step(
        self, state: NDArray[np.float64], x: NDArray[np.float64], v: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]: ...


# ---------------------------------------------------------------------------------------------
# Analytic describing functions (vectorised over A)
# ---------------------------------------------------------------------------------------------


def _amplitude(A: ArrayLike, name: str = "A") -> NDArray[np.float64]:
    a = np.asarray(A, dtype=float)
    bad = ~np.isfinite(a) | (a <= 0.0)
    if np.any(bad):
        raise ValueError(f"{name} must be finite and > 0, got {name}={a[bad].flat[0]!r}")
    return a


def _positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {rel}, got {name}={value!r}")
    return v


def _sat_fraction(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """(2/pi)(asin r + r sqrt(1-r^2)) for r = breakpoint/A, 1 for r >= 1."""
    rc = np.minimum(r, 1.0)
    return (2.0 / np.pi) * (np.arcsin(rc) + rc * np.sqrt(1.0 - rc * rc))


def df_relay(A: ArrayLike, amplitude: float = 1.0) -> NDArray[np.complex128]:
    """Ideal relay ``y = M sgn(x)``: ``N = 4M/(pi A)``.

    Parameters
    ----------
    A
        Input amplitude(s), > 0.
    amplitude
        Relay output level ``M``.

    Returns
    -------
    numpy.ndarray
        Complex ``N(A)``, same shape as ``A``.

    Raises
    ------
    ValueError
        If any ``A <= 0``.
    """
    a = _amplitude(A)
    return (4.0 * amplitude / (np.pi * a)).astype(complex)


def df_relay_hysteresis(
    A: ArrayLike, amplitude: float = 1.0, hysteresis: float = 0.1
) -> NDArray[np.complex128]:
    """Relay ``±M`` switching up at ``x = +h`` and down at ``x = -h``.

    ``N = (4M/(pi A)) (sqrt(1 - h²/A²) - j h/A)`` for ``A > h``; ``0`` for ``A <= h`` (no switching:
    the output is a constant, whose fundamental is zero).
    """
    a = _amplitude(A)
    h = _positive(hysteresis, "hysteresis")
    r = np.minimum(h / a, 1.0)
    n = (4.0 * amplitude / (np.pi * a)) * (np.sqrt(1.0 - r * r) - 1j * r)
    return np.where(a > h, n, 0.0 + 0.0j)


def df_relay_dead_zone(
    A: ArrayLike, amplitude: float = 1.0, dead_zone: float = 0.1
) -> NDArray[np.complex128]:
    """Relay with dead zone ``y = M sgn(x)`` for ``|x| > delta``, else 0.

    ``N = (4M/(pi A)) sqrt(1 - delta²/A²)`` for ``A > delta``, else 0. Peaks at
    ``A = sqrt(2) delta`` with ``2M/(pi delta)``: against a suitable ``G``, two limit cycles.
    """
    a = _amplitude(A)
    d = _positive(dead_zone, "dead_zone")
    r = np.minimum(d / a, 1.0)
    return ((4.0 * amplitude / (np.pi * a)) * np.sqrt(1.0 - r * r)).astype(complex)


def df_saturation(A: ArrayLike, limit: float = 1.0, slope: float = 1.0) -> NDArray[np.complex128]:
    """Saturation ``y = clip(slope x, -limit, limit)``.

    ``N = slope (2/pi)(asin r + r sqrt(1 - r²))`` with ``r = (limit/slope)/A``; ``slope`` for
    ``r >= 1``.
    """
    a = _amplitude(A)
    lim = _positive(limit, "limit")
    k = _positive(slope, "slope")
    return (k * _sat_fraction((lim / k) / a)).astype(complex)


def df_dead_zone(A: ArrayLike, width: float = 0.1, slope: float = 1.0) -> NDArray[np.complex128]:
    """Dead zone ``y = slope (x - delta sgn x)`` for ``|x| > delta``, else 0 (``delta = width``).

    ``N = slope (1 - (2/pi)(asin r + r sqrt(1 - r²)))``, ``r = delta/A``; 0 for ``A <= delta``.
    """
    a = _amplitude(A)
    d = _positive(width, "width")
    k = _positive(slope, "slope")
    return (k * (1.0 - _sat_fraction(d / a))).astype(complex)


def df_backlash(A: ArrayLike, width: float = 0.1) -> NDArray[np.complex128]:
    """Backlash (play) of total width ``b``: the output follows the input at ``x ∓ b/2``.

    With ``h = b/2`` and ``A > h``, ``u1 = acos(1 - 2h/A)``:
    ``b1 = (2/pi)[(A - 2h) sin u1 + A (pi - u1)/2 - A sin(2 u1)/4]``, ``a1 = -(4h/pi)(1 - h/A)``
    (phase lag); 0 for ``A <= h``.
    """
    a = _amplitude(A)
    h = 0.5 * _positive(width, "width")
    c1 = np.clip(1.0 - 2.0 * h / a, -1.0, 1.0)
    u1 = np.arccos(c1)
    b1 = (2.0 / np.pi) * (
        (a - 2.0 * h) * np.sin(u1) + a * (np.pi - u1) / 2.0 - a * np.sin(2 * u1) / 4.0
    )
    a1 = -(4.0 * h / np.pi) * (1.0 - h / a)
    return np.where(a > h, (b1 + 1j * a1) / a, 0.0 + 0.0j)


def df_coulomb(
    A: ArrayLike, F_c: float = 1.0, *, input: Input = "velocity"
) -> NDArray[np.complex128]:
    """Coulomb friction ``F = F_c sgn(v)``.

    Velocity input: ``N = 4 F_c/(pi A)``. Position input (``v = A w cos wt``, F in phase with v):
    ``N = j 4 F_c/(pi A)``, on the positive imaginary axis, independent of ``w``.
    """
    a = _amplitude(A)
    fc = _positive(F_c, "F_c", allow_zero=True)
    n = 4.0 * fc / (np.pi * a)
    return (n * (1j if check_input(input) == "position" else 1.0)).astype(complex)


def df_viscous(
    A: ArrayLike, c: float = 1.0, omega: ArrayLike = 1.0, *, input: Input = "velocity"
) -> NDArray[np.complex128]:
    """Viscous friction ``F = c v``: ``N = c`` (velocity input), ``N = j c w`` (position input)."""
    a = _amplitude(A)
    cc = _positive(c, "c", allow_zero=True)
    w = _amplitude(omega, "omega")
    if check_input(input) == "position":
        return np.broadcast_to(1j * cc * w, np.broadcast(a, w).shape).astype(complex)
    return np.full(np.broadcast(a, w).shape, cc, dtype=complex)


def check_input(input: str) -> Input:
    if input not in INPUTS:
        raise ValueError(f"input must be 'position' or 'velocity', got input={input!r}")
    return input  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------
# Steppable elements (same interface as friction_plant.models.FrictionModel)
# ---------------------------------------------------------------------------------------------


@dataclass
class Element:
    """A textbook nonlinearity with the FrictionModel stepping interface.

    Attributes
    ----------
    name
        Element name (a key of :data:`ELEMENT_NAMES`).
    params
        Its parameters, defaults filled in.
    reads
        ``"x"`` or ``"v"``: the argument of ``step`` the element responds to.
    """

    name: str
    params: Mapping[str, float]
    reads: Literal["x", "v"] = "x"
    n_state: int = 0
    rate_independent: bool = True
    breakaway_force: float = 0.0
    _analytic: Any = field(default=None, repr=False)

    def initial_state(self, batch: int | None = None) -> NDArray[np.float64]:
        """Zero state, ``(n_state,)`` or ``(batch, n_state)``; the relay starts at ``-M``."""
        shape = (self.n_state,) if batch is None else (batch, self.n_state)
        s = np.zeros(shape)
        if self.name == "relay_hysteresis":
            s[..., 0] = -1.0
        return s

    def output(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Static map for memoryless elements (``u`` = the input variable)."""
        p = self.params
        if self.name == "relay":
            return p["amplitude"] * np.sign(u)
        if self.name == "relay_dead_zone":
            return p["amplitude"] * np.sign(u) * (np.abs(u) > p["dead_zone"])
        if self.name == "saturation":
            return np.clip(p["slope"] * u, -p["limit"], p["limit"])
        if self.name == "dead_zone":
            w = p["width"]
            return p["slope"] * (u - np.clip(u, -w, w))
        if self.name == "coulomb":
            return p["F_c"] * np.sign(u)
        if self.name == "viscous":
            return p["c"] * u
        raise TypeError(f"element {self.name!r} has memory; use step()")

    def step(
        self, state: NDArray[np.float64], x: NDArray[np.float64], v: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]:
        """Advance ``state`` in place to input ``x`` (or ``v``) and return the output."""
        u = np.asarray(v if self.reads == "v" else x, dtype=float)
        p = self.params
        if self.name == "relay_hysteresis":
            s = state[:, 0]
            h = p["hysteresis"]
            s[u >= h] = 1.0
            s[u <= -h] = -1.0
            return p["amplitude"] * s.copy()
        if self.name == "backlash":
            c = state[:, 0]
            h = 0.5 * p["width"]
            np.copyto(c, np.clip(c, u - h, u + h))
            return c.copy()
        return self.output(u)

    def analytic(self, A: ArrayLike, omega: ArrayLike = 1.0, *, input: Input = "position"):
        """The analytic describing function, or ``None`` where there is none for this input.

        Textbook elements are defined for their own input (``input="position"``); Coulomb and
        viscous friction have one for both inputs.
        """
        p = dict(self.params)
        if self.name in ("coulomb", "viscous"):
            if self.name == "coulomb":
                return df_coulomb(A, p["F_c"], input=input)
            return df_viscous(A, p["c"], omega, input=input)
        if check_input(input) != "position":
            return None
        fn = _ANALYTIC[self.name]
        return np.broadcast_to(fn(A, **p), np.broadcast(np.asarray(A), np.asarray(omega)).shape)


_ANALYTIC: dict[str, Callable[..., NDArray[np.complex128]]] = {
    "relay": df_relay,
    "relay_hysteresis": df_relay_hysteresis,
    "relay_dead_zone": df_relay_dead_zone,
    "saturation": df_saturation,
    "dead_zone": df_dead_zone,
    "backlash": df_backlash,
}
_DEFAULTS: dict[str, dict[str, float]] = {
    "relay": {"amplitude": 1.0},
    "relay_hysteresis": {"amplitude": 1.0, "hysteresis": 0.1},
    "relay_dead_zone": {"amplitude": 1.0, "dead_zone": 0.1},
    "saturation": {"limit": 1.0, "slope": 1.0},
    "dead_zone": {"width": 0.1, "slope": 1.0},
    "backlash": {"width": 0.1},
    "coulomb": {"F_c": 1.0},
    "viscous": {"c": 1.0},
}
ELEMENT_NAMES: tuple[str, ...] = tuple(_DEFAULTS)


def make_element(name: str, **params: float) -> Element:
    """Build a textbook element by name.

    Parameters
    ----------
    name
        One of :data:`ELEMENT_NAMES`.
    **params
        Its parameters (see the ``df_*`` functions); missing ones take defaults.

    Returns
    -------
    Element

    Raises
    ------
    ValueError
        On an unknown name or parameter, or an invalid value.

    Examples
    --------
    >>> e = make_element("saturation", limit=1.0)
    >>> round(float(e.analytic(2.0).real), 6)
    0.608998
    """
    if name not in _DEFAULTS:
        raise ValueError(
            f"unknown nonlinearity {name!r}; expected one of {', '.join(ELEMENT_NAMES)}"
        )
    p = dict(_DEFAULTS[name])
    for key, val in params.items():
        if key not in p:
            raise ValueError(f"unknown parameter {key!r} for nonlinearity {name!r}; "
                             f"expected {', '.join(p)}")
        p[key] = float(val)
    allow_zero = {"F_c", "c"}
    for key, val in p.items():
        if key == "amplitude":
            if not math.isfinite(val):
                raise ValueError(f"amplitude must be finite, got amplitude={val!r}")
            continue
        _positive(val, key, allow_zero=key in allow_zero)
    memory = name in ("relay_hysteresis", "backlash")
    reads: Literal["x", "v"] = "v" if name in ("coulomb", "viscous") else "x"
    bf = p.get("F_c", 0.0)
    return Element(name=name, params=p, reads=reads, n_state=1 if memory else 0,
                   rate_independent=name != "viscous", breakaway_force=bf)


# ---------------------------------------------------------------------------------------------
# Numerical describing function
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DFResult:
    """Numerical describing function of one element at many (A, w) points.

    All arrays have the broadcast shape of the requested ``A`` and ``w``.
    """

    amplitude: NDArray[np.float64]
    """Input amplitude ``A`` (position [m] or velocity [m/s])."""
    omega: NDArray[np.float64]
    """Frequency [rad/s]."""
    input: str
    """``"position"`` or ``"velocity"``."""
    N: NDArray[np.complex128]
    """Describing function ``(b1 + j a1)/A``."""
    harmonics: NDArray[np.complex128]
    """``(..., len(HARMONICS))`` phasors ``b_n + j a_n`` of harmonics 1, 3, 5 (input phase)."""
    mean: NDArray[np.float64]
    """Mean output over the steady period (``a0/2``); 0 for an odd-symmetric loop."""
    periodic: NDArray[np.bool_]
    """The response repeated to ``periodic_rtol`` within ``max_periods``."""
    residual: NDArray[np.float64]
    """Last period-to-period output change at the panel boundaries, relative to max |y|."""
    periods: int
    """Periods stepped before the integrated one (largest over the frequency groups)."""
    error: NDArray[np.float64]
    """Quadrature error estimate of ``N`` (relative, conservative)."""
    steps: int
    """Work done: ``step`` calls of the stepping engine, plus stage (LuGre) or integrand (paper
    model) evaluations of the solved routes."""

    @property
    def harmonic_ratio(self) -> NDArray[np.float64]:
        """``|c_n|/|c_1|`` for n = 3, 5: the element's own harmonic content, ``(..., 2)``."""
        c1 = np.abs(self.harmonics[..., :1])
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.abs(self.harmonics[..., 1:]) / c1
        return np.where(c1 > 0, r, 0.0)


def numerical_df(
    model: Steppable,
    amplitude: ArrayLike,
    omega: ArrayLike = 1.0,
    *,
    input: Input = "position",
    rtol: float = 1e-9,
    panels: int = 16,
    nodes: int = 9,
    max_periods: int = 200,
    min_periods: int = 2,
    periodic_rtol: float | None = None,
    max_level: int = 52,
    max_rows: int = 4_000_000,
    method: str = "auto",
) -> DFResult:
    """Numerical describing function of any steppable element, vectorised over ``A`` and ``w``.

    Parameters
    ----------
    model
        Anything with ``initial_state(batch)`` and ``step(state, x, v, dt)`` (a FrictionModel or an
        :class:`Element`). Started from ``initial_state`` (the virgin state) at ``x = 0``.
    amplitude
        Input amplitude(s) ``A > 0`` (broadcast against ``omega``).
    omega
        Frequency/frequencies ``w > 0`` [rad/s]. One batched pass per distinct ``w``.
    input
        ``"position"`` (``x = A sin wt``) or ``"velocity"`` (``v = A sin wt``).
    rtol
        Target relative accuracy of ``N`` (quadrature); the periodicity test is separate.
    panels
        Initial panels per period (multiple of 4 so the reversals are panel edges).
    nodes
        Gauss-Lobatto nodes per panel (ends included).
    max_periods, min_periods
        Bounds on the periods stepped until the response repeats.
    periodic_rtol
        Period-to-period change (relative to max |y|) accepted as periodic; default
        ``rtol / 100`` (a residual r moves N by about r, so this keeps the drift well inside
        ``rtol`` without settling to 1e-10 when 1e-6 is asked).
    max_level
        Deepest bisection of a panel (2**-52 of a panel pins a jump to machine precision).
    max_rows
        Bound on the stacked (amplitude, panel) rows of one refinement level (memory bound).
    method
        ``"auto"``: LuGre's periodic orbit is solved as the fixed point of its affine half-period
        map, and the paper model's, where it saturates, by events and quadrature
        (:mod:`lc_monitor.describing.paper`); both use the half-wave symmetry, ``nodes``,
        ``max_periods``, ``min_periods`` do not apply to them and they count as 0 periods
        stepped. Every other model (and the paper model below saturation) is stepped.
        ``"step"``: every model is stepped period by period until it repeats (the general engine,
        a second method for both).

    Returns
    -------
    DFResult

    Raises
    ------
    ValueError
        On ``A <= 0``, ``w <= 0``, an unknown ``input`` or bad settings.

    Examples
    --------
    >>> r = numerical_df(make_element("relay"), [0.5, 2.0])
    >>> bool(np.allclose(r.N, 4 / (np.pi * np.array([0.5, 2.0])), rtol=1e-8))
    True
    """
    check_input(input)
    a = _amplitude(amplitude, "amplitude")
    w = _amplitude(omega, "omega")
    if panels < 4 or panels % 4:
        raise ValueError(f"panels must be a positive multiple of 4, got panels={panels}")
    if not 3 <= nodes <= 64:
        raise ValueError(f"nodes must be in [3, 64], got nodes={nodes}")
    if not (0.0 < rtol < 1.0):
        raise ValueError(f"rtol must be in (0, 1), got rtol={rtol}")
    if periodic_rtol is None:
        periodic_rtol = 1e-2 * rtol
    if not (0.0 < periodic_rtol < 1.0):
        raise ValueError(f"periodic_rtol must be in (0, 1), got periodic_rtol={periodic_rtol}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got method={method!r}")
    if not hasattr(model, "step") or not hasattr(model, "initial_state"):
        raise ValueError(f"model must have step() and initial_state(), got {type(model).__name__}")
    a, w = np.broadcast_arrays(a, w)
    shape = a.shape
    af, wf = a.ravel(), w.ravel()
    n = af.size
    N = np.empty(n, complex)
    H = np.empty((n, len(HARMONICS)), complex)
    mean = np.empty(n)
    periodic = np.empty(n, bool)
    residual = np.empty(n)
    error = np.empty(n)
    periods = 0
    steps = 0
    if _compiled_ok(model):
        out = _df_compiled(model, af, wf, input, rtol, panels, nodes, max_periods, min_periods,
                           periodic_rtol, min(max_level, 60), method)
        N[:], H[:], mean[:], periodic[:], residual[:], error[:] = out[:6]
        periods, steps = out[6], out[7]
    for wv in ([] if _compiled_ok(model) else np.unique(wf)):
        idx = np.nonzero(wf == wv)[0]
        out = _df_group(model, af[idx], float(wv), input, rtol, panels, nodes, max_periods,
                        min_periods, periodic_rtol, max_level, max_rows)
        N[idx], H[idx], mean[idx], periodic[idx], residual[idx], error[idx] = out[:6]
        periods = max(periods, out[6])
        steps += out[7]
    return DFResult(
        amplitude=a.copy(), omega=w.copy(), input=input, N=N.reshape(shape),
        harmonics=H.reshape((*shape, len(HARMONICS))), mean=mean.reshape(shape),
        periodic=periodic.reshape(shape), residual=residual.reshape(shape), periods=periods,
        error=error.reshape(shape), steps=steps,
    )


def _compiled_ok(model: Any) -> bool:
    kind = getattr(model, "kind", None)
    return (isinstance(kind, int) and kind >= 0 and getattr(model, "kernel_params", None)
            is not None and not isinstance(model, Element))


_GL_CACHE: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}


def _lobatto(k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Lobatto nodes and weights on [0, 1] (both ends included, degree 2k-3).

    The end nodes matter: a jump between a panel end and its first interior node is invisible to
    Gauss-Legendre on the panel and on its halves alike, so bisection would never see it.
    """
    if k not in _GL_CACHE:
        pk = np.polynomial.legendre.Legendre.basis(k - 1)
        inner = np.sort(pk.deriv().roots().real)
        x = np.concatenate([[-1.0], inner, [1.0]])
        w = 2.0 / (k * (k - 1) * pk(x) ** 2)
        _GL_CACHE[k] = (0.5 * (x + 1.0), 0.5 * w)
    return _GL_CACHE[k]


# ----------------------------------------------------------------- compiled engine (kernels)
# For FrictionModels (one numba scalar kernel per model kind) every row is integrated on its own,
# sequentially in time, with the adaptive bisection done in place: an interval is accepted when
# its Lobatto estimate agrees with that of its two halves, and the state then continues from the
# end of the *halves* path, so the start state of every interval comes from the accepted (fine)
# steps. That matters for models with internal dynamics (LuGre, GMS, the paper model's lag):
# their kernels are exact only for velocity held over a step, and a coarse settle pass would
# leave its discretisation error in the start states. Memory per row: three states.

_MODE_CODES = {"point": 0, "probe": 1, "mean": 2}


@njit(cache=True)
def _lag_delay(tau, dt):
    """Delay ``d`` such that a lag ``tau F' = g(t) - F`` stepped over ``dt`` with ``g`` held at
    ``g(t_end - d)`` (the kernel's exact exponential) is exact for ``g`` linear in time.

    ``d = tau (1 - (1 + r) e^-r) / (1 - e^-r)``, ``r = dt / tau``: ``dt/2`` for short steps,
    ``tau`` for long ones, smooth in between. (The kink of ``min(tau, dt/2)`` made a panel and
    its halves disagree wherever the node spacing crossed ``2 tau``, and the refinement went
    down to ``tau`` across the whole Stribeck region: 5x the steps.)
    """
    if tau <= 0.0 or dt <= 0.0:
        return 0.0
    r = dt / tau
    if r < 1e-4:
        return dt * (0.5 - r / 12.0)
    em = -math.expm1(-r)  # 1 - e^-r
    return tau * (em - r * (1.0 - em)) / em


SPLIT_R = 0.25  # steps longer than this many tau take two held velocities


@njit(cache=True)
def _lag_split(tau, dt):
    """Split a lag step ``dt`` into ``dt - b`` then ``b`` with held ``g(t_end - d1)``,
    ``g(t_end - d2)``, exact for ``g`` quadratic in time: returns ``(b, d1, d2)`` (``b = 0`` if
    no valid split).

    With ``r = dt/tau`` the step maps ``F0 -> e^-r F0 + ∫_0^dt e^(-u/tau) g(t_end - u) du/tau``.
    Holding ``g`` over the two parts gives weights ``W1 = e^(-b/tau) - e^-r`` and
    ``W2 = 1 - e^(-b/tau)``; ``d1, d2`` then match the measure's mean and variance (the
    two-point rule with given weights). For ``r -> inf`` with ``b = 1.92 tau`` this is the
    2-point Gauss-Laguerre rule (``d = (2 -+ sqrt 2) tau``). One held velocity reproduces only
    ``g - tau g'``: a ``tau² g''/2`` bias that no refinement sees on steps longer than ``tau``
    (~1e-6 of N for the paper's tau near the Stribeck rise before each reversal).
    """
    r = dt / tau
    b = min(0.5 * dt, 1.9189 * tau)
    em = -math.expm1(-r)  # 1 - e^-r = M0
    e = 1.0 - em
    mu = tau * (em - r * e) / em
    m2 = tau * tau * (2.0 * em - e * r * (r + 2.0)) / em
    var = m2 - mu * mu
    W2 = -math.expm1(-b / tau)
    p2 = W2 / em
    p1 = 1.0 - p2
    if not (var > 0.0 and p1 > 1e-12 and p2 > 1e-12):
        return 0.0, 0.0, 0.0
    sd = math.sqrt(var)
    d1 = mu + sd * math.sqrt(p2 / p1)
    d2 = mu - sd * math.sqrt(p1 / p2)
    if not (0.0 <= d2 <= d1 <= dt):
        return 0.0, 0.0, 0.0
    return b, d1, d2


@njit(cache=True)
def _nodes(kind, p, st, X, w, lag, mode, a, h, y_a, t, wt, out):
    # Step `st` through the Lobatto nodes of [a, a+h]; out = [J1r, J1i, J3r, J3i, J5r, J5i,
    # integral of y, y_end].
    k = t.shape[0]
    for q in range(8):
        out[q] = 0.0
    Y = 0.0
    y = y_a
    if mode != 2:
        harmonics(math.sin(a), math.cos(a), wt[0] * h * y_a, out)
        out[6] += wt[0] * h * y_a
    for i in range(1, k):
        psi = a + h * t[i]
        dpsi = h * (t[i] - t[i - 1])
        dt = dpsi / w
        sn = math.sin(psi)
        cs = math.cos(psi)
        x = X * sn
        v_end = X * w * cs
        if mode == 2:
            v = X * w * math.cos(psi - 0.5 * dpsi)
            ym = friction_step(kind, p, st, x, v, dt)
            Y += ym * dpsi
            val = Y
        else:
            b = 0.0
            d1 = 0.0
            d2 = 0.0
            if lag > 0.0 and dt > SPLIT_R * lag:
                b, d1, d2 = _lag_split(lag, dt)
            if b > 0.0:
                # two held velocities: exact for F_ss(t) quadratic (see _lag_split)
                friction_step(kind, p, st, X * math.sin(psi - b * w),
                              X * w * math.cos(psi - d1 * w), dt - b)
                v = X * w * math.cos(psi - d2 * w)
                y = friction_step(kind, p, st, x, v, b)
            elif kind == _GMS_KIND:
                # GMS integrates k v dt while sticking: the chord velocity dx/dt makes that k dx
                # exactly (the end value was first order: cost ~ 1/rtol)
                v = 2.0 * X * math.cos(psi - 0.5 * dpsi) * math.sin(0.5 * dpsi) / dt
                y = friction_step(kind, p, st, x, v, dt)
            else:
                dl = _lag_delay(lag, dt) * w
                v = v_end if dl == 0.0 else X * w * math.cos(psi - dl)
                y = friction_step(kind, p, st, x, v, dt)
            if mode == 1:
                vp = v_end
                if vp == 0.0:
                    vp = 1e-300 if v > 0.0 else (-1e-300 if v < 0.0 else 0.0)
                y = friction_step(kind, p, st, x, vp, 0.0)
            val = y
        harmonics(sn, cs, wt[i] * h * val, out)
        out[6] += wt[i] * h * val
    if mode == 2:
        # by parts: ∫ y e^{-jn psi} = Y(b) e^{-jn b} + jn ∫ Y e^{-jn psi}
        b = a + h
        for n in range(3):
            hn = 2 * n + 1
            re = out[2 * n]
            im = out[2 * n + 1]
            out[2 * n] = Y * math.cos(hn * b) - hn * im
            out[2 * n + 1] = -Y * math.sin(hn * b) + hn * re
        out[6] = Y
        out[7] = y_a
    else:
        out[7] = y

@njit(cache=True, parallel=True)
def _rows(kind, p, S, X, W, lag, mode, P, t, wt, rtol, periodic_rtol, max_periods,
          min_periods, max_level, extrapolate, richardson, J, mean, res, err, periods,
          steps):
    R = S.shape[0]
    ns = S.shape[1]
    h0 = 2.0 * math.pi / P
    k = t.shape[0]
    for r in prange(R):
        st_a = np.empty(max_level + 2)
        st_h = np.empty(max_level + 2)
        st_l = np.empty(max_level + 2, np.int64)
        st_k = np.empty(max_level + 2, np.int64)
        st_e = np.empty((max_level + 2, 8))
        ow = np.empty(8)
        oL = np.empty(8)
        oR = np.empty(8)
        yprev = np.empty(P)
        ycur = np.empty(P)
        cur = S[r].copy()
        s1 = np.empty(ns)
        s2 = np.empty(ns)
        hist0 = np.empty(ns)
        hist1 = np.empty(ns)
        s3 = np.empty(ns)
        oq = np.empty(8)
        ot = np.empty(8)
        r1 = np.empty(8)
        r2 = np.empty(8)
        n_hist = 0
        y_now = 0.0
        scale = 0.0
        res[r] = np.inf
        nsteps = 0
        for per in range(max_periods):
            if extrapolate and per >= 2:
                # Aitken's delta-squared on the period-start states of the refined periods: the
                # period map of a continuous-state model (LuGre's z, Dahl's F) is close to affine,
                # and slowly contracting at small amplitudes (0.3 per period), so this saves tens
                # of periods; the periodicity test below still decides.
                if n_hist >= 2:
                    for i in range(ns):
                        d1 = hist1[i] - hist0[i]
                        d2 = cur[i] - hist1[i]
                        if d1 != 0.0 and d2 != 0.0:
                            q = d2 / d1
                            if -0.95 < q < 0.95:
                                cur[i] += d2 * q / (1.0 - q)
                    n_hist = 0
                hist0[:] = hist1
                hist1[:] = cur
                n_hist += 1
            acc = np.zeros(8)
            e_sum = 0.0
            # period 0 only settles (no refinement); later ones use its |J1| as the scale
            tol = rtol * max(scale, 1e-300) / (16.0 * P)
            for j in range(P):
                st_a[0] = j * h0
                st_h[0] = h0
                st_l[0] = 0
                st_k[0] = 0
                top = 1
                while top > 0:
                    top -= 1
                    a = st_a[top]
                    h = st_h[top]
                    lev = st_l[top]
                    if per == 0:
                        # the settling period: one pass per panel, nothing to compare
                        _nodes(kind, p, cur, X[r], W[r], lag, mode, a, h, y_now, t, wt, ow)
                        nsteps += k - 1
                        for q in range(7):
                            acc[q] += ow[q]
                        y_now = ow[7]
                        continue
                    if richardson:
                        # three levels from the same start state; Richardson on the second-order
                        # kernel: R1 from (h, h/2), R2 from (h/2, h/4); |R2 - R1| bounds R1's error
                        s1[:] = cur
                        _nodes(kind, p, s1, X[r], W[r], lag, mode, a, h, y_now, t, wt, ow)
                        s2[:] = cur
                        _nodes(kind, p, s2, X[r], W[r], lag, mode, a, 0.5 * h, y_now, t, wt, oL)
                        _nodes(kind, p, s2, X[r], W[r], lag, mode, a + 0.5 * h, 0.5 * h, oL[7],
                               t, wt, oR)
                        s3[:] = cur
                        for q in range(8):
                            oq[q] = 0.0
                        yq = y_now
                        for m4 in range(4):
                            _nodes(kind, p, s3, X[r], W[r], lag, mode, a + 0.25 * m4 * h,
                                   0.25 * h, yq, t, wt, ot)
                            for q in range(7):
                                oq[q] += ot[q]
                            yq = ot[7]
                        nsteps += 7 * (k - 1)
                        for q in range(7):
                            hv = oL[q] + oR[q]
                            r1[q] = hv + (hv - ow[q]) / 3.0
                            r2[q] = oq[q] + (oq[q] - hv) / 3.0
                        dre = r2[0] - r1[0]
                        dim = r2[1] - r1[1]
                        d = math.sqrt(dre * dre + dim * dim)
                        if d <= tol or lev >= max_level:
                            for q in range(7):
                                acc[q] += r2[q]
                            e_sum += d
                            for i in range(ns):
                                cur[i] = s3[i] + (s3[i] - s2[i]) / 3.0
                            y_now = yq
                        else:
                            st_a[top] = a + 0.5 * h
                            st_h[top] = 0.5 * h
                            st_l[top] = lev + 1
                            st_k[top] = 0
                            st_a[top + 1] = a
                            st_h[top + 1] = 0.5 * h
                            st_l[top + 1] = lev + 1
                            st_k[top + 1] = 0
                            top += 2
                        continue
                    if st_k[top] == 1:
                        # the parent's half estimate serves as this interval's whole one
                        for q in range(8):
                            ow[q] = st_e[top, q]
                    else:
                        s1[:] = cur
                        _nodes(kind, p, s1, X[r], W[r], lag, mode, a, h, y_now, t, wt, ow)
                        nsteps += k - 1
                    s2[:] = cur
                    _nodes(kind, p, s2, X[r], W[r], lag, mode, a, 0.5 * h, y_now, t, wt,
                           oL)
                    _nodes(kind, p, s2, X[r], W[r], lag, mode, a + 0.5 * h, 0.5 * h,
                           oL[7], t, wt, oR)
                    nsteps += 2 * (k - 1)
                    dre = oL[0] + oR[0] - ow[0]
                    dim = oL[1] + oR[1] - ow[1]
                    d = math.sqrt(dre * dre + dim * dim)
                    if d <= tol or lev >= max_level:
                        for q in range(7):
                            acc[q] += oL[q] + oR[q]
                        e_sum += d
                        cur[:] = s2
                        y_now = oR[7]
                    else:
                        st_a[top] = a + 0.5 * h
                        st_h[top] = 0.5 * h
                        st_l[top] = lev + 1
                        st_k[top] = 1
                        for q in range(8):
                            st_e[top, q] = oR[q]
                        st_a[top + 1] = a
                        st_h[top + 1] = 0.5 * h
                        st_l[top + 1] = lev + 1
                        st_k[top + 1] = 1
                        for q in range(8):
                            st_e[top + 1, q] = oL[q]
                        top += 2
                ycur[j] = y_now if mode != 2 else acc[6]
            scale = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1])
            if per > 0:
                ymax = 0.0
                dmax = 0.0
                for j in range(P):
                    ymax = max(ymax, abs(ycur[j]))
                    dmax = max(dmax, abs(ycur[j] - yprev[j]))
                res[r] = dmax / ymax if ymax > 0 else dmax
            for j in range(P):
                yprev[j] = ycur[j]
            periods[r] = per + 1
            for q in range(6):
                J[r, q] = acc[q]
            mean[r] = acc[6]
            err[r] = e_sum / max(scale, 1e-300)
            if per + 1 >= min_periods and res[r] <= periodic_rtol:
                break
        steps[r] = nsteps



# ------------------------------------------------- LuGre: the periodic orbit as a fixed point
# LuGre's z obeys dz/dpsi = X cos(psi) - beta(psi) z, beta = sigma0 X |cos psi| / g(v): linear in
# z for a given input. So the half-period map z(0) -> z(pi) is affine, z(pi) = p + q z(0) with
# q = exp(-∫beta) in (0, 1], and by the odd symmetry (z, v) -> (-z, -v) the periodic orbit has
# z(pi) = -z(0): z(0) = -p/(1 + q), solved, not settled to (small amplitudes contract by only
# ~0.3 per period). Each step is one Radau IIA collocation step (3 stages, order 5, L-stable:
# beta h reaches 1e3 in gross sliding) written as an affine map of its start z, so a step is
# reusable from any start and the unknown z(0) is carried symbolically (z = p + q z(0)). The
# force's fundamental needs only ∫z e^{-jn psi}: by parts, sigma1 z' contributes jn sigma1 w ∫z
# e^{-jn psi} (the boundary term vanishes over a period), so the stiff z' = X cos - beta z, whose
# stage error beta amplifies, is never evaluated.

_S6 = math.sqrt(6.0)
_RC = np.array([(4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0])
_RA = np.array([[(88.0 - 7.0 * _S6) / 360.0, (296.0 - 169.0 * _S6) / 1800.0,
                 (-2.0 + 3.0 * _S6) / 225.0],
                [(296.0 + 169.0 * _S6) / 1800.0, (88.0 + 7.0 * _S6) / 360.0,
                 (-2.0 - 3.0 * _S6) / 225.0],
                [(16.0 - _S6) / 36.0, (16.0 + _S6) / 36.0, 1.0 / 9.0]])
_RB = _RA[2].copy()  # stiffly accurate: the weights are the last row
_MAP = 15  # [e, f, G (6), H (6), beta_end]


@njit(cache=True)
def _lugre_map(p, X, w, a, h, out):
    """One Radau IIA step of LuGre's z over ``psi`` in ``[a, a+h]`` as an affine map of the start
    ``z``: ``z_end = out[0] z + out[1]``, ``∫ z e^{-jn psi} dpsi = out[2:8] z + out[8:14]``
    (n = 1, 3, 5 in the :func:`~lc_monitor.describing.fourier.harmonics` layout), ``out[14]`` =
    beta at the end."""
    s0 = p[0]
    al = np.empty(3)
    be = np.empty(3)
    sn = np.empty(3)
    cs = np.empty(3)
    for i in range(3):
        psi = a + _RC[i] * h
        sn[i] = math.sin(psi)
        cs[i] = math.cos(psi)
        al[i] = X * cs[i]
        g = stribeck_curve(X * w * cs[i], p[3], p[4], p[5], p[6])
        be[i] = s0 * abs(al[i]) / g
    # stages Z solve (I + h A diag(beta)) Z = z 1 + h A alpha, by the adjugate (3 x 3)
    m00 = 1.0 + h * _RA[0, 0] * be[0]
    m01 = h * _RA[0, 1] * be[1]
    m02 = h * _RA[0, 2] * be[2]
    m10 = h * _RA[1, 0] * be[0]
    m11 = 1.0 + h * _RA[1, 1] * be[1]
    m12 = h * _RA[1, 2] * be[2]
    m20 = h * _RA[2, 0] * be[0]
    m21 = h * _RA[2, 1] * be[1]
    m22 = 1.0 + h * _RA[2, 2] * be[2]
    c00 = m11 * m22 - m12 * m21
    c01 = m12 * m20 - m10 * m22
    c02 = m10 * m21 - m11 * m20
    c10 = m02 * m21 - m01 * m22
    c11 = m00 * m22 - m02 * m20
    c12 = m01 * m20 - m00 * m21
    c20 = m01 * m12 - m02 * m11
    c21 = m02 * m10 - m00 * m12
    c22 = m00 * m11 - m01 * m10
    inv = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02)
    r0 = h * (_RA[0, 0] * al[0] + _RA[0, 1] * al[1] + _RA[0, 2] * al[2])
    r1 = h * (_RA[1, 0] * al[0] + _RA[1, 1] * al[1] + _RA[1, 2] * al[2])
    r2 = h * (_RA[2, 0] * al[0] + _RA[2, 1] * al[1] + _RA[2, 2] * al[2])
    u = ((c00 + c10 + c20) * inv, (c01 + c11 + c21) * inv, (c02 + c12 + c22) * inv)
    y = ((c00 * r0 + c10 * r1 + c20 * r2) * inv, (c01 * r0 + c11 * r1 + c21 * r2) * inv,
         (c02 * r0 + c12 * r1 + c22 * r2) * inv)
    for q in range(2, 14):
        out[q] = 0.0
    out[0] = u[2]
    out[1] = y[2]
    G = out[2:8]
    H = out[8:14]
    for i in range(3):
        harmonics(sn[i], cs[i], _RB[i] * h * u[i], G)
        harmonics(sn[i], cs[i], _RB[i] * h * y[i], H)
    out[14] = be[2]


@njit(cache=True, inline="always")
def _lugre_apply(m, pz, qz, Zp, Zq):
    # advance z = pz + qz z(0) and the integrals Zp + Zq z(0) through one step map
    for q in range(6):
        Zp[q] += m[2 + q] * pz + m[8 + q]
        Zq[q] += m[2 + q] * qz
    return m[0] * pz + m[1], m[0] * qz


@njit(cache=True)
def _lugre_edges(h0, half, us):
    # uniform edges plus a ratio-4 grading from the Stribeck scale u_s = v_s/(X w) (in psi)
    # towards the reversal at pi/2: g(v) changes within u_s of it, and a feature narrower than
    # a panel's first stage node is invisible to step doubling (1e-4 of N at X w = 2.5 m/s)
    K = 0
    while K < 60 and us * 4.0**K < h0:
        K += 1
    ed = np.empty(half + 1 + 2 * K)
    for j in range(half + 1):
        ed[j] = j * h0
    for k in range(K):
        ed[half + 1 + 2 * k] = 0.5 * math.pi - us * 4.0**k
        ed[half + 2 + 2 * k] = 0.5 * math.pi + us * 4.0**k
    ed.sort()
    return ed


@njit(cache=True, parallel=True)
def _lugre_rows(p, X, W, P, rtol, max_level, J, res, err, steps):
    R = X.shape[0]
    half = P // 2
    h0 = math.pi / half
    s0 = p[0]
    s1 = p[1]
    s2 = p[2]
    for r in prange(R):
        Xr = X[r]
        w = W[r]
        mw = np.empty(_MAP)
        mL = np.empty(_MAP)
        mR = np.empty(_MAP)
        st_a = np.empty(max_level + 2)
        st_h = np.empty(max_level + 2)
        st_l = np.empty(max_level + 2, np.int64)
        st_m = np.empty((max_level + 2, _MAP))
        Zp = np.zeros(6)
        Zq = np.zeros(6)
        ed = _lugre_edges(h0, half, p[5] / (Xr * w))
        ne = ed.shape[0] - 1
        nmap = 0
        # coarse pass (one step per panel): an estimate of z(0) for the error test, and the
        # scale |J1| the tolerance is relative to; its maps are the refinement's first level
        coarse = np.empty((ne, _MAP))
        pz = 0.0
        qz = 1.0
        for j in range(ne):
            _lugre_map(p, Xr, w, ed[j], ed[j + 1] - ed[j], coarse[j])
            pz, qz = _lugre_apply(coarse[j], pz, qz, Zp, Zq)
        nmap += ne
        z0c = -pz / (1.0 + qz)
        zr = Zp[0] + z0c * Zq[0]
        zi = Zp[1] + z0c * Zq[1]
        j1r = 2.0 * (s0 * zr - s1 * w * zi) + s2 * Xr * w * math.pi
        j1i = 2.0 * (s0 * zi + s1 * w * zr)
        scale = max(math.sqrt(j1r * j1r + j1i * j1i), 1e-300)
        kf = 2.0 * math.sqrt(s0 * s0 + (s1 * w) ** 2)  # |dJ1/dZ1| over the full period
        Zp[:] = 0.0
        Zq[:] = 0.0
        pz = 0.0
        qz = 1.0
        e_sum = 0.0
        for j in range(ne):
            st_a[0] = ed[j]
            st_h[0] = ed[j + 1] - ed[j]
            st_l[0] = 0
            st_m[0, :] = coarse[j]
            top = 1
            while top > 0:
                top -= 1
                a = st_a[top]
                h = st_h[top]
                lev = st_l[top]
                mw[:] = st_m[top]
                _lugre_map(p, Xr, w, a, 0.5 * h, mL)
                _lugre_map(p, Xr, w, a + 0.5 * h, 0.5 * h, mR)
                nmap += 2
                # step doubling at the estimated z: the fundamental's change plus the end
                # state's, which acts on the rest of the period over ~1/beta (it decays as
                # exp(-∫beta))
                ze = pz + qz * z0c
                zm = mL[0] * ze + mL[1]
                dz = mR[0] * zm + mR[1] - (mw[0] * ze + mw[1])
                dre = mL[2] * ze + mL[8] + mR[2] * zm + mR[8] - (mw[2] * ze + mw[8])
                dim = mL[3] * ze + mL[9] + mR[3] * zm + mR[9] - (mw[3] * ze + mw[9])
                d = kf * (math.sqrt(dre * dre + dim * dim)
                          + abs(dz) / (mR[14] + 1.0 / math.pi))
                if d <= 0.5 * rtol * scale * h / math.pi or lev >= max_level:
                    pz, qz = _lugre_apply(mL, pz, qz, Zp, Zq)
                    pz, qz = _lugre_apply(mR, pz, qz, Zp, Zq)
                    e_sum += d
                else:
                    st_a[top] = a + 0.5 * h
                    st_h[top] = 0.5 * h
                    st_l[top] = lev + 1
                    st_m[top, :] = mR
                    st_a[top + 1] = a
                    st_h[top + 1] = 0.5 * h
                    st_l[top + 1] = lev + 1
                    st_m[top + 1, :] = mL
                    top += 2
        z0 = -pz / (1.0 + qz)
        for n in range(3):
            hn = 2 * n + 1
            zr = 2.0 * (Zp[2 * n] + z0 * Zq[2 * n])  # the half-wave symmetry: twice [0, pi]
            zi = 2.0 * (Zp[2 * n + 1] + z0 * Zq[2 * n + 1])
            J[r, 2 * n] = s0 * zr - hn * s1 * w * zi
            J[r, 2 * n + 1] = s0 * zi + hn * s1 * w * zr
        J[r, 0] += s2 * Xr * w * math.pi
        res[r] = abs(pz + qz * z0 + z0) / max(abs(z0), 1e-300)
        err[r] = e_sum / scale
        steps[r] = 3 * nmap


def _compiled_engine():
    return _rows




def _df_compiled(model, A, W, input, rtol, P, k, max_periods, min_periods, periodic_rtol,
                 max_level, method="auto"):
    """All (A, w) rows in one compiled call (per-row frequency)."""
    from friction_plant import kernels

    eng = _compiled_engine()
    n = A.size
    X = np.ascontiguousarray(A if input == "position" else A / W, dtype=float)
    W = np.ascontiguousarray(W, dtype=float)
    t, wt = _lobatto(k)
    mode = _MODE_CODES[_value_mode(model)]
    lag = float(dict(model.params).get("tau", 0.0)) if model.name == "paper" else 0.0
    S = np.ascontiguousarray(model.initial_state(n), dtype=float).reshape(n, -1)
    # Only models whose whole state is continuous may be extrapolated (no flags, no stacks).
    extrapolate = int(model.kind) in (kernels.LUGRE, kernels.DAHL)
    # Richardson needs a second-order kernel error: LuGre's held-velocity z-step.
    richardson = int(model.kind) == kernels.LUGRE
    # Rows cost very different amounts (small LuGre amplitudes settle over many periods) and
    # usually come sorted, while prange hands each thread one contiguous chunk: deal the rows
    # out round-robin (30 % faster for LuGre over 200 sorted amplitudes on 2 threads).
    nt = max(1, int(numba.get_num_threads()))
    order = np.concatenate([np.arange(i, n, nt) for i in range(nt)])
    J, mean, res, err = np.zeros((n, 6)), np.zeros(n), np.zeros(n), np.zeros(n)
    periods, steps = np.zeros(n, np.int64), np.zeros(n, np.int64)
    kp = np.asarray(model.kernel_params, dtype=float)
    Xo, Wo, So = (np.ascontiguousarray(v[order]) for v in (X, W, S))
    step_rows = np.arange(n)
    if method == "auto" and int(model.kind) == kernels.LUGRE:
        # the fixed point of the affine half-period map: nothing stepped before it (periods 0),
        # the mean is 0 by symmetry, the residual is that of the solved fixed point
        _lugre_rows(kp, Xo, Wo, P, rtol, max_level, J, res, err, steps)
        periodic_rtol = max(periodic_rtol, 1e-12)
        step_rows = step_rows[:0]
    elif method == "auto" and int(model.kind) == kernels.PAPER:
        # saturating amplitudes by events and quadrature (lc_monitor.describing.paper); the others,
        # whose steady loop depends on the start, are stepped from the virgin state
        from lc_monitor.describing.paper import paper_rows

        ok = np.zeros(n, np.int64)
        paper_rows(kp, Xo, Wo, P, rtol, J, res, err, ok, steps)
        step_rows = np.nonzero(ok == 0)[0]
    if step_rows.size:
        Js, ms, rs, es = (np.zeros((step_rows.size, 6)), np.zeros(step_rows.size),
                          np.zeros(step_rows.size), np.zeros(step_rows.size))
        ps, ss = np.zeros(step_rows.size, np.int64), np.zeros(step_rows.size, np.int64)
        eng(int(model.kind), kp, np.ascontiguousarray(So[step_rows]),
            np.ascontiguousarray(Xo[step_rows]), np.ascontiguousarray(Wo[step_rows]), lag,
            mode, P, t, wt, rtol, periodic_rtol, max_periods, min_periods, max_level,
            extrapolate, richardson, Js, ms, rs, es, ps, ss)
        J[step_rows], mean[step_rows], res[step_rows], err[step_rows] = Js, ms, rs, es
        periods[step_rows], steps[step_rows] = ps, ss
    back = np.argsort(order)  # output row i belongs to input row order[i]
    J, mean, res, err = J[back], mean[back], res[back], err[back]  # (periods, steps: max, sum)
    total = J[:, 0::2] + 1j * J[:, 1::2]
    if int(model.kind) == kernels.GMS:
        # GMS's damping sum_i sigma1_i z_i' = damp sum_i F_i' does not act back on the element
        # forces, so over a period it adds exactly jn w damp times the harmonics of sum_i F_i
        # (by parts); the probe read sum_i F_i + sigma2 v
        visc = np.zeros_like(total)
        visc[:, 0] = kp[5] * X * W * np.pi
        hn = np.asarray(HARMONICS, float)[None, :]
        total = (total - visc) * (1.0 + 1j * hn * W[:, None] * kp[7]) + visc
    if input == "velocity":
        total = total * np.exp(-1j * np.asarray(HARMONICS, float)[None, :] * np.pi / 2)
    Hn = total * (1j / np.pi)
    return (Hn[:, 0] / A, Hn, mean / (2 * np.pi), res <= periodic_rtol, res, err,
            int(periods.max(initial=0)), int(steps.sum()))


def _value_mode(model: Any) -> str:
    """How to read the element's output at a node: ``point`` (``step`` returns the value at the
    end of the step: our :class:`Element`), ``probe`` (``step`` returns the mean over the step, and
    a zero-length step returns the force held in the state: Coulomb/Stribeck/Karnopp, Dahl, GMS
    (without its damping, added exactly afterwards, see :func:`_df_compiled`), paper) or ``mean``
    (only the step mean is exact: LuGre, whose zero-length step omits ``sigma1 z'``; the
    primitive of the force is integrated instead, see :func:`_df_group`)."""
    mode = getattr(model, "df_value_mode", None)
    if mode is not None:
        return str(mode)
    if isinstance(model, Element):
        return "point"
    return "mean" if getattr(model, "name", "") == "lugre" else "probe"


class _Driver:
    """Steps a stacked batch of rows along ``x = X sin(psi)`` with a common ``dt`` per step.

    The held velocity of a step ending at ``t`` is ``v(t - delay)``: ``delay = 0`` gives the exact
    end value a static map or the paper model's tau = 0 sliding curve needs; for a first-order lag
    ``tau F' = F_ss(v) - F`` (paper model, tau > 0), :func:`_lag_delay` makes the kernel's
    exact-for-held-v exponential exact for a linearly varying ``F_ss(t)`` at every step length;
    ``mean`` mode holds the mid-step velocity.
    """

    def __init__(self, model: Any, X: NDArray[np.float64], omega: float, mode: str,
                 lag: float) -> None:
        self.model, self.X, self.omega, self.mode, self.lag = model, X, omega, mode, lag
        self.steps = 0
        kind = getattr(model, "kind", None)
        kp = getattr(model, "kernel_params", None)
        self._fast = None
        if isinstance(kind, int) and kind >= 0 and kp is not None:
            try:
                from friction_plant import kernels

                self._fast = (kernels.batch_step, kind, np.asarray(kp, dtype=np.float64))
            except ImportError:  # pragma: no cover - friction_plant is a dependency
                self._fast = None

    def _step(self, state, x, v, dt):
        self.steps += 1
        if self._fast is not None:
            fn, kind, kp = self._fast
            out = np.empty(x.shape[0])
            fn(kind, kp, state, np.ascontiguousarray(x), np.ascontiguousarray(v),
               np.full(x.shape[0], dt), out)
            return out
        return np.asarray(self.model.step(state, x, v, dt), dtype=float)

    def advance(self, state, psi, dpsi):
        """Step to phase ``psi`` (a step of ``dpsi``); return the point value (point/probe) or
        the step mean (mean mode)."""
        dt = dpsi / self.omega
        x = self.X * np.sin(psi)
        if self.mode == "mean":
            v = self.X * self.omega * np.cos(psi - 0.5 * dpsi)
            return self._step(state, x, v, dt)
        delay = _lag_delay(self.lag, dt) * self.omega
        v_end = self.X * self.omega * np.cos(psi)
        v = v_end if delay == 0.0 else self.X * self.omega * np.cos(psi - delay)
        y = self._step(state, x, v, dt)
        if self.mode == "point":
            return y
        # A zero-length step returns the state's force; at v = 0 use the side we came from.
        vp = np.where(v_end == 0.0, 1e-300 * np.sign(v), v_end)
        return self._step(state, x, vp, 0.0)


def _df_group(model, A, omega, input, rtol, P, k, max_periods, min_periods, periodic_rtol,
              max_level, max_rows):
    n = A.size
    X = A if input == "position" else A / omega
    t, wt = _lobatto(k)
    harm = np.asarray(HARMONICS, float)
    h0 = 2.0 * np.pi / P
    mode = _value_mode(model)
    lag = 0.0
    if getattr(model, "name", "") == "paper":
        lag = float(dict(getattr(model, "params", {})).get("tau", 0.0))
    drv = _Driver(model, X, omega, mode, lag)
    state = np.array(model.initial_state(n), dtype=float, copy=True)
    if state.ndim == 1:
        state = state.reshape(n, -1)

    def panel_pass(st, psi_a, h, y_a, drv_):
        """Step through one panel's Lobatto nodes (start value ``y_a`` given); return the panel's
        harmonic integrals (R, H), its integral of y (R,) and the output at its end.

        Mean mode integrates the primitive ``Y(psi) = ∫_a^psi y``, known exactly at the nodes
        from the step means, by parts (``∫ y e^{-jn psi} = [Y e^{-jn psi}] + jn ∫ Y e^{-jn psi}``);
        ``Y`` is one degree smoother than ``y`` (a jump of y is a kink of Y)."""
        if mode == "mean":
            Y = np.zeros(psi_a.size)
            J = np.zeros((psi_a.size, harm.size), complex)
            for ti, wi, tp in zip(t[1:], wt[1:], t[:-1], strict=True):
                psi = psi_a + h * ti
                Y = Y + drv_.advance(st, psi, h * (ti - tp)) * (h * (ti - tp))
                J = J + (wi * h) * Y[:, None] * np.exp(-1j * harm[None, :] * psi[:, None])
            e_b = np.exp(-1j * harm[None, :] * (psi_a + h)[:, None])
            return Y[:, None] * e_b + 1j * harm[None, :] * J, Y, y_a
        J = (wt[0] * h) * y_a[:, None] * np.exp(-1j * harm[None, :] * psi_a[:, None])
        m = (wt[0] * h) * y_a
        y = y_a
        for ti, wi, tp in zip(t[1:], wt[1:], t[:-1], strict=True):
            psi = psi_a + h * ti
            y = drv_.advance(st, psi, h * (ti - tp))
            J = J + (wi * h) * y[:, None] * np.exp(-1j * harm[None, :] * psi[:, None])
            m = m + (wi * h) * y
        return J, m, y

    # Settle: whole periods until the panel-end outputs repeat. The first period's start output
    # is unknown (virgin state, no step taken yet); that period is never the integrated one.
    y_prev = None
    n_periods = 0
    res = np.full(n, np.inf)
    starts = np.empty((P, *state.shape))
    y_starts = np.empty((P, n))
    Jp = np.zeros((P, n, harm.size), complex)
    mp = np.zeros((P, n))
    y_a = np.zeros(n)
    while True:
        y_ends = np.empty((P, n))
        for j in range(P):
            psi_a = np.full(n, j * h0)
            starts[j] = state
            y_starts[j] = y_a
            Jp[j], mp[j], y_a = panel_pass(state, psi_a, h0, y_a, drv)
            y_ends[j] = y_a if mode != "mean" else mp[j] / h0
        n_periods += 1
        if y_prev is not None:
            ymax = np.max(np.abs(y_ends), axis=0)
            res = np.max(np.abs(y_ends - y_prev), axis=0) / np.where(ymax > 0, ymax, 1.0)
        y_prev = y_ends
        if n_periods >= max_periods or (n_periods >= min_periods and np.all(res <= periodic_rtol)):
            break
    # Adaptive bisection of every (row, panel) pair, all stacked along the batch axis.
    J1 = Jp[:, :, 0].sum(axis=0)
    scale = np.maximum(np.abs(J1), 1e-300)
    # Per-panel budget; the 1/16 covers |true error| > |whole - halves| next to a jump.
    tol_row = rtol * scale / (16.0 * P)
    total = np.zeros((n, harm.size), complex)
    total_m = np.zeros(n)
    err = np.zeros(n)
    rows = np.tile(np.arange(n), P)
    psi_a = np.repeat(np.arange(P) * h0, n)
    st = starts.reshape(P * n, -1)
    ya = y_starts.reshape(P * n)
    Jw = Jp.reshape(P * n, harm.size)
    h = h0
    for level in range(max_level + 1):
        if rows.size == 0:
            break
        hh = 0.5 * h
        s_run = st.copy()
        drv_r = _Driver(model, X[rows], omega, mode, lag)
        JL, mL, y_mid = panel_pass(s_run, psi_a, hh, ya, drv_r)
        s_mid = s_run.copy()
        JR, mR, _ = panel_pass(s_run, psi_a + hh, hh, y_mid, drv_r)
        drv.steps += drv_r.steps
        Jnew = JL + JR
        d = np.abs(Jnew[:, 0] - Jw[:, 0])
        ok = d <= tol_row[rows]
        if level == max_level or 2 * rows.size > max_rows:
            ok[:] = True
        np.add.at(total, rows[ok], Jnew[ok])
        np.add.at(total_m, rows[ok], (mL + mR)[ok])
        np.add.at(err, rows[ok], d[ok])
        bad = ~ok
        rows = np.concatenate([rows[bad], rows[bad]])
        psi_a = np.concatenate([psi_a[bad], psi_a[bad] + hh])
        st = np.concatenate([st[bad], s_mid[bad]])
        ya = np.concatenate([ya[bad], y_mid[bad]])
        Jw = np.concatenate([JL[bad], JR[bad]])
        h = hh
    # Phasors relative to the input phase: velocity input leads the position by pi/2.
    if input == "velocity":
        total = total * np.exp(-1j * harm[None, :] * np.pi / 2)
    Hn = total * (1j / np.pi)
    Nn = Hn[:, 0] / A
    rel_err = err / scale
    return (Nn, Hn, total_m / (2 * np.pi), res <= periodic_rtol, res, rel_err, n_periods,
            drv.steps)
