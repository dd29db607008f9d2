"""Analytic describing functions of the textbook elements and of Coulomb and viscous friction,
vectorised over the amplitude ``A`` (sign convention: :mod:`lc_monitor.describing`).

These are the independent truths the numerical routes (:mod:`lc_monitor.describing.numerical`)
are tested against.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lc_monitor.describing.checks import Input, check_amplitude, check_input, check_positive

__all__ = [
    "df_backlash",
    "df_coulomb",
    "df_dead_zone",
    "df_relay",
    "df_relay_dead_zone",
    "df_relay_hysteresis",
    "df_saturation",
    "df_viscous",
]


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
    a = check_amplitude(A)
    return (4.0 * amplitude / (np.pi * a)).astype(complex)


def df_relay_hysteresis(
    A: ArrayLike, amplitude: float = 1.0, hysteresis: float = 0.1
) -> NDArray[np.complex128]:
    """Relay ``±M`` switching up at ``x = +h`` and down at ``x = -h``.

    ``N = (4M/(pi A)) (sqrt(1 - h²/A²) - j h/A)`` for ``A > h``; ``0`` for ``A <= h`` (no switching:
    the output is a constant, whose fundamental is zero).
    """
    a = check_amplitude(A)
    h = check_positive(hysteresis, "hysteresis")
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
    a = check_amplitude(A)
    d = check_positive(dead_zone, "dead_zone")
    r = np.minimum(d / a, 1.0)
    return ((4.0 * amplitude / (np.pi * a)) * np.sqrt(1.0 - r * r)).astype(complex)


def df_saturation(A: ArrayLike, limit: float = 1.0, slope: float = 1.0) -> NDArray[np.complex128]:
    """Saturation ``y = clip(slope x, -limit, limit)``.

    ``N = slope (2/pi)(asin r + r sqrt(1 - r²))`` with ``r = (limit/slope)/A``; ``slope`` for
    ``r >= 1``.
    """
    a = check_amplitude(A)
    lim = check_positive(limit, "limit")
    k = check_positive(slope, "slope")
    return (k * _sat_fraction((lim / k) / a)).astype(complex)


def df_dead_zone(A: ArrayLike, width: float = 0.1, slope: float = 1.0) -> NDArray[np.complex128]:
    """Dead zone ``y = slope (x - delta sgn x)`` for ``|x| > delta``, else 0 (``delta = width``).

    ``N = slope (1 - (2/pi)(asin r + r sqrt(1 - r²)))``, ``r = delta/A``; 0 for ``A <= delta``.
    """
    a = check_amplitude(A)
    d = check_positive(width, "width")
    k = check_positive(slope, "slope")
    return (k * (1.0 - _sat_fraction(d / a))).astype(complex)


def df_backlash(A: ArrayLike, width: float = 0.1) -> NDArray[np.complex128]:
    """Backlash (play) of total width ``b``: the output follows the input at ``x ∓ b/2``.

    With ``h = b/2`` and ``A > h``, ``u1 = acos(1 - 2h/A)``:
    ``b1 = (2/pi)[(A - 2h) sin u1 + A (pi - u1)/2 - A sin(2 u1)/4]``, ``a1 = -(4h/pi)(1 - h/A)``
    (phase lag); 0 for ``A <= h``.
    """
    a = check_amplitude(A)
    h = 0.5 * check_positive(width, "width")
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
    a = check_amplitude(A)
    fc = check_positive(F_c, "F_c", allow_zero=True)
    n = 4.0 * fc / (np.pi * a)
    return (n * (1j if check_input(input) == "position" else 1.0)).astype(complex)


def df_viscous(
    A: ArrayLike, c: float = 1.0, omega: ArrayLike = 1.0, *, input: Input = "velocity"
) -> NDArray[np.complex128]:
    """Viscous friction ``F = c v``: ``N = c`` (velocity input), ``N = j c w`` (position input)."""
    a = check_amplitude(A)
    cc = check_positive(c, "c", allow_zero=True)
    w = check_amplitude(omega, "omega")
    if check_input(input) == "position":
        return np.broadcast_to(1j * cc * w, np.broadcast(a, w).shape).astype(complex)
    return np.full(np.broadcast(a, w).shape, cc, dtype=complex)
