"""Describing functions: analytic ones for the textbook elements and a numerical one for any
steppable element (the friction models included), with memory and rate dependence.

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
``Im N >= 0`` and ``-1/N = -conj(N)/|N|²`` lies in the closed upper half-plane: in the second
quadrant where ``Re N > 0`` (a positive in-phase stiffness), in the first where ``Re N < 0``
(LuGre has such points, e.g. ``A = 4.6 mm``, ``w = 30 rad/s`` for ``paper-lugre``). Driven in
velocity, ``∮F v dt = pi A b1 / w``, so ``Re N >= 0`` and ``-1/N`` lies in the closed left
half-plane. The loop is closed as ``F = N x`` (or ``N v``) with ``1 + G(jw) N(A, w) = 0``.

Modules
-------
:mod:`~lc_monitor.describing.analytic` (the analytic DFs), :mod:`~lc_monitor.describing.elements`
(steppable textbook elements, the registry, :func:`make_element`),
:mod:`~lc_monitor.describing.checks` (input and argument checks),
:mod:`~lc_monitor.describing.numerical` (:func:`numerical_df` and its route table),
the routes :mod:`~lc_monitor.describing.stepping`, :mod:`~lc_monitor.describing.lugre`,
:mod:`~lc_monitor.describing.paper`, and :mod:`~lc_monitor.describing.fourier` (the harmonics they
share).
"""

from __future__ import annotations

from lc_monitor.describing.analytic import (
    df_backlash,
    df_coulomb,
    df_dead_zone,
    df_relay,
    df_relay_dead_zone,
    df_relay_hysteresis,
    df_saturation,
    df_viscous,
)
from lc_monitor.describing.checks import INPUTS, Input, check_input
from lc_monitor.describing.elements import ELEMENT_NAMES, Element, Steppable, make_element
from lc_monitor.describing.fourier import HARMONICS
from lc_monitor.describing.numerical import METHODS, DFResult, numerical_df

__all__ = [
    "ELEMENT_NAMES",
    "HARMONICS",
    "INPUTS",
    "METHODS",
    "DFResult",
    "Element",
    "Input",
    "Steppable",
    "check_input",
    "df_backlash",
    "df_coulomb",
    "df_dead_zone",
    "df_relay",
    "df_relay_dead_zone",
    "df_relay_hysteresis",
    "df_saturation",
    "df_viscous",
    "make_element",
    "numerical_df",
]
