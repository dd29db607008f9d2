"""Argument checks shared by the describing-function modules: the input variable, amplitudes
and positive parameters.

Kept apart from :mod:`~lc_monitor.describing.elements` because the analytic formulas
(:mod:`~lc_monitor.describing.analytic`) need them and the element registry needs the formulas.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["INPUTS", "Input", "check_amplitude", "check_input", "check_positive"]

Input = Literal["position", "velocity"]
INPUTS: tuple[str, ...] = ("position", "velocity")


def check_input(input: str) -> Input:
    """The input variable, checked.

    Parameters
    ----------
    input
        ``"position"`` or ``"velocity"``.

    Returns
    -------
    str
        ``input`` unchanged.

    Raises
    ------
    ValueError
        On any other value.
    """
    if input not in INPUTS:
        raise ValueError(f"input must be 'position' or 'velocity', got input={input!r}")
    return input  # type: ignore[return-value]


def check_amplitude(A: ArrayLike, name: str = "A") -> NDArray[np.float64]:
    """``A`` as a float array, every entry finite and > 0.

    Raises
    ------
    ValueError
        Naming the first bad entry.
    """
    a = np.asarray(A, dtype=float)
    bad = ~np.isfinite(a) | (a <= 0.0)
    if np.any(bad):
        raise ValueError(f"{name} must be finite and > 0, got {name}={a[bad].flat[0]!r}")
    return a


def check_positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """A finite parameter > 0 (``>= 0`` with ``allow_zero``), as a float.

    Raises
    ------
    ValueError
        Otherwise.
    """
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {rel}, got {name}={value!r}")
    return v
