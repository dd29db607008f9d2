"""The numerical describing function: one entry point, :func:`numerical_df`, and its routes.

Any steppable element (a :class:`friction_plant.models.FrictionModel` or an
:class:`~lc_monitor.describing.Element`) is driven with ``x = X sin(psi)``, ``v = X w cos(psi)``
(``X = A`` for position input, ``X = A/w`` for velocity input, so the motion always starts at rest
position 0 moving up) and its steady periodic output is reduced to the harmonics 1, 3, 5 in the
sign convention of :mod:`lc_monitor.describing`. How the steady period is found and integrated
depends on the route, in the manner of scipy's ``solve_ivp`` ``METHODS``: :data:`ROUTES` maps each
route name to the function that runs it, :func:`choose_route` is the rule picking one per point,
and :attr:`DFResult.route` records which route produced each number.

Routes (the keys of :data:`ROUTES`, in the order they run)
-----------------------------------------------------------
``"lugre"`` (:mod:`~lc_monitor.describing.lugre`)
    LuGre with ``method="auto"``: the fixed point of the affine half-period map, Radau IIA steps.
``"paper"`` (:mod:`~lc_monitor.describing.paper`)
    The paper model with ``method="auto"``: events and adaptive Gauss-Kronrod quadrature, for the
    amplitudes that saturate; it declines the others, which go to :data:`DECLINED_TO` (``step``).
``"step"`` (:func:`~lc_monitor.describing.stepping.step_compiled`)
    Every other FrictionModel, and every model with ``method="step"``: compiled stepping until
    periodic, then adaptive Gauss-Lobatto over one steady period.
``"python"`` (:func:`~lc_monitor.describing.stepping.step_python`)
    Steppables without a compiled kernel (the textbook elements): the same stepping in numpy,
    batched over (amplitude, panel) pairs.

``method="step"`` is the second method for the two solved routes: they agree to the tolerance
(tested), and the paper route agrees with :func:`lc_monitor.paper_audit.event_driven` to 1e-12,
where the stepping engine drifts to 1e-4 at ``w tau = 0.4`` (see
:mod:`~lc_monitor.describing.stepping`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from friction_plant import kernels
from lc_monitor.describing.checks import Input, check_amplitude, check_input
from lc_monitor.describing.elements import Steppable
from lc_monitor.describing.fourier import HARMONICS
from lc_monitor.describing.lugre import lugre_half_period
from lc_monitor.describing.paper import paper_rows
from lc_monitor.describing.stepping import has_kernel, step_compiled, step_python

__all__ = ["DECLINED_TO", "METHODS", "ROUTES", "DFResult", "choose_route", "numerical_df"]

METHODS: tuple[str, ...] = ("auto", "step")


class _Settings(NamedTuple):
    rtol: float
    panels: int
    nodes: int
    max_periods: int
    min_periods: int
    periodic_rtol: float
    max_level: int
    max_rows: int


class _RouteOut(NamedTuple):
    total: NDArray[np.complex128]  # (n, 3) ∫_0^{2pi} y e^{-jn psi} dpsi, drive phase
    mean: NDArray[np.float64]  # ∫_0^{2pi} y dpsi
    residual: NDArray[np.float64]
    periodic: NDArray[np.bool_]
    error: NDArray[np.float64]
    periods: int
    steps: int
    done: NDArray[np.bool_]  # rows the route solved; the others go to DECLINED_TO


def _dealt(n: int) -> NDArray[np.int64]:
    # Rows cost very different amounts (small LuGre amplitudes settle over many periods) and
    # usually come sorted, while prange hands each thread one contiguous chunk: deal the rows
    # out round-robin (30 % faster for LuGre over 200 sorted amplitudes on 2 threads).
    nt = max(1, int(numba.get_num_threads()))
    return np.concatenate([np.arange(i, n, nt) for i in range(nt)])


def _route_lugre(model: Any, X: NDArray[np.float64], W: NDArray[np.float64],
                 s: _Settings) -> _RouteOut:
    n = X.size
    order = _dealt(n)
    total, res, err, steps = lugre_half_period(model.kernel_params, X[order], W[order], s.panels,
                                               s.rtol, min(s.max_level, 60))
    back = np.argsort(order)
    res = res[back]
    # nothing stepped (periods 0), the mean is 0 by symmetry, the periodicity residual is that
    # of the solved fixed point
    return _RouteOut(total[back], np.zeros(n), res, res <= max(s.periodic_rtol, 1e-12),
                     err[back], 0, steps, np.ones(n, bool))


def _route_paper(model: Any, X: NDArray[np.float64], W: NDArray[np.float64],
                 s: _Settings) -> _RouteOut:
    n = X.size
    order = _dealt(n)
    J, res, err = np.zeros((n, 6)), np.zeros(n), np.zeros(n)
    ok, evals = np.zeros(n, np.int64), np.zeros(n, np.int64)
    paper_rows(np.asarray(model.kernel_params, dtype=float), np.ascontiguousarray(X[order]),
               np.ascontiguousarray(W[order]), s.panels, s.rtol, J, res, err, ok, evals)
    back = np.argsort(order)
    J, res, err, ok = J[back], res[back], err[back], ok[back]
    return _RouteOut(J[:, 0::2] + 1j * J[:, 1::2], np.zeros(n), res, res <= s.periodic_rtol,
                     err, 0, int(evals.sum()), ok == 1)


def _route_step(model: Any, X: NDArray[np.float64], W: NDArray[np.float64],
                s: _Settings) -> _RouteOut:
    order = _dealt(X.size)
    total, mean, res, err, periods, steps = step_compiled(
        model, X[order], W[order], s.rtol, s.panels, s.nodes, s.max_periods, s.min_periods,
        s.periodic_rtol, min(s.max_level, 60))
    back = np.argsort(order)
    res = res[back]
    return _RouteOut(total[back], mean[back], res, res <= s.periodic_rtol, err[back], periods,
                     steps, np.ones(X.size, bool))


def _route_python(model: Any, X: NDArray[np.float64], W: NDArray[np.float64],
                  s: _Settings) -> _RouteOut:
    n = X.size
    total, mean, res, err = (np.empty((n, len(HARMONICS)), complex), np.empty(n), np.empty(n),
                             np.empty(n))
    periods = steps = 0
    for wv in np.unique(W):  # one stacked batch per frequency
        idx = np.nonzero(W == wv)[0]
        out = step_python(model, X[idx], float(wv), s.rtol, s.panels, s.nodes, s.max_periods,
                          s.min_periods, s.periodic_rtol, s.max_level, s.max_rows)
        total[idx], mean[idx], res[idx], err[idx] = out[:4]
        periods = max(periods, out[4])
        steps += out[5]
    return _RouteOut(total, mean, res, res <= s.periodic_rtol, err, periods, steps,
                     np.ones(n, bool))


ROUTES: dict[str, Callable[[Any, NDArray[np.float64], NDArray[np.float64], _Settings],
                           _RouteOut]] = {
    "lugre": _route_lugre,
    "paper": _route_paper,
    "step": _route_step,
    "python": _route_python,
}
"""Route name -> the function running it on rows ``(model, X, W, settings)``, in the order
:func:`numerical_df` runs them (a route may decline rows to :data:`DECLINED_TO`, later in it)."""

DECLINED_TO = "step"
"""Where the rows a solved route declines go (the paper model below saturation)."""


def choose_route(model: Any, method: str = "auto") -> str:
    """The route :func:`numerical_df` starts every point of ``model`` on.

    Steppables without a compiled kernel take ``"python"``; with ``method="step"`` every other
    model takes ``"step"``; with ``"auto"`` LuGre takes ``"lugre"``, the paper model ``"paper"``
    (which declines the amplitudes that do not saturate to :data:`DECLINED_TO`), every other
    model ``"step"``.

    Examples
    --------
    >>> from friction_plant.models import make_model
    >>> choose_route(make_model("lugre")), choose_route(make_model("lugre"), "step")
    ('lugre', 'step')
    >>> from lc_monitor.describing import make_element
    >>> choose_route(make_element("relay"))
    'python'
    """
    if not has_kernel(model):
        return "python"
    if method == "step":
        return "step"
    kind = int(model.kind)
    if kind == kernels.LUGRE:
        return "lugre"
    if kind == kernels.PAPER:
        return "paper"
    return "step"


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
    route: NDArray[np.str_]
    """The entry of :data:`ROUTES` that produced each point."""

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
        ``"auto"``: the route per point is chosen by :func:`choose_route` (LuGre's periodic orbit
        solved as the fixed point of its affine half-period map, the paper model's, where it
        saturates, by events and quadrature; both use the half-wave symmetry, ``nodes``,
        ``max_periods``, ``min_periods`` do not apply to them and they count as 0 periods
        stepped). ``"step"``: every model is stepped period by period until it repeats (the
        general engine, a second method for both). :attr:`DFResult.route` tells which route
        produced each point.

    Returns
    -------
    DFResult

    Raises
    ------
    ValueError
        On ``A <= 0``, ``w <= 0``, an unknown ``input`` or bad settings.

    Examples
    --------
    >>> from lc_monitor.describing import make_element
    >>> r = numerical_df(make_element("relay"), [0.5, 2.0])
    >>> bool(np.allclose(r.N, 4 / (np.pi * np.array([0.5, 2.0])), rtol=1e-8))
    True
    """
    check_input(input)
    a = check_amplitude(amplitude, "amplitude")
    w = check_amplitude(omega, "omega")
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
    X = af if input == "position" else af / wf
    s = _Settings(rtol, panels, nodes, max_periods, min_periods, periodic_rtol, max_level,
                  max_rows)
    route = np.full(n, choose_route(model, method), dtype=object)
    total = np.empty((n, len(HARMONICS)), complex)
    mean = np.empty(n)
    periodic = np.empty(n, bool)
    residual = np.empty(n)
    error = np.empty(n)
    periods = 0
    steps = 0
    for name, run in ROUTES.items():  # "paper" before "step": the rows it declines are stepped
        idx = np.nonzero(route == name)[0]
        if idx.size == 0:
            continue
        out = run(model, X[idx], wf[idx], s)
        done = idx[out.done]
        route[idx[~out.done]] = DECLINED_TO
        total[done], mean[done], residual[done], error[done] = (
            out.total[out.done], out.mean[out.done], out.residual[out.done],
            out.error[out.done])
        periodic[done] = out.periodic[out.done]
        periods = max(periods, out.periods)
        steps += out.steps
    # Phasors relative to the input phase: velocity input leads the position by pi/2.
    if input == "velocity":
        total = total * np.exp(-1j * np.asarray(HARMONICS, float)[None, :] * np.pi / 2)
    H = total * (1j / np.pi)
    return DFResult(
        amplitude=a.copy(), omega=w.copy(), input=input, N=(H[:, 0] / af).reshape(shape),
        harmonics=H.reshape((*shape, len(HARMONICS))), mean=(mean / (2 * np.pi)).reshape(shape),
        periodic=periodic.reshape(shape), residual=residual.reshape(shape), periods=periods,
        error=error.reshape(shape), steps=steps, route=route.astype(str).reshape(shape),
    )
