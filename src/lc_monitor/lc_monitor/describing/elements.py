"""Steppable elements: the textbook nonlinearities with the friction models' stepping interface.

Every element here, and every :class:`friction_plant.models.FrictionModel`, has the same stepping
interface (:class:`Steppable`): ``initial_state(batch)``, ``step(state, x, v, dt) -> output`` over
a leading batch axis. Textbook elements read ``x`` (their input, whatever it is physically);
friction elements read what their law needs (Coulomb and viscous read ``v``).
:func:`make_element` builds them by name from the registry of analytic describing functions and
default parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
from lc_monitor.describing.checks import Input, check_input, check_positive

__all__ = [
    "ELEMENT_NAMES",
    "Element",
    "Steppable",
    "make_element",
]


class Steppable(Protocol):
    """What :func:`~lc_monitor.describing.numerical_df` needs: the FrictionModel stepping
    contract."""

    def initial_state(self, batch: int | None = None) -> NDArray[np.float64]: ...

    def step(
        self, state: NDArray[np.float64], x: NDArray[np.float64], v: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]: ...


@dataclass
class Element:
    """A textbook nonlinearity with the FrictionModel stepping interface.

    Attributes
    ----------
    name
        Element name (a key of :data:`ELEMENT_NAMES`).
    params
        Its parameters, defaults filled in.
    reads
        ``"x"`` or ``"v"``: the argument of ``step`` the element responds to.
    """

    name: str
    params: Mapping[str, float]
    reads: Literal["x", "v"] = "x"
    n_state: int = 0
    rate_independent: bool = True
    breakaway_force: float = 0.0
    _analytic: Any = field(default=None, repr=False)

    def initial_state(self, batch: int | None = None) -> NDArray[np.float64]:
        """Zero state, ``(n_state,)`` or ``(batch, n_state)``; the relay starts at ``-M``."""
        shape = (self.n_state,) if batch is None else (batch, self.n_state)
        s = np.zeros(shape)
        if self.name == "relay_hysteresis":
            s[..., 0] = -1.0
        return s

    def output(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Static map for memoryless elements (``u`` = the input variable)."""
        p = self.params
        if self.name == "relay":
            return p["amplitude"] * np.sign(u)
        if self.name == "relay_dead_zone":
            return p["amplitude"] * np.sign(u) * (np.abs(u) > p["dead_zone"])
        if self.name == "saturation":
            return np.clip(p["slope"] * u, -p["limit"], p["limit"])
        if self.name == "dead_zone":
            w = p["width"]
            return p["slope"] * (u - np.clip(u, -w, w))
        if self.name == "coulomb":
            return p["F_c"] * np.sign(u)
        if self.name == "viscous":
            return p["c"] * u
        raise TypeError(f"element {self.name!r} has memory; use step()")

    def step(
        self, state: NDArray[np.float64], x: NDArray[np.float64], v: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]:
        """Advance ``state`` in place to input ``x`` (or ``v``) and return the output."""
        u = np.asarray(v if self.reads == "v" else x, dtype=float)
        p = self.params
        if self.name == "relay_hysteresis":
            s = state[:, 0]
            h = p["hysteresis"]
            s[u >= h] = 1.0
            s[u <= -h] = -1.0
            return p["amplitude"] * s.copy()
        if self.name == "backlash":
            c = state[:, 0]
            h = 0.5 * p["width"]
            np.copyto(c, np.clip(c, u - h, u + h))
            return c.copy()
        return self.output(u)

    def analytic(self, A: ArrayLike, omega: ArrayLike = 1.0, *, input: Input = "position"):
        """The analytic describing function, or ``None`` where there is none for this input.

        Textbook elements are defined for their own input (``input="position"``); Coulomb and
        viscous friction have one for both inputs.
        """
        p = dict(self.params)
        if self.name in ("coulomb", "viscous"):
            if self.name == "coulomb":
                return df_coulomb(A, p["F_c"], input=input)
            return df_viscous(A, p["c"], omega, input=input)
        if check_input(input) != "position":
            return None
        fn = _ANALYTIC[self.name]
        return np.broadcast_to(fn(A, **p), np.broadcast(np.asarray(A), np.asarray(omega)).shape)


_ANALYTIC: dict[str, Callable[..., NDArray[np.complex128]]] = {
    "relay": df_relay,
    "relay_hysteresis": df_relay_hysteresis,
    "relay_dead_zone": df_relay_dead_zone,
    "saturation": df_saturation,
    "dead_zone": df_dead_zone,
    "backlash": df_backlash,
}
_DEFAULTS: dict[str, dict[str, float]] = {
    "relay": {"amplitude": 1.0},
    "relay_hysteresis": {"amplitude": 1.0, "hysteresis": 0.1},
    "relay_dead_zone": {"amplitude": 1.0, "dead_zone": 0.1},
    "saturation": {"limit": 1.0, "slope": 1.0},
    "dead_zone": {"width": 0.1, "slope": 1.0},
    "backlash": {"width": 0.1},
    "coulomb": {"F_c": 1.0},
    "viscous": {"c": 1.0},
}
ELEMENT_NAMES: tuple[str, ...] = tuple(_DEFAULTS)


def make_element(name: str, **params: float) -> Element:
    """Build a textbook element by name.

    Parameters
    ----------
    name
        One of :data:`ELEMENT_NAMES`.
    **params
        Its parameters (see the ``df_*`` functions); missing ones take defaults.

    Returns
    -------
    Element

    Raises
    ------
    ValueError
        On an unknown name or parameter, or an invalid value.

    Examples
    --------
    >>> e = make_element("saturation", limit=1.0)
    >>> round(float(e.analytic(2.0).real), 6)
    0.608998
    """
    if name not in _DEFAULTS:
        raise ValueError(
            f"unknown nonlinearity {name!r}; expected one of {', '.join(ELEMENT_NAMES)}"
        )
    p = dict(_DEFAULTS[name])
    for key, val in params.items():
        if key not in p:
            raise ValueError(f"unknown parameter {key!r} for nonlinearity {name!r}; "
                             f"expected {', '.join(p)}")
        p[key] = float(val)
    allow_zero = {"F_c", "c"}
    for key, val in p.items():
        if key == "amplitude":
            if not math.isfinite(val):
                raise ValueError(f"amplitude must be finite, got amplitude={val!r}")
            continue
        check_positive(val, key, allow_zero=key in allow_zero)
    memory = name in ("relay_hysteresis", "backlash")
    reads: Literal["x", "v"] = "v" if name in ("coulomb", "viscous") else "x"
    bf = p.get("F_c", 0.0)
    return Element(name=name, params=p, reads=reads, n_state=1 if memory else 0,
                   rate_independent=name != "viscous", breakaway_force=bf)
