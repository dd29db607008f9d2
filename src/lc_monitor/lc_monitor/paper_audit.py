"""The paper's describing function: eq. 23 as printed, the correct closed form, and the audit.

The model is the ``paper`` friction model of docs/ARCHITECTURE.md (the plant runs exactly that):
sine pre-slide branches of initial stiffness ``pi F_s/(2 Z_b)`` with non-local memory, saturation
at ``±F_s`` after ``Z_b |s F_s - F_r| / F_s`` of travel, then gross sliding on
``F_ss(v) = sgn(v)(F_c + (F_s - F_c) exp(-(v/v_s)²))`` (lag ``tau``); ``sigma v`` is the
pre-slide damping added to the branch force (the team's reading of the paper's undefined
sigma, see ARCHITECTURE.md). Input
``x = A sin(wt)``, ``N = (b1 + j a1)/A`` (convention of :mod:`lc_monitor.describing`).

Closed form (derived here; ``tau = 0``)
---------------------------------------
Write ``theta = u + pi/2`` so that ``x = A cos u`` falls from ``A`` to ``-A`` for ``u in [0, pi]``.

*A > Z_b.* After the first reversal the motion reverses from gross sliding with
``F = F_ss(0+) = F_s``; the outermost branch then spans ``2 Z_b`` and ``2 F_s``,
``F = F_s - 2 F_s sin(k (1 - cos u)) + sigma v``, ``k = A pi/(4 Z_b)``, ``v = -A w sin u``,
until ``1 - cos u_s = 2 Z_b/A``, then slides on ``F_ss(v)``. The loop is odd-symmetric, so with
``beta = A w / v_s``, ``c_s = cos u_s``, ``s_s = sin u_s``:

    b1 = (2/pi) [ F_s s_s - 2 F_s B(k, u_s) - sigma A w s_s²/2
                  + F_c s_s + (F_s - F_c) sqrt(pi)/(2 beta) erf(beta s_s) ]
    a1 = (2/pi) [ 2 F_s/k - F_s (2 Z_b/A) + sigma A w (u_s/2 - sin(2 u_s)/4)
                  + F_c (1 + c_s) + (F_s - F_c)/beta (exp(-beta² s_s²) D(beta c_s) + D(beta)) ]

with ``D`` Dawson's integral and ``B(k, u_s) = ∫_0^{u_s} sin(k - k cos u) cos u du``, summed in
closed form by the Jacobi-Anger expansion
``sin(k - k cos u) = sin k [J0(k) + 2 Σ (-1)^n J_2n(k) cos 2nu] - 2 cos k Σ (-1)^n J_2n+1(k)
cos (2n+1)u`` term by term (the series converges super-exponentially once the order exceeds k).
For ``F_c = F_s`` and ``sigma = 0`` this is rate independent; otherwise it depends on ``w``.

*A <= Z_b* (never saturates; steady loop reached from the virgin state, which is where the
numerical DF starts too). The virgin curve reaches ``F_r = F_s rho``, ``rho = sin(A pi/(2 Z_b))``;
the descending branch is outermost (spans ``Z_b (1 + rho)``, ``Q = F_s (1 + rho)``,
``kappa = A pi/(2 Z_b (1 + rho))``), reaching ``F_m = F_s rho - Q sin 2 kappa`` at ``-A``; the
ascending branch aims at the reversal point ``(A, F_r)`` (spans ``2A`` and ``R = Q sin 2 kappa``)
and wipes out there. Over the full half-ranges only the ``cos u`` term of the expansion survives:

    b1 = Q cos(kappa) J1(kappa) + R cos(pi/4) J1(pi/4)
    a1 = (1/pi) [ Q (1 - cos 2 kappa)/kappa + 4 R/pi - 2 R ].

plus ``j sigma w`` from the damping, present over the whole cycle. This loop is not odd-symmetric
(its mean is not zero): with memory, the DF below ``Z_b`` depends on history; we define it from
the virgin state.

What goes wrong in the printed eqs. 19, 21, 23
----------------------------------------------
* Dimensions. A Fourier coefficient of a force is a force. Eq. 21 ``b1 = 4 F_s Z_b/(A pi)`` is
  a force, but eq. 19 ``a1 = (4 F_s/(A pi)) X`` (``X`` dimensionless) is N/m, so eq. 23's
  ``Im N = 4 F_s X/(A² pi)`` is N/m², not N/m: an extra ``1/A``. The correct leading term is
  ``a1 -> 4 F_s/pi`` (Coulomb), i.e. ``Im N ≈ 4 F_s/(pi A)``; at ``A = 0.0787 m`` the printed
  value is ``1/A = 12.7`` times too large.
* Order of ``b1``. The in-phase part comes from the pre-slide branch near each reversal, which
  spans ``u_s ≈ 2 sqrt(Z_b/A)`` of phase: ``b1 = O(F_s sqrt(Z_b/A))``, not eq. 21's
  ``O(F_s Z_b/A)``.
* Saturation point. Eqs. 17-19 saturate at ``|e| = Z_b`` (``phi_T = asin(Z_b/A)``), but the
  model's own simplification ``|z_t - z_r| = 2 Z_b`` (eq. 12) saturates ``2 Z_b`` after a
  reversal from saturation, at ``e = A - 2 Z_b``; eq. 17 only holds for a virgin start.
* The ``sin(A pi sqrt(1 - Z_b²/A²)/(4 Z_b))`` term oscillates in ``A/Z_b`` (argument ≈ 62 rad
  at ``A = 0.0787``), which no saturating branch (argument never above ``pi/2``) can produce; for
  ``A`` near ``2 Z_b`` it makes ``X < 0``, i.e. ``a1 < 0``: an element that *generates* energy
  (``∮F dx = pi A a1 < 0``).
* Gross sliding is replaced by ``±F_s``; with the paper's ``F_c = 0.6 N`` and ``v_s = 0.01 m/s``
  the sliding force at the cycle's speeds is close to ``F_c``, 40 % below ``F_s``, and the
  Stribeck dip and the damping make the DF frequency dependent.
* The loop. A passive element has ``a1 > 0``, so ``-1/N`` lies in the upper half-plane
  (upper-left for ``b1 > 0``). ``G_x(j w) = s/(s³ + 6 s² + 3 s + 4)`` at ``w = 2.35`` lies in the
  lower-left quadrant; the ``N`` it needs has ``Im N < 0`` (an energy source). So no passive
  friction element, and no correct DF of this one, gives ``w = 2.35 rad/s`` in that loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from lc_monitor.describing import numerical_df

PAPER_PARAMS: dict[str, float] = {
    "F_s": 1.0, "F_c": 0.6, "Z_b": 0.001, "v_s": 0.01, "sigma": 100.0, "tau": 0.002,
}
PAPER_GAINS: dict[str, float] = {"m": 1.0, "p": 3.0, "i": 4.0, "d": 6.0}
PAPER_NUMBERS: dict[str, float] = {
    "predicted_amplitude": 0.0787, "predicted_omega": 2.35,
    "simulated_amplitude": 0.0930, "simulated_omega": 0.3927,
}


def _amps(A: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(A, dtype=float)
    bad = ~np.isfinite(a) | (a <= 0)
    if np.any(bad):
        raise ValueError(f"A must be finite and > 0, got A={a[bad].flat[0]!r}")
    return a


def _check(F_s: float, Z_b: float) -> None:
    if not (math.isfinite(F_s) and F_s > 0):
        raise ValueError(f"F_s must be finite and > 0, got F_s={F_s!r}")
    if not (math.isfinite(Z_b) and Z_b > 0):
        raise ValueError(f"Z_b must be finite and > 0, got Z_b={Z_b!r}")


# ----------------------------------------------------------------------------- as printed


def _printed_X(a: NDArray[np.float64], Z_b: float) -> NDArray[np.float64]:
    zb = np.float64(Z_b)  # numpy arithmetic: Z_b**2 past 1e308 is inf (r = 0), not OverflowError
    with np.errstate(over="ignore"):
        r = np.sqrt(np.clip(1.0 - zb**2 / a**2, 0.0, None))
    return r - np.sqrt(32.0) * Z_b * np.sin(a * np.pi * r / (4.0 * Z_b)) / (a * np.pi)


def _printed_range(a: NDArray[np.float64], Z_b: float, out_of_range: str):
    if out_of_range not in ("raise", "nan"):
        raise ValueError(f"out_of_range must be 'raise' or 'nan', got {out_of_range!r}")
    if out_of_range == "raise" and np.any(a <= Z_b):
        raise ValueError(f"the printed eqs. 19-23 hold for A > Z_b only, got "
                         f"A={a[a <= Z_b].flat[0]!r}, Z_b={Z_b!r}")


def eq19_printed(A: ArrayLike, *, F_s: float, Z_b: float, out_of_range: str = "raise"):
    """The paper's eq. 19, ``a1``, exactly as printed (units N/m: see the module docstring)."""
    _check(F_s, Z_b)
    a = _amps(A)
    _printed_range(a, Z_b, out_of_range)
    v = 4.0 * F_s / (a * np.pi) * _printed_X(a, Z_b)
    return np.where(a > Z_b, v, np.nan)


def eq21_printed(A: ArrayLike, *, F_s: float, Z_b: float, out_of_range: str = "raise"):
    """The paper's eq. 21, ``b1 = 4 F_s Z_b/(A pi)``, exactly as printed."""
    _check(F_s, Z_b)
    a = _amps(A)
    _printed_range(a, Z_b, out_of_range)
    return np.where(a > Z_b, 4.0 * F_s * Z_b / (a * np.pi), np.nan)


def eq23_printed(A: ArrayLike, *, F_s: float, Z_b: float, out_of_range: str = "raise"):
    """The paper's eq. 23, ``N(A)``, exactly as printed (A > Z_b).

    ``N = 4 F_s Z_b/(A² pi) + j (4 F_s/(A² pi)) (sqrt(1 - Z_b²/A²)
    - sqrt(32) Z_b sin(A pi sqrt(1 - Z_b²/A²)/(4 Z_b))/(A pi))``.

    Parameters
    ----------
    A
        Amplitude(s) [m].
    F_s, Z_b
        Stiction force [N] and breakaway displacement [m].
    out_of_range
        ``"raise"`` (default) or ``"nan"`` for ``A <= Z_b``, where the paper gives no formula.

    Raises
    ------
    ValueError
        On ``A <= 0``, bad parameters, or ``A <= Z_b`` with ``out_of_range="raise"``.

    Examples
    --------
    >>> n = eq23_printed(0.0787, F_s=1.0, Z_b=0.001)
    >>> round(float(n.real), 4), round(float(n.imag), 1)
    (0.2056, 209.6)
    """
    _check(F_s, Z_b)
    a = _amps(A)
    _printed_range(a, Z_b, out_of_range)
    # Only A > Z_b is evaluated (NaN elsewhere computes nothing and warns of nothing); there, an
    # a**2 past the float range is inf and both terms are 0, their limit (true size < 1e-300).
    a = np.where(a > Z_b, a, np.nan)
    with np.errstate(over="ignore"):
        a2pi = a**2 * np.pi
    N = (4.0 * F_s * Z_b / a2pi) + 1j * (4.0 * F_s / a2pi) * _printed_X(a, Z_b)
    return np.where(np.isnan(a), np.nan + 0j, N)


# ---------------------------------------------------------------------------- closed form


def _bessel_B(k: float, us: float) -> float:
    """``∫_0^{us} sin(k - k cos u) cos u du`` by the Jacobi-Anger series, summed exactly.

    The series needs about ``k`` terms; beyond ``k = 5000`` (``A > 6000 Z_b``) the same integral
    is evaluated by a 64-point Gauss-Legendre rule instead: on ``[0, u_s]`` the sine's argument
    rises monotonically from 0 to ``pi/2``, so the integrand is smooth and the rule exact to
    rounding.
    """
    if k > 5000.0:
        t, wt = np.polynomial.legendre.leggauss(64)
        u = 0.5 * us * (t + 1.0)
        return float(0.5 * us * np.dot(wt, np.sin(k * (1.0 - np.cos(u))) * np.cos(u)))
    M = int(k + 40 + 6 * k ** (1 / 3))
    m = np.arange(M + 1)
    J = special.jv(m, k)
    c = np.zeros(M + 1)
    c[0] = math.sin(k) * J[0]
    ev = m[2::2]
    c[2::2] = 2.0 * (-1.0) ** (ev // 2) * math.sin(k) * J[2::2]
    od = m[1::2]
    c[1::2] = -2.0 * (-1.0) ** ((od - 1) // 2) * math.cos(k) * J[1::2]
    # ∫_0^us cos(m u) cos u du
    integ = np.empty(M + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        integ[:] = np.sin((m - 1) * us) / (2.0 * (m - 1)) + np.sin((m + 1) * us) / (2.0 * (m + 1))
    integ[1] = us / 2.0 + math.sin(2 * us) / 4.0
    return float(np.dot(c, integ))


def closed_form(A: ArrayLike, omega: ArrayLike | None = None, *, F_s: float = 1.0,
                F_c: float | None = None, Z_b: float = 0.001, v_s: float = 0.01,
                sigma: float = 0.0, tau: float = 0.0) -> NDArray[np.complex128]:
    """Exact describing function of the paper model (``tau = 0``), position input.

    Parameters
    ----------
    A
        Amplitude(s) [m], > 0 (both ``A <= Z_b`` and ``A > Z_b``).
    omega
        Frequency [rad/s]; needed when ``sigma > 0``, or ``F_c < F_s`` and ``A > Z_b`` (rate
        dependent); broadcast against ``A``.
    F_s, F_c, Z_b, v_s, sigma
        Model parameters (``F_c`` defaults to ``F_s``: the paper's idealisation ``±F_s`` in
        sliding; ``sigma`` is the pre-slide damping, default 0 as in the paper's DF).
    tau
        Must be 0: with a lag the sliding force has no closed form (use
        :func:`numerical` instead).

    Returns
    -------
    numpy.ndarray
        Complex ``N``.

    Raises
    ------
    ValueError
        On bad parameters, ``A <= 0``, ``tau != 0`` or a missing ``omega``.

    Examples
    --------
    >>> n = closed_form(0.0787, F_s=1.0, Z_b=0.001)   # F_c = F_s, sigma = 0
    >>> round(float(n.imag), 3)
    16.029
    """
    _check(F_s, Z_b)
    fc = F_s if F_c is None else float(F_c)
    if not (0.0 <= fc <= F_s):
        raise ValueError(f"F_c must be in [0, F_s], got F_c={fc}, F_s={F_s}")
    if not (math.isfinite(v_s) and v_s > 0):
        raise ValueError(f"v_s must be finite and > 0, got v_s={v_s!r}")
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be finite and >= 0, got sigma={sigma!r}")
    if tau != 0.0:
        raise ValueError(f"closed_form needs tau = 0 (no closed form with a lag), got tau={tau!r}")
    a = _amps(A)
    rate = fc < F_s or sigma > 0
    if omega is None:
        if rate and (sigma > 0 or np.any(a > Z_b)):
            raise ValueError("omega is required: with F_c < F_s or sigma > 0 the DF depends on w")
        w = np.ones_like(a)
    else:
        w = _amps(omega) if np.ndim(omega) else np.full_like(a, float(_amps(omega)))
    a, w = np.broadcast_arrays(a, w)
    out = np.empty(a.shape, complex)
    for idx in np.ndindex(a.shape):
        out[idx] = _closed_one(float(a[idx]), float(w[idx]), F_s, fc, Z_b, v_s, sigma)
    return out


def _closed_one(A: float, w: float, F_s: float, F_c: float, Z_b: float, v_s: float,
                sigma: float) -> complex:
    if A <= Z_b:
        damp = 1j * sigma * w * A  # sigma v over the whole (pre-slide) cycle: a1 += sigma A w
        rho = math.sin(A * math.pi / (2 * Z_b))
        Q = F_s * (1 + rho)
        kap = A * math.pi / (2 * Z_b * (1 + rho))
        R = Q * math.sin(2 * kap)
        kp = math.pi / 4
        b1 = Q * math.cos(kap) * special.j1(kap) + R * math.cos(kp) * special.j1(kp)
        a1 = (Q * (1 - math.cos(2 * kap)) / kap + 4 * R / math.pi - 2 * R) / math.pi
        return (complex(b1, a1) + damp) / A
    k = A * math.pi / (4 * Z_b)
    cs = 1.0 - 2.0 * Z_b / A
    us = math.acos(cs)
    ss = math.sin(us)
    beta = A * w / v_s
    dF = F_s - F_c
    slide_cos = F_c * ss
    slide_sin = F_c * (1 + cs)
    if dF > 0:
        slide_cos += dF * math.sqrt(math.pi) / (2 * beta) * math.erf(beta * ss)
        slide_sin += dF / beta * (math.exp(-beta * beta * ss * ss) * special.dawsn(beta * cs)
                                  + special.dawsn(beta))
    vA = sigma * A * w
    # branch integrals ∫_0^us F cos u du and ∫_0^us F sin u du (damping sigma v, v = -A w sin u)
    branch_cos = F_s * ss - 2 * F_s * _bessel_B(k, us) - vA * ss * ss / 2
    branch_sin = F_s * (1 - cs) - 2 * F_s / k - vA * (us / 2 - math.sin(2 * us) / 4)
    b1 = (2 / math.pi) * (branch_cos + slide_cos)
    a1 = (2 / math.pi) * (-branch_sin + slide_sin)
    return complex(b1, a1) / A


def numerical(A: ArrayLike, omega: ArrayLike = 1.0, *, rtol: float = 1e-9,
              **params: float) -> NDArray[np.complex128]:
    """Numerical DF of the ``paper`` friction model (``friction_plant``) via its batch ``step``.

    ``params`` override :data:`PAPER_PARAMS`.
    """
    from friction_plant.models import make_model

    p = dict(PAPER_PARAMS)
    p.update(params)
    return numerical_df(make_model("paper", **p), A, omega, rtol=rtol).N


# ---------------------------------------------------------------------------------- audit


@dataclass(frozen=True)
class AuditRow:
    """One amplitude/frequency of the audit table (N in N/m; ``None`` where undefined)."""

    amplitude: float
    omega: float
    printed_b1: float
    printed_a1: float
    printed_N: complex
    ideal_N: complex
    """Closed form with the paper's own idealisation (``F_c = F_s``, no damping)."""
    model_N: complex
    """Closed form with the paper's parameters (``tau = 0``)."""
    numerical_N: complex
    """Numerical DF of the plant's model with the paper's parameters (``tau = 0.002``)."""
    ratio_imag_printed_to_ideal: float
    ratio_real_printed_to_ideal: float
    relative_error_printed_vs_model: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (complex as ``[re, im]``)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, complex):
                d[k] = [v.real, v.imag]
        return d


def event_driven(A: float, omega: float, *, F_s: float, F_c: float, Z_b: float, v_s: float,
                 sigma: float, tau: float) -> complex:
    """The model's steady DF for ``tau > 0`` in gross sliding, independently of the kernels.

    The pre-slide branch from the reversal ``(-A, F_r)`` is evaluated as a function of ``x``,
    saturation is where the branch reaches its target, and the lag ``tau F' = F_ss(v) - F``
    (from ``F_s + sigma v`` at saturation) is integrated by scipy's Radau (``rtol = 1e-12``)
    together with the Fourier integrals up to the next reversal; odd symmetry closes the cycle
    (``F_r = -F`` at the reversal, iterated to 1e-14) and doubles the half-cycle integrals. A
    second method for what has no closed form; slow (a fraction of a second per amplitude).

    Raises
    ------
    ValueError
        For ``tau <= 0`` (use :func:`closed_form`) or an ``A`` too small to saturate.
    """
    from scipy.integrate import quad, solve_ivp

    if not tau > 0.0:
        raise ValueError(f"event_driven needs tau > 0 (tau = 0 has closed_form), got tau={tau}")
    w = float(omega)

    def F_ss(v: float) -> float:
        return F_c + (F_s - F_c) * math.exp(-((v / v_s) ** 2))

    Fr = -F_s
    psi_sat = 0.0
    Is = Ic = 0.0
    for _ in range(100):
        zr, zt = -A, -A + Z_b * abs(F_s - Fr) / F_s
        if zt >= A:
            raise ValueError(f"A={A} does not reach gross sliding (needs A > ~Z_b={Z_b})")
        psi_sat = math.asin(zt / A)

        def lag(t: float, y: NDArray[np.float64]) -> list[float]:
            psi = w * t
            return [(F_ss(A * w * math.cos(psi)) - y[0]) / tau,
                    y[0] * math.sin(psi) * w, y[0] * math.cos(psi) * w]

        F0 = F_s + sigma * A * w * math.cos(psi_sat)
        sol = solve_ivp(lag, (psi_sat / w, 0.5 * math.pi / w), [F0, 0.0, 0.0], method="Radau",
                        rtol=1e-12, atol=1e-14)
        Fend, Is, Ic = (float(v) for v in sol.y[:, -1])
        done = abs(-Fend - Fr) < 1e-14
        Fr = -Fend
        if done:
            break
    zr, zt = -A, -A + Z_b * abs(F_s - Fr) / F_s

    def pre(psi: float) -> float:
        x, v = A * math.sin(psi), A * w * math.cos(psi)
        return Fr + (F_s - Fr) * math.sin((x - zr) / (zt - zr) * math.pi / 2) + sigma * v

    Ps = quad(lambda s: pre(s) * math.sin(s), -math.pi / 2, psi_sat, epsabs=1e-14, limit=200)[0]
    Pc = quad(lambda s: pre(s) * math.cos(s), -math.pi / 2, psi_sat, epsabs=1e-14, limit=200)[0]
    return complex(Ps + Is, Pc + Ic) * (2.0 / math.pi) / A


def audit_rows(amplitudes: Sequence[float] = (0.0787, 0.093),
               omegas: Sequence[float] = (2.35, 0.3927),
               params: dict[str, float] | None = None) -> list[AuditRow]:
    """The audit numbers: eq. 23 as printed vs the correct DF, at each (A, w) pair.

    Parameters
    ----------
    amplitudes, omegas
        Paired values (default: the paper's predicted and simulated cycles).
    params
        Model parameters (default :data:`PAPER_PARAMS`).
    """
    p = dict(PAPER_PARAMS if params is None else params)
    if len(amplitudes) != len(omegas):
        raise ValueError(f"amplitudes and omegas must pair up, got {len(amplitudes)} and "
                         f"{len(omegas)}")
    rows = []
    numer = numerical(np.asarray(amplitudes), np.asarray(omegas), rtol=1e-7, **p)
    for (A, w), nn in zip(zip(amplitudes, omegas, strict=True), numer, strict=True):
        pb1 = float(eq21_printed(A, F_s=p["F_s"], Z_b=p["Z_b"]))
        pa1 = float(eq19_printed(A, F_s=p["F_s"], Z_b=p["Z_b"]))
        pn = complex(eq23_printed(A, F_s=p["F_s"], Z_b=p["Z_b"]))
        ideal = complex(closed_form(A, F_s=p["F_s"], Z_b=p["Z_b"]))
        model = complex(closed_form(A, w, F_s=p["F_s"], F_c=p["F_c"], Z_b=p["Z_b"],
                                    v_s=p["v_s"], sigma=p["sigma"]))
        rows.append(AuditRow(
            amplitude=A, omega=w, printed_b1=pb1, printed_a1=pa1, printed_N=pn, ideal_N=ideal,
            model_N=model, numerical_N=complex(nn),
            ratio_imag_printed_to_ideal=pn.imag / ideal.imag,
            ratio_real_printed_to_ideal=pn.real / ideal.real,
            relative_error_printed_vs_model=abs(pn - model) / abs(model),
        ))
    return rows


def required_N(omega: float = 2.35, gains: dict[str, float] | None = None) -> complex:
    """``N = -1/G_x(jw)`` that a cycle at ``w`` would need in the paper's loop."""
    from lc_monitor.loop import pid_loop

    g = dict(PAPER_GAINS if gains is None else gains)
    G = pid_loop(g["m"], g["p"], g["i"], g["d"], input="position")
    return complex(-1.0 / G(omega))


def audit_text(rows: Sequence[AuditRow] | None = None) -> str:
    """Plain-text audit paragraphs with the numbers (for the HTML report)."""
    rows = list(audit_rows() if rows is None else rows)
    nreq = required_N(PAPER_NUMBERS["predicted_omega"])
    from lc_monitor.loop import pid_loop

    gx = complex(pid_loop(1.0, 3.0, 4.0, 6.0)(PAPER_NUMBERS["predicted_omega"]))
    lines = [
        "Dimensional check: eq. 21 b1 = 4 F_s Z_b/(A pi) is a force, but eq. 19 "
        "a1 = (4 F_s/(A pi)) X is in N/m, so eq. 23 Im N = 4 F_s X/(A^2 pi) is in N/m^2: "
        "an extra factor 1/A. The correct leading term is a1 = 4 F_s/pi (Coulomb), "
        "Im N = 4 F_s/(pi A).",
        "Order of b1: the pre-slide branch after each reversal spans u_s = acos(1 - 2 Z_b/A) "
        "~ 2 sqrt(Z_b/A) of phase, so b1 = O(F_s sqrt(Z_b/A)), not O(F_s Z_b/A) as eq. 21.",
        "Saturation point: eq. 17 saturates at |e| = Z_b, but the model's own 2 Z_b branch "
        "(eq. 12) saturates at e = A - 2 Z_b after a reversal from saturation.",
        "Sign: the printed X turns negative near A = 2 Z_b (a1 < 0, an energy source).",
        f"Loop: G_x(j{PAPER_NUMBERS['predicted_omega']}) = {gx.real:.4g}{gx.imag:+.4g}j lies in "
        f"the lower-left quadrant; a cycle there needs N = -1/G = {nreq.real:.4g}"
        f"{nreq.imag:+.4g}j with Im N < 0, i.e. an element that generates energy. No passive "
        "friction element gives w = 2.35 rad/s in this loop.",
    ]
    for r in rows:
        lines.append(
            f"A = {r.amplitude:g} m, w = {r.omega:g} rad/s: printed N = {r.printed_N.real:.4g}"
            f"{r.printed_N.imag:+.4g}j; correct (F_c = F_s, sigma = 0) N = {r.ideal_N.real:.4g}"
            f"{r.ideal_N.imag:+.4g}j (printed Im is {r.ratio_imag_printed_to_ideal:.3g}x, "
            f"Re {r.ratio_real_printed_to_ideal:.3g}x); with the paper's F_c, v_s, sigma "
            f"(tau = 0) N = {r.model_N.real:.4g}{r.model_N.imag:+.4g}j, numerical "
            f"(tau = {PAPER_PARAMS['tau']}) N = {r.numerical_N.real:.4g}"
            f"{r.numerical_N.imag:+.4g}j; printed vs model: "
            f"{100 * r.relative_error_printed_vs_model:.3g}% off.")
    return "\n".join(lines)
