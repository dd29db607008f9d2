"""Describing functions: analytic ones for the textbook elements and a numerical one for any
steppable element (the friction models included), with memory and rate dependence.

The sign convention, the elements and the numerical routes are described in
:mod:`lc_monitor.describing.numerical`.
"""

from __future__ import annotations

from lc_monitor.describing.numerical import (
    ELEMENT_NAMES,
    HARMONICS,
    INPUTS,
    METHODS,
    DFResult,
    Element,
    Input,
    Steppable,
    check_input,
    df_backlash,
    df_coulomb,
    df_dead_zone,
    df_relay,
    df_relay_dead_zone,
    df_relay_hysteresis,
    df_saturation,
    df_viscous,
    make_element,
    numerical_df,
)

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
