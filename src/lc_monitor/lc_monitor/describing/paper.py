"""The paper model's describing function in gross sliding, by events and quadrature (no stepping).

Route ``"paper"`` of :func:`lc_monitor.describing.numerical_df` (``method="auto"``) for the
``paper`` model at amplitudes that saturate; the stepping engine (``method="step"``) is the second
method.

Over the half period ``psi in [pi/2, 3pi/2]`` (``x = X sin psi`` falls from ``X`` to ``-X``,
``v = X w cos psi``) the steady response is, with ``F_r`` the force at the top reversal:

* pre-slide on the outermost branch from ``(X, F_r)`` towards ``-F_s``:
  ``F = F_r + (-F_s - F_r) sin((x - X)/(z_t - X) pi/2) + sigma v``, an explicit function of
  ``psi``, until ``x = z_t = X - Z_b (F_s + F_r)/F_s`` at ``psi_sat = pi - asin(z_t/X)``;
* gross sliding from ``F(psi_sat) = -F_s + sigma v`` under the lag ``w tau F' = F_ss - F``.
  Its Fourier integrals follow by parts without the lag's spike (width ``w tau`` in ``psi``):
  ``(1 + jn w tau) ∫F e^{-jn psi} = ∫F_ss e^{-jn psi} - w tau [F e^{-jn psi}]``;
  the force at the next reversal is the lag's convolution
  ``F(3pi/2) = e^{-S} F(psi_sat) + ∫_0^S e^{-s} F_ss(3pi/2 - w tau s) ds``,
  ``S = (3pi/2 - psi_sat)/(w tau)``.

The odd symmetry closes the cycle: ``F(3pi/2) = -F_r``, a fixed point in ``F_r`` (the lag
forgets ``F_r`` within a few ``tau``, so it converges in two or three evaluations) and the
full-period integrals are twice the half's. Every integral is adaptive Gauss-Kronrod (7/15) on
smooth integrands: the only non-smooth points (the reversals, ``psi_sat``) are interval ends, and
the Stribeck rise within ``v_s/(X w)`` of the reversal gets graded breakpoints, so a feature
narrower than an interval's first node is never skipped. Amplitudes that do not saturate (the
steady loop then depends on the start, see :mod:`lc_monitor.paper_audit`) are left to the stepping
engine: ``ok[r]`` is 0 for them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from friction_plant.kernels import stribeck_curve
from lc_monitor.describing.fourier import harmonics

# Gauss-Kronrod 7/15 on [-1, 1] (QUADPACK's qk15): Kronrod nodes, Kronrod weights, and the Gauss
# weights of the odd-indexed nodes (1, 3, 5) and the centre
_XK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                0.207784955007898467600689403773245, 0.0])
_WK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                0.381830050505118944950369775488975, 0.417959183673469387755102040816327])

PRE, SLIDE, CONV = 0, 1, 2  # the integrands
_NV = 6  # values per integrand evaluation: Re/Im of n = 1, 3, 5 (CONV uses the first)
_DEPTH = 60


@njit(cache=True, inline="always")
def _fss(q, v):
    # sgn(v) F_ss(|v|) with the kernel's own Stribeck curve (the paper model's delta is 2)
    m = stribeck_curve(v, q[1], q[0], q[3], 2.0)
    return m if v > 0.0 else -m


@njit(cache=True)
def _integrand(code, q, psi, out):
    # q = [F_s, F_c, Z_b, v_s, sigma, tau, X, w, F_r, z_t]
    X = q[6]
    w = q[7]
    if code == CONV:  # psi is s, the lag's time before the reversal in units of tau
        out[0] = math.exp(-psi) * _fss(q, X * w * math.cos(1.5 * math.pi - w * q[5] * psi))
        return
    sn = math.sin(psi)
    cs = math.cos(psi)
    v = X * w * cs
    if code == PRE:
        Fr = q[8]
        F = Fr + (-q[0] - Fr) * math.sin((X * sn - X) / (q[9] - X) * (0.5 * math.pi)) + q[4] * v
    else:
        F = _fss(q, v)
    for m in range(_NV):
        out[m] = 0.0
    harmonics(sn, cs, F, out)


@njit(cache=True)
def _gk15(code, q, a, b, res, err, f):
    # one Gauss-Kronrod 7/15 rule on [a, b]: res = Kronrod, err = |Kronrod - Gauss| (per value)
    c = 0.5 * (a + b)
    hl = 0.5 * (b - a)
    for m in range(_NV):
        res[m] = 0.0
        err[m] = 0.0
    _integrand(code, q, c, f)
    for m in range(_NV):
        res[m] += _WK[7] * f[m]
        err[m] += _WG[3] * f[m]
    for j in range(7):
        for sgn in (-1.0, 1.0):
            _integrand(code, q, c + sgn * hl * _XK[j], f)
            for m in range(_NV):
                res[m] += _WK[j] * f[m]
                if j % 2 == 1:
                    err[m] += _WG[j // 2] * f[m]
    for m in range(_NV):
        res[m] *= hl
        err[m] = abs(res[m] - err[m] * hl)


@njit(cache=True)
def _first_level(code, q, edges, first):
    # GK15 on every interval between ``edges``: first[i] = [K (6 values), |K - G| (6 values)];
    # returns the evaluations made
    f = np.empty(_NV)
    for i in range(edges.shape[0] - 1):
        _gk15(code, q, edges[i], edges[i + 1], first[i, :_NV], first[i, _NV:], f)
    return 15 * (edges.shape[0] - 1)


@njit(cache=True)
def _adaptive(code, q, edges, tol, length, total, nev, first):
    """Adaptive GK15 over the intervals between ``edges``: an interval is accepted when its
    fundamental's |K - G| is within ``tol`` times its share ``h/length`` of the range. Adds the
    integrals to ``total[0:6]`` and returns ``(error estimate, evaluations)``. ``first``: the
    intervals' own rules from :func:`_first_level`, if already computed (else 0 rows)."""
    st_a = np.empty(_DEPTH + 2)
    st_b = np.empty(_DEPTH + 2)
    st_l = np.empty(_DEPTH + 2, np.int64)
    res = np.empty(_NV)
    er = np.empty(_NV)
    f = np.empty(_NV)
    e_sum = 0.0
    for i in range(edges.shape[0] - 1):
        if not edges[i + 1] > edges[i]:
            continue
        st_a[0] = edges[i]
        st_b[0] = edges[i + 1]
        st_l[0] = 0
        top = 1
        while top > 0:
            top -= 1
            a = st_a[top]
            b = st_b[top]
            if st_l[top] == 0 and first.shape[0] > 0:
                res[:] = first[i, :_NV]
                er[:] = first[i, _NV:]
            else:
                _gk15(code, q, a, b, res, er, f)
                nev += 15
            if code == CONV:
                e = er[0]
                mag = abs(res[0])
            else:
                e = math.sqrt(er[0] * er[0] + er[1] * er[1])
                mag = abs(res[0]) + abs(res[1])
            # accepted within its share of tol, or at the rounding floor (a tol below it would
            # bisect to the depth limit everywhere)
            if e <= tol * (b - a) / length or e <= 1e-14 * mag or st_l[top] >= _DEPTH:
                for m in range(_NV):
                    total[m] += res[m]
                e_sum += e
            else:
                mid = 0.5 * (a + b)
                st_a[top] = mid
                st_b[top] = b
                st_l[top] = st_l[top] + 1
                st_a[top + 1] = a
                st_b[top + 1] = mid
                st_l[top + 1] = st_l[top]
                top += 2
    return e_sum, nev


@njit(cache=True)
def _graded(a, b, at, scale, ratio, toward_end):
    # [a, b] with breakpoints at distances scale * ratio^k from one end (k = 0, 1, ...)
    K = 0
    while K < 60 and scale * ratio**K < b - a:
        K += 1
    ed = np.empty(K + 2)
    ed[0] = a
    ed[K + 1] = b
    for k in range(K):
        d = scale * ratio**k
        ed[k + 1] = at - d if toward_end else at + d
    ed.sort()
    return ed


@njit(cache=True)
def _reversal_force(q, psi_sat, Fsat, tol):
    # F at psi = 3pi/2 from F(psi_sat) = Fsat through the lag (convolution in s = time/tau)
    wt = q[7] * q[5]
    if wt <= 0.0:
        return -q[0], 0  # tau = 0: F_ss(0-) = -F_s
    S = (1.5 * math.pi - psi_sat) / wt
    Smax = min(S, 50.0)
    # the Stribeck scale in s: u_s/(w tau), graded from s = 0 (the reversal)
    us = q[3] / (q[6] * q[7]) / wt
    ed = _graded(0.0, Smax, 0.0, min(us, 1.0), 4.0, False)
    tot = np.zeros(_NV)
    _, nev = _adaptive(CONV, q, ed, tol, Smax, tot, 0, np.empty((0, 2 * _NV)))
    return tot[0] + (math.exp(-S) * Fsat if S < 50.0 else 0.0), nev


@njit(cache=True, parallel=True)
def paper_rows(p, X, W, P, rtol, J, res, err, ok, evals):
    """Steady DF integrals of the paper model for rows ``X, W`` (see the module docstring).

    ``p`` is the kernel's parameter vector ``[F_s, F_c, Z_b, v_s, sigma, tau, max_depth]``;
    ``J[r]`` receives ``∫_0^{2pi} F e^{-jn psi} dpsi`` (n = 1, 3, 5 as Re, Im pairs), ``res`` the
    fixed point's residual ``|F(3pi/2) + F_r|/F_s``, ``err`` the quadrature error estimate
    relative to ``|J1|``, ``ok`` 1 where the cycle saturates, ``evals`` the integrand
    evaluations."""
    R = X.shape[0]
    F_s = p[0]
    Z_b = p[2]
    tau = p[5]
    for r in prange(R):
        Xr = X[r]
        w = W[r]
        q = np.empty(10)
        for i in range(6):
            q[i] = p[i]
        q[6] = Xr
        q[7] = w
        ok[r] = 0
        nev = 0
        wt = w * tau
        # fixed point in F_r: the reversal force that the half cycle reproduces (mirrored)
        Fr = F_s
        good = False
        tolF = max(1e-3 * rtol, 1e-13) * F_s  # F_r moves J1 by about as much
        psi_sat = 0.0
        zt = 0.0
        for _ in range(60):
            zt = Xr - Z_b * (F_s + Fr) / F_s
            if not (-Xr < zt < Xr):
                break
            psi_sat = math.pi - math.asin(zt / Xr)
            Fsat = -F_s + p[4] * Xr * w * math.cos(psi_sat)
            Fend, n1 = _reversal_force(q, psi_sat, Fsat, tolF)
            nev += n1
            d = abs(-Fend - Fr)
            Fr = -Fend
            if d <= 0.01 * tolF:
                good = True
                break
        zt = Xr - Z_b * (F_s + Fr) / F_s
        if not good or not (-Xr < zt < Xr):
            evals[r] = nev
            continue
        psi_sat = math.pi - math.asin(zt / Xr)
        Fsat = -F_s + p[4] * Xr * w * math.cos(psi_sat)
        Fend, n1 = _reversal_force(q, psi_sat, Fsat, tolF)
        nev += n1
        res[r] = abs(Fend + Fr) / F_s
        q[8] = Fr
        q[9] = zt
        # a first estimate of |J1| on the initial panels sets the absolute tolerance
        h0 = 2.0 * math.pi / P
        nps = max(1, math.ceil((psi_sat - 0.5 * math.pi) / h0))
        pre_ed = np.linspace(0.5 * math.pi, psi_sat, nps + 1)
        # sliding: uniform up to the outermost graded point, then the grading towards the
        # reversal at 3pi/2 from the Stribeck scale u_s = v_s/(X w) (in psi)
        sl = _graded(psi_sat, 1.5 * math.pi, 1.5 * math.pi, min(p[3] / (Xr * w), h0), 4.0,
                     True)
        g0 = sl[1] if sl.shape[0] > 2 else 1.5 * math.pi
        nsl = max(1, math.ceil((g0 - psi_sat) / h0))
        sl_ed = np.concatenate((np.linspace(psi_sat, g0, nsl + 1)[:-1], sl[1:]))
        # (the adaptive passes start from these same rules)
        pre1 = np.empty((pre_ed.shape[0] - 1, 2 * _NV))
        sl1 = np.empty((sl_ed.shape[0] - 1, 2 * _NV))
        nev += _first_level(PRE, q, pre_ed, pre1) + _first_level(SLIDE, q, sl_ed, sl1)
        e1r = pre1[:, 0].sum() + sl1[:, 0].sum()
        e1i = pre1[:, 1].sum() + sl1[:, 1].sum()
        scale = max(2.0 * math.sqrt(e1r * e1r + e1i * e1i), 1e-300 * F_s)
        tol = 0.25 * rtol * scale  # over the half period, shared by length
        pre = np.zeros(_NV)
        e1, nev = _adaptive(PRE, q, pre_ed, tol, math.pi, pre, nev, pre1)
        ss = np.zeros(_NV)
        e2, nev = _adaptive(SLIDE, q, sl_ed, tol, math.pi, ss, nev, sl1)
        # the lag by parts: (1 + jn w tau) I = ∫F_ss e^{-jn psi} - w tau [F e^{-jn psi}]
        for n in range(3):
            hn = 2 * n + 1
            b_re = 0.0
            b_im = 0.0
            if wt > 0.0:
                # [F e^{-jn psi}] from psi_sat (F = Fsat) to 3pi/2 (F = Fend)
                ce = math.cos(hn * 1.5 * math.pi)
                se = math.sin(hn * 1.5 * math.pi)
                c0 = math.cos(hn * psi_sat)
                s0 = math.sin(hn * psi_sat)
                b_re = wt * (Fend * ce - Fsat * c0)
                b_im = wt * (-Fend * se + Fsat * s0)
            nr = ss[2 * n] - b_re
            ni = ss[2 * n + 1] - b_im
            dr = 1.0
            di = hn * wt
            den = dr * dr + di * di
            lr = (nr * dr + ni * di) / den
            li = (ni * dr - nr * di) / den
            J[r, 2 * n] = 2.0 * (pre[2 * n] + lr)
            J[r, 2 * n + 1] = 2.0 * (pre[2 * n + 1] + li)
        err[r] = 2.0 * (e1 + e2) / scale
        ok[r] = 1
        evals[r] = nev
