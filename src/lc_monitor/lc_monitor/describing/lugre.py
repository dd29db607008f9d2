"""The LuGre route: the periodic orbit as the fixed point of an affine half-period map.

LuGre's ``z`` obeys ``dz/dpsi = X cos(psi) - beta(psi) z``, ``beta = sigma0 X |cos psi| / g(v)``:
linear in ``z`` for a given input. So the half-period map ``z(0) -> z(pi)`` is affine,
``z(pi) = p + q z(0)`` with ``q = exp(-∫beta)`` in ``(0, 1]``, and by the odd symmetry
``(z, v) -> (-z, -v)`` the periodic orbit has ``z(pi) = -z(0)``: ``z(0) = -p/(1 + q)``, solved,
not settled to (small amplitudes contract by only ~0.3 per period), and only half a period is
integrated. Each step is one Radau IIA collocation step (3 stages, order 5, L-stable: ``beta h``
reaches 1e3 in gross sliding) written as an affine map of its start ``z``, so a step is reusable
from any start and the unknown ``z(0)`` is carried symbolically (``z = p + q z(0)``); steps are
refined by step doubling. The force's fundamental needs only ``∫z e^{-jn psi}``: by parts,
``sigma1 z'`` contributes ``jn sigma1 w ∫z e^{-jn psi}`` (the boundary term vanishes over a
period), so the stiff ``z' = X cos - beta z``, whose stage error ``beta`` amplifies, is never
evaluated.

Used by :func:`lc_monitor.describing.numerical_df` for LuGre with ``method="auto"`` (route
``"lugre"``); ``method="step"`` steps LuGre like every other model (route ``"step"``), and the
two agree to the tolerance (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from friction_plant.kernels import stribeck_curve
from lc_monitor.describing.fourier import harmonics

__all__ = ["lugre_half_period"]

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


def lugre_half_period(kp: NDArray[np.float64], X: NDArray[np.float64], W: NDArray[np.float64],
                      P: int, rtol: float, max_level: int
                      ) -> tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64],
                                 int]:
    """The steady LuGre DF integrals of every (X, w) row from the solved fixed point.

    Parameters
    ----------
    kp
        The LuGre kernel's parameter vector ``[sigma0, sigma1, sigma2, F_c, F_s, v_s, delta]``.
    X, W
        Drive amplitude ``x = X sin psi`` and frequency per row.
    P
        Initial panels per period (half of them over the half period).
    rtol, max_level
        Relative tolerance of ``N`` and the deepest step halving.

    Returns
    -------
    tuple
        ``(total, residual, error, steps)``: the ``(n, 3)`` complex integrals
        ``∫_0^{2pi} F e^{-jn psi} dpsi`` (n = 1, 3, 5), the fixed point's residual, the relative
        error estimate and the stage evaluations (three per Radau step).
    """
    n = X.size
    J, res, err = np.zeros((n, 6)), np.zeros(n), np.zeros(n)
    steps = np.zeros(n, np.int64)
    _lugre_rows(np.asarray(kp, dtype=float), np.ascontiguousarray(X, dtype=float),
                np.ascontiguousarray(W, dtype=float), P, rtol, max_level, J, res, err, steps)
    return J[:, 0::2] + 1j * J[:, 1::2], res, err, int(steps.sum())
