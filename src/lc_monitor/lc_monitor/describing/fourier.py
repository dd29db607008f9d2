"""Odd harmonics 1, 3, 5 of a sampled waveform, accumulated node by node (compiled).

Shared by the routes of :func:`lc_monitor.describing.numerical_df` (the stepping engine
:mod:`~lc_monitor.describing.stepping`, the LuGre route :mod:`~lc_monitor.describing.lugre`, the
paper-model route :mod:`~lc_monitor.describing.paper`): each adds ``c * e^{-jn psi}`` for
n = 1, 3, 5 (:data:`HARMONICS`) at each quadrature node.
"""

from __future__ import annotations

from numba import njit

__all__ = ["HARMONICS", "harmonics"]

HARMONICS: tuple[int, ...] = (1, 3, 5)
"""The harmonics every route computes (:attr:`~lc_monitor.describing.DFResult.harmonics`)."""


@njit(cache=True, inline="always")
def harmonics(sn, cs, c, out):
    # out[2n] += c cos((2n+1) psi), out[2n+1] -= c sin((2n+1) psi) for n = 0, 1, 2, from sin and
    # cos of psi alone (multiple-angle identities: two trig calls per node instead of six).
    s2 = sn * sn
    c2 = cs * cs
    out[0] += c * cs
    out[1] -= c * sn
    out[2] += c * cs * (4.0 * c2 - 3.0)
    out[3] -= c * sn * (3.0 - 4.0 * s2)
    out[4] += c * cs * (16.0 * c2 * c2 - 20.0 * c2 + 5.0)
    out[5] -= c * sn * (16.0 * s2 * s2 - 20.0 * s2 + 5.0)
