"""Compiled scalar friction kernels: the single source of truth for every friction law.

Each model kind has one numba-compiled scalar kernel ``_<kind>_step(p, s, x, v, dt) -> force``
that advances the internal state ``s`` (a 1-D view, modified in place) over ``dt`` for a motion
ending at position ``x`` with velocity ``v`` held over the step, and returns the friction force
*averaged over the step* (the impulse divided by ``dt``), which is what a mass integrator needs and
makes ``force * dx`` the friction work of the step. :func:`friction_step` dispatches on an integer
kind; :func:`batch_step` loops it over a leading batch axis (used by ``FrictionModel.step``) and
:func:`plant_advance` runs the mass-plus-friction substep loop (used by ``Plant.step``), so the
describing-function code and the plant execute the very same compiled law.

Parameter vectors ``p`` are packed by :mod:`friction_plant.models`; their layouts are listed next
to the kind constants below. Everything is compiled with ``cache=True`` (the cache location comes
from ``NUMBA_CACHE_DIR``, set by ``setup.sh``).
"""

from __future__ import annotations

import math

from numba import njit

# Kind ids and parameter layouts (p[...]).
COULOMB = 0  # [F_c, sigma]
STRIBECK = 1  # [F_c, F_s, v_s, delta, sigma]
KARNOPP = 2  # [F_c, F_s, v_s, delta, sigma, Dv]
DAHL = 3  # [sigma0, F_c, exponent]                 state [x_prev, F]
LUGRE = 4  # [sigma0, sigma1, sigma2, F_c, F_s, v_s, delta]   state [z]
GMS = 5  # [N, F_c, F_s, v_s, delta, sigma2, C, sigma1/sigma0, k_0..k_N-1, alpha_0..]  state [F_i]
PAPER = 6  # [F_s, F_c, Z_b, v_s, sigma, tau, max_depth]
#   state [x_prev, F, mode (0 pre-slide, 1 sliding, 2 pre-slide from the virgin point), dir, n,
#          (z_r, F_r) * max_depth]

STATIC_KINDS = (COULOMB, STRIBECK, KARNOPP)
PAPER_HEADER = 5  # state slots before the reversal stack


@njit(cache=True)
def _sign(v: float) -> float:
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def stribeck_curve(speed: float, F_c: float, F_s: float, v_s: float, delta: float) -> float:
    """Magnitude of the Stribeck curve ``F_c + (F_s - F_c) exp(-(|v|/v_s)^delta)``."""
    r = abs(speed) / v_s
    # the common exponents without a general pow (the plant calls this every substep)
    if delta == 2.0:
        q = r * r
    elif delta == 1.0:
        q = r
    else:
        q = r**delta
    return F_c + (F_s - F_c) * math.exp(-q)


# --------------------------------------------------------------------------------- static maps
@njit(cache=True)
def _coulomb_step(p, s, x, v, dt):
    return p[0] * _sign(v) + p[1] * v


@njit(cache=True)
def _stribeck_step(p, s, x, v, dt):
    return _sign(v) * stribeck_curve(v, p[0], p[1], p[2], p[3]) + p[4] * v


@njit(cache=True)
def _karnopp_step(p, s, x, v, dt):
    # Motion-driven Karnopp knows no applied force: inside the stick band it returns 0 (the
    # minimum-norm element of the stick set); the plant resolves the band with the applied force.
    if abs(v) < p[5]:
        return 0.0
    return _sign(v) * stribeck_curve(v, p[0], p[1], p[2], p[3]) + p[4] * v


# ----------------------------------------------------------------------------------- Dahl
@njit(cache=True)
def _dahl_force_after(F: float, d: float, dist: float, sigma0: float, F_c: float, ex: float):
    # Exact solution in displacement of dF/dx = sigma0 * |1 - F d/F_c|^ex * sgn(1 - F d/F_c)
    # along a monotone path of length dist in direction d, with y = 1 - F d / F_c.
    y0 = 1.0 - F * d / F_c
    lam = sigma0 * dist / F_c
    if y0 <= 0.0:
        # beyond the Coulomb level (only after a parameter change): relax back towards F_c
        y = y0 * math.exp(-lam)
    elif ex == 1.0:
        y = y0 * math.exp(-lam)
    elif ex > 1.0:
        y = (y0 ** (1.0 - ex) + (ex - 1.0) * lam) ** (1.0 / (1.0 - ex))
    else:
        w = y0 ** (1.0 - ex) - (1.0 - ex) * lam
        y = w ** (1.0 / (1.0 - ex)) if w > 0.0 else 0.0
    return d * F_c * (1.0 - y)


@njit(cache=True)
def _dahl_step(p, s, x, v, dt):
    dx = x - s[0]
    F0 = s[1]
    if dx == 0.0:
        return F0
    d = _sign(dx)
    dist = abs(dx)
    Fm = _dahl_force_after(F0, d, 0.5 * dist, p[0], p[1], p[2])
    F1 = _dahl_force_after(F0, d, dist, p[0], p[1], p[2])
    s[0] = x
    s[1] = F1
    # Simpson mean over the (straight) path: the exact work divided by the displacement to O(dx^5)
    return (F0 + 4.0 * Fm + F1) / 6.0


# ----------------------------------------------------------------------------------- LuGre
@njit(cache=True)
def _lugre_step(p, s, x, v, dt):
    sigma0 = p[0]
    sigma1 = p[1]
    sigma2 = p[2]
    z0 = s[0]
    if v == 0.0 or dt <= 0.0:
        return sigma0 * z0 + sigma2 * v
    g = stribeck_curve(v, p[3], p[4], p[5], p[6])
    # dz/dt = v - a z with a = sigma0 |v| / g: exact for v held over dt
    a = sigma0 * abs(v) / g
    z_ss = v / a
    ah = a * dt
    e = math.exp(-ah)
    z1 = z_ss + (z0 - z_ss) * e
    # mean of z over the step; (1 - e)/ah computed stably for small ah
    frac = (1.0 - e) / ah if ah > 1e-8 else 1.0 - 0.5 * ah
    z_mean = z_ss + (z0 - z_ss) * frac
    s[0] = z1
    return sigma0 * z_mean + sigma1 * (z1 - z0) / dt + sigma2 * v


# ------------------------------------------------------------------------------------ GMS
@njit(cache=True)
def _gms_step(p, s, x, v, dt):
    n = int(p[0])
    sigma2 = p[5]
    C = p[6]
    damp = p[7]  # sigma1 / sigma0: element damping sigma1_i = sigma1 k_i / sigma0
    K = 8  # first stiffness slot
    if v == 0.0 or dt <= 0.0:
        total = 0.0
        for i in range(n):
            total += s[i]
        return total + sigma2 * v
    d = _sign(v)
    sv = stribeck_curve(v, p[1], p[2], p[3], p[4])
    total = 0.0
    change = 0.0
    for i in range(n):
        k = p[K + i]
        lim = p[K + n + i] * sv
        T = d * lim
        F = s[i]
        if d * F < lim:
            # sticking element: F grows at k v until it reaches the slip limit
            t1 = (T - F) / (k * v)
            if t1 >= dt:
                F1 = F + k * v * dt
                mean = 0.5 * (F + F1)
            else:
                F1 = T
                mean = (0.5 * (F + T) * t1 + T * (dt - t1)) / dt
        else:
            # slipping element: exponential attraction to the slip limit at rate C
            cd = C * dt
            e = math.exp(-cd)
            F1 = T + (F - T) * e
            frac = (1.0 - e) / cd if cd > 1e-8 else 1.0 - 0.5 * cd
            mean = T + (F - T) * frac
        s[i] = F1
        total += mean
        change += F1 - F
    # sum_i sigma1_i dz_i/dt with z_i = F_i / k_i and sigma1_i = damp k_i
    return total + damp * change / dt + sigma2 * v


# ---------------------------------------------------------------------------------- paper
@njit(cache=True)
def _paper_lag(p, F, v, d, dt):
    """Gross sliding: tau dF/dt = F_ss(v) - F for v held; returns (F_end, F_mean)."""
    F_ss = d * stribeck_curve(abs(v), p[1], p[0], p[3], 2.0)
    tau = p[5]
    if tau <= 0.0 or dt <= 0.0:
        return F_ss, F_ss
    r = dt / tau
    e = math.exp(-r)
    frac = (1.0 - e) / r if r > 1e-8 else 1.0 - 0.5 * r
    return F_ss + (F - F_ss) * e, F_ss + (F - F_ss) * frac


@njit(cache=True)
def _paper_step(p, s, x, v, dt):
    F_s = p[0]
    Z_b = p[2]
    depth = int(p[6])
    H = PAPER_HEADER
    x0 = s[0]
    F0 = s[1]
    dx = x - x0
    if dx == 0.0:
        # no motion, no change (the lag acts only while sliding); the damping term is sigma v
        return F0 if s[2] == 1.0 else F0 + p[4] * v
    d = _sign(dx)
    mode = s[2]
    dirn = s[3]
    n = int(s[4])
    if mode == 1.0:
        if d == dirn:
            F1, Fm = _paper_lag(p, F0, v, d, dt)
            s[0] = x
            s[1] = F1
            return Fm
        # reversal in gross sliding: new outermost pre-slide branch from the current (x, F)
        s[2] = 0.0
        n = 1
        s[H] = x0
        s[H + 1] = F0
    elif dirn != 0.0 and d != dirn:
        # reversal in pre-slide: push (x0, F0); a full stack forgets its two innermost points
        if n >= depth:
            n -= 2
        s[H + 2 * n] = x0
        s[H + 2 * n + 1] = F0
        n += 1
    s[3] = d
    # mode 2: the bottom of the stack is the virgin point, which is not a reversal point, so the
    # branch from the first reversal is an outermost one (it heads for saturation)
    virgin = mode == 2.0
    F1 = F0
    sliding_from = 0.0  # position where saturation was reached, if it was
    saturated = False
    while True:
        zr = s[H + 2 * (n - 1)]
        Fr = s[H + 2 * (n - 1) + 1]
        if n >= 3 or (n == 2 and not virgin):
            zt = s[H + 2 * (n - 2)]
            Ft = s[H + 2 * (n - 2) + 1]
            outer = False
        else:
            zt = zr + d * Z_b * abs(d * F_s - Fr) / F_s
            Ft = d * F_s
            outer = True
        if d * (x - zt) >= 0.0:
            if outer:
                saturated = True
                sliding_from = zt
                break
            # wiping-out: the inner loop closes at its opening reversal point
            if n == 2:
                n = 1  # the bottom point stays: outermost branch from it in direction d
            else:
                n -= 2  # back on the branch from the point below (the virgin curve if n == 1)
            continue
        F1 = Fr + (Ft - Fr) * math.sin((x - zr) / (zt - zr) * (0.5 * math.pi))
        break
    damping = p[4] * v  # pre-slide damping sigma v (absent in gross sliding)
    if saturated:
        # the lag starts from the total force at saturation, so F is continuous
        frac_slide = (x - sliding_from) / dx
        F1, _ = _paper_lag(p, d * F_s + damping, v, d, dt * frac_slide)
        s[2] = 1.0
        n = 0
        mean = 0.5 * (F0 + damping + F1)
    else:
        mean = 0.5 * (F0 + F1) + damping
    s[0] = x
    s[1] = F1
    s[4] = float(n)
    return mean


# ------------------------------------------------------------------------------- dispatch
@njit(cache=True)
def friction_step(kind, p, s, x, v, dt):
    """Advance one state ``s`` of model ``kind``; return the mean friction force over ``dt``."""
    if kind == COULOMB:
        return _coulomb_step(p, s, x, v, dt)
    if kind == STRIBECK:
        return _stribeck_step(p, s, x, v, dt)
    if kind == KARNOPP:
        return _karnopp_step(p, s, x, v, dt)
    if kind == DAHL:
        return _dahl_step(p, s, x, v, dt)
    if kind == LUGRE:
        return _lugre_step(p, s, x, v, dt)
    if kind == GMS:
        return _gms_step(p, s, x, v, dt)
    return _paper_step(p, s, x, v, dt)


@njit(cache=True)
def batch_step(kind, p, S, X, V, DT, out):
    """``friction_step`` over a leading batch axis of ``S`` (batch, n_state)."""
    for b in range(X.shape[0]):
        out[b] = friction_step(kind, p, S[b], X[b], V[b], DT[b])


@njit(cache=True)
def path_step(kind, p, s, X, V, DT, out):
    """``friction_step`` of one state ``s`` along a path over time (``X``, ``V``, ``DT``)."""
    for k in range(X.shape[0]):
        out[k] = friction_step(kind, p, s, X[k], V[k], DT[k])


@njit(cache=True)
def friction_potential(kind, p, s):
    """Elastic energy stored in the friction element (bristles), J; 0 where none is defined."""
    if kind == DAHL:
        return 0.5 * s[1] * s[1] / p[0]
    if kind == LUGRE:
        return 0.5 * p[0] * s[0] * s[0]
    if kind == GMS:
        n = int(p[0])
        e = 0.0
        for i in range(n):
            e += 0.5 * s[i] * s[i] / p[8 + i]
        return e
    return 0.0


@njit(cache=True)
def _static_slide_force(kind, p, d, v):
    """Friction of a static model sliding in direction d (also at v = 0, breaking away)."""
    speed = abs(v)
    if kind == COULOMB:
        return d * p[0] + p[1] * v
    if kind == KARNOPP and speed < p[5]:
        return d * p[1] + p[4] * v  # inside the band: the applied force saturated at F_s
    return d * stribeck_curve(speed, p[0], p[1], p[2], p[3]) + p[4] * v


# Slots of the plant work vector y.
Y_X = 0
Y_V = 1
Y_FLAST = 2  # mean friction force of the last substep (the predictor's estimate)
Y_WU = 3  # work done by u
Y_WEXT = 4  # work done by the external force
Y_WFRIC = 5  # work absorbed by friction (dissipated + stored)
Y_FREPORT = 6  # friction force reported at the end of the step
Y_POT = 7  # elastic energy stored in the friction element at the end of the step
Y_SIZE = 8


@njit(cache=True)
def plant_advance(kind, p, breakaway, fs, y, u, fext, m, h, n):
    """Advance mass + friction by ``n`` substeps of ``h`` with ``u`` and ``fext`` held.

    Dynamic models: a predictor gives the substep's mid velocity, the friction kernel advances
    its state with that velocity held (exact exponential updates) and returns the mean force, the
    mass takes ``v += h (u + fext - F)/m`` and ``x += h (v_old + v_new)/2``; this is second order
    and makes ``(u + fext - F) dx`` equal the kinetic-energy change exactly, so the energy
    bookkeeping balances to round-off. Static (set-valued) models: ``v == 0`` means stuck; a stuck
    mass stays stuck, with friction equal to the applied force, while ``|u + fext| <= breakaway``;
    a sliding mass whose velocity would cross zero is stopped at the crossing (exact under the
    substep's constant acceleration) and the remaining time is resolved again, so there is no
    chatter.
    """
    ua = u + fext
    for _ in range(n):
        x = y[Y_X]
        v = y[Y_V]
        if kind <= KARNOPP:
            rem = h
            for _k in range(4):
                if rem <= 0.0:
                    break
                if v == 0.0:
                    if abs(ua) <= breakaway:
                        y[Y_FREPORT] = ua
                        y[Y_FLAST] = ua
                        rem = 0.0
                        break
                    d = _sign(ua)
                else:
                    d = _sign(v)
                F0 = _static_slide_force(kind, p, d, v)
                v_pred = v + rem * (ua - F0) / m
                v_sub = 0.5 * (v + v_pred) if d * v_pred > 0.0 else 0.5 * v
                F = _static_slide_force(kind, p, d, v_sub)
                v_new = v + rem * (ua - F) / m
                if d * v_new <= 0.0:
                    # velocity reaches zero inside the substep: stop exactly there
                    acc = (ua - F) / m
                    t_stop = -v / acc if acc != 0.0 else rem
                    if t_stop > rem:
                        t_stop = rem
                    dx = 0.5 * v * t_stop
                    v_new = 0.0
                    rem -= t_stop
                else:
                    dx = 0.5 * (v + v_new) * rem
                    rem = 0.0
                y[Y_WU] += u * dx
                y[Y_WEXT] += fext * dx
                y[Y_WFRIC] += F * dx
                if kind == KARNOPP and v_new != 0.0 and abs(v_new) < p[5] and abs(v_new) < abs(v):
                    if abs(ua) <= p[1]:
                        # decelerating into the stick band: stick; friction absorbs the rest
                        y[Y_WFRIC] += 0.5 * m * v_new * v_new
                        v_new = 0.0
                x += dx
                v = v_new
                y[Y_FREPORT] = F
                y[Y_FLAST] = F
            y[Y_X] = x
            y[Y_V] = v
            continue
        v_pred = v + h * (ua - y[Y_FLAST]) / m
        v_sub = 0.5 * (v + v_pred)
        F = friction_step(kind, p, fs, x + h * v_sub, v_sub, h)
        v_new = v + h * (ua - F) / m
        dx = 0.5 * h * (v + v_new)
        y[Y_WU] += u * dx
        y[Y_WEXT] += fext * dx
        y[Y_WFRIC] += F * dx
        y[Y_X] = x + dx
        y[Y_V] = v_new
        y[Y_FLAST] = F
        y[Y_FREPORT] = F
    y[Y_POT] = friction_potential(kind, p, fs)
