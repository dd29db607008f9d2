"""The stepping route: any steppable element driven period by period until it repeats, then one
steady period integrated by adaptive composite Gauss-Lobatto quadrature.

The element is driven with ``x = X sin(psi)``, ``v = X w cos(psi)`` (``X = A`` for position
input, ``X = A/w`` for velocity input, so the motion always starts at rest position 0 moving up)
and stepped period by period until the output at the panel boundaries repeats to
``periodic_rtol`` (the verdict and the residual are returned); then one steady period is
integrated by composite Gauss-Lobatto on panels whose edges include the input reversals
(``psi = pi/2, 3pi/2``), refined adaptively by bisection where a panel disagrees with its two
halves: the panel containing a jump of the output (relay switching, breakaway) is halved until the
jump is pinned to the tolerance, the smooth panels converge at Gauss order ``2k``. This is what
python-control's ``describing_function`` does with 100 equally spaced samples (first order on a
jump, a few percent off on a relay); here the analytic DFs are met to 1e-9 relative.

Two engines:

* :func:`step_compiled` for models with a compiled kernel (every
  :class:`friction_plant.models.FrictionModel`): one numba row per (amplitude, frequency), the
  bisection done in place along the time axis (see the comment above ``_MODE_CODES``);
* :func:`step_python` for any other steppable (the textbook :class:`Element` s): every
  (amplitude, panel) pair refines on its own, stacked along the batch axis, so one call handles
  many amplitudes of one frequency at the cost of a few hundred batched steps.

Both return the raw Fourier integrals ``∫_0^{2pi} y e^{-jn psi} dpsi`` (n = 1, 3, 5) relative to
the drive's phase; :func:`lc_monitor.describing.numerical_df` turns them into ``N``.

The paper model's first-order lag is stepped with held velocities chosen so that the kernel's
exact-for-held-``v`` exponential is exact for a linearly (:func:`_lag_delay`) or quadratically
(:func:`_lag_split`) varying steady force: its ``w tau`` is seen only through the step rules,
which leaves 1e-4 of ``N`` at ``w tau = 0.4`` against the event-driven truth (the paper route,
:mod:`lc_monitor.describing.paper`, has no such error).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from friction_plant import kernels
from friction_plant.kernels import GMS as _GMS_KIND
from friction_plant.kernels import friction_step
from friction_plant.models import FrictionModel
from lc_monitor.describing.elements import Element
from lc_monitor.describing.fourier import HARMONICS, harmonics

__all__ = ["SPLIT_R", "StepOut", "has_kernel", "step_compiled", "step_python"]

StepOut = tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64],
                NDArray[np.float64], int, int]
"""``(total, mean, residual, error, periods, steps)`` of the stepping engines."""


def has_kernel(model: Any) -> bool:
    """Whether ``model`` is stepped by :func:`step_compiled` (a FrictionModel with a compiled
    kernel) rather than :func:`step_python`."""
    return isinstance(model, FrictionModel)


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


def step_compiled(model: Any, X: NDArray[np.float64], W: NDArray[np.float64], rtol: float,
                  P: int, k: int, max_periods: int, min_periods: int, periodic_rtol: float,
                  max_level: int) -> StepOut:
    """Step every (X, w) row of a compiled-kernel model (one numba row each, per-row frequency).

    Returns
    -------
    tuple
        ``(total, mean, residual, error, periods, steps)``: ``total`` the ``(n, 3)`` complex
        integrals ``∫ y e^{-jn psi}`` over the steady period, ``mean`` ``∫ y dpsi``, the
        periodicity residual and the relative quadrature error per row, the most periods
        stepped and the total ``step`` calls.
    """
    n = X.size
    X = np.ascontiguousarray(X, dtype=float)
    W = np.ascontiguousarray(W, dtype=float)
    t, wt = _lobatto(k)
    mode = _MODE_CODES[_value_mode(model)]
    lag = float(dict(model.params).get("tau", 0.0)) if model.name == "paper" else 0.0
    S = np.ascontiguousarray(model.initial_state(n), dtype=float).reshape(n, -1)
    # Only models whose whole state is continuous may be extrapolated (no flags, no stacks).
    extrapolate = int(model.kind) in (kernels.LUGRE, kernels.DAHL)
    # Richardson needs a second-order kernel error: LuGre's held-velocity z-step.
    richardson = int(model.kind) == kernels.LUGRE
    J, mean, res, err = np.zeros((n, 6)), np.zeros(n), np.zeros(n), np.zeros(n)
    periods, steps = np.zeros(n, np.int64), np.zeros(n, np.int64)
    kp = np.asarray(model.kernel_params, dtype=float)
    _rows(int(model.kind), kp, S, X, W, lag, mode, P, t, wt, rtol, periodic_rtol, max_periods,
          min_periods, max_level, extrapolate, richardson, J, mean, res, err, periods, steps)
    total = J[:, 0::2] + 1j * J[:, 1::2]
    if int(model.kind) == kernels.GMS:
        # GMS's damping sum_i sigma1_i z_i' = damp sum_i F_i' does not act back on the element
        # forces, so over a period it adds exactly jn w damp times the harmonics of sum_i F_i
        # (by parts); the probe read sum_i F_i + sigma2 v
        visc = np.zeros_like(total)
        visc[:, 0] = kp[5] * X * W * np.pi
        hn = np.asarray(HARMONICS, float)[None, :]
        total = (total - visc) * (1.0 + 1j * hn * W[:, None] * kp[7]) + visc
    return total, mean, res, err, int(periods.max(initial=0)), int(steps.sum())


def _value_mode(model: Any) -> str:
    """How to read the element's output at a node: ``point`` (``step`` returns the value at the
    end of the step: our :class:`Element`), ``probe`` (``step`` returns the mean over the step, and
    a zero-length step returns the force held in the state: Coulomb/Stribeck/Karnopp, Dahl, GMS
    (without its damping, added exactly afterwards, see :func:`step_compiled`), paper) or ``mean``
    (only the step mean is exact: LuGre, whose zero-length step omits ``sigma1 z'``; the
    primitive of the force is integrated instead, see :func:`step_python`)."""
    if isinstance(model, Element):
        return "point"
    return "mean" if isinstance(model, FrictionModel) and model.name == "lugre" else "probe"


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

    def _step(self, state, x, v, dt):
        self.steps += 1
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


def step_python(model: Any, X: NDArray[np.float64], omega: float, rtol: float, P: int, k: int,
                max_periods: int, min_periods: int, periodic_rtol: float, max_level: int,
                max_rows: int) -> StepOut:
    """Step the rows ``X`` of any steppable at one frequency ``omega``, all (row, panel) pairs
    stacked along the batch axis.

    Returns
    -------
    tuple
        ``(total, mean, residual, error, periods, steps)`` as :func:`step_compiled`.
    """
    n = X.size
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
    return total, total_m, res, err / scale, n_periods, drv.steps
