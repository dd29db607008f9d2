"""Friction models with validated, immutable parameters and one batch stepping interface.

Every model is a :class:`FrictionModel` whose friction law is one compiled scalar kernel in
:mod:`friction_plant.kernels`; :meth:`FrictionModel.step` runs that kernel over a leading batch
axis and :class:`friction_plant.plant.Plant` runs the same kernel in its substep loop.

Conventions (SI): positions in m, velocities in m/s, forces in N, stiffness in N/m, viscous
coefficients in N·s/m. The friction force opposes motion: positive for positive velocity.

``step(state, x, v, dt)`` advances ``state`` over ``dt`` for a motion that *ends* at position
``x`` with velocity ``v`` held over the step, and returns the friction force averaged over the step
(so ``force * dx`` is the friction work of the step). Velocity-driven models (LuGre, GMS and the
static maps) use ``v``; displacement-driven hysteresis (Dahl, and the paper model in pre-slide)
uses the change of ``x`` since the previous call; the paper model's gross sliding uses ``|v|``.

Static (set-valued) models, ``coulomb``, ``stribeck`` and ``karnopp``, cannot know the force they
hold at rest without the applied force: the motion-driven ``step`` returns ``0`` at ``v == 0`` (and
``karnopp`` inside its stick band ``|v| < Dv``), the minimum-norm element of the stick set. The
plant resolves sticking exactly with the applied force instead.

Example
-------
>>> import numpy as np
>>> m = make_model("lugre")
>>> s = m.initial_state(batch=3)
>>> f = m.step(s, np.zeros(3), np.full(3, 0.1), 1e-3)
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from friction_plant import kernels

__all__ = [
    "MODEL_NAMES",
    "CoulombFriction",
    "DahlFriction",
    "FrictionModel",
    "GmsFriction",
    "KarnoppFriction",
    "LuGreFriction",
    "PaperFriction",
    "StribeckFriction",
    "check_finite",
    "make_model",
    "warm_up",
]


def check_finite(name: str, value: float) -> float:
    """``value`` as a finite float; ValueError naming ``name`` and the value otherwise.

    Only real numbers are numbers: a ``bool``, a string (even ``"1.5"``), a list or a map is
    refused before any arithmetic, as is an integer too large for a float.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {name}={_show(value)}")
    try:
        f = float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got {name}={_show(value)}") from None
    if not math.isfinite(f):
        raise ValueError(f"{name} must be finite, got {name}={value!r}")
    return f


def _did_you_mean(word: Any, choices: Any) -> str:
    """``"did you mean X? "`` for the closest name, or ``""`` (before a list of known names)."""
    close = difflib.get_close_matches(word, list(choices), n=1) if isinstance(word, str) else []
    return f"did you mean {close[0]}? " if close else ""


def _show(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (one-line messages)."""
    if isinstance(value, int) and value.bit_length() > 1000:  # repr fails past 4300 digits
        return f"<integer of {value.bit_length()} bits>"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _nonneg(params: Mapping[str, float], *names: str) -> None:
    for n in names:
        if params[n] < 0.0:
            raise ValueError(f"{n} must be >= 0, got {n}={params[n]!r}")


def _positive(params: Mapping[str, float], *names: str) -> None:
    for n in names:
        if params[n] <= 0.0:
            raise ValueError(f"{n} must be > 0, got {n}={params[n]!r}")


def _fc_le_fs(params: Mapping[str, float]) -> None:
    if params["F_c"] > params["F_s"]:
        raise ValueError(
            f"F_c must be <= F_s, got F_c={params['F_c']!r}, F_s={params['F_s']!r}"
        )


class FrictionModel:
    """Base class of all friction models: immutable parameters, internal state, batch stepping.

    Parameters
    ----------
    **params : float
        Model parameters by name (see each subclass); omitted ones take their defaults.

    Raises
    ------
    ValueError
        On an unknown parameter name, a non-finite value, or a value out of range (the message
        names the parameter and the value).

    Attributes
    ----------
    name : str
        Model name, one of :data:`MODEL_NAMES`.
    params : Mapping[str, float]
        The full parameter set, defaults filled in (read-only).
    n_state : int
        Internal state size per element.
    rate_independent : bool
        True if the describing function depends on the amplitude only.
    breakaway_force : float
        The largest force the model holds at rest, N.
    """

    name: ClassVar[str] = ""
    kind: ClassVar[int] = -1
    DEFAULTS: ClassVar[dict[str, float]] = {}

    __slots__ = ("_frozen", "_packed", "breakaway_force", "n_state", "params", "rate_independent")
    params: Mapping[str, float]
    n_state: int
    rate_independent: bool
    breakaway_force: float
    _packed: NDArray[np.float64]
    _frozen: bool

    def __init__(self, **params: float) -> None:
        unknown = sorted(set(params) - set(self.DEFAULTS) - set(self._extra_names(params)))
        if unknown:
            known = ", ".join(sorted(self.DEFAULTS))
            hint = _did_you_mean(unknown[0], sorted(self.DEFAULTS))
            raise ValueError(
                f"unknown parameter {unknown[0]!r} for friction model {self.name!r} "
                f"({hint}known: {known})"
            )
        full: dict[str, float] = {}
        for key, default in self.DEFAULTS.items():
            full[key] = check_finite(key, params.get(key, default))
        for key in self._extra_names(params):
            if key in params:
                full[key] = check_finite(key, params[key])
        self._validate(full)
        full = self._complete(full)
        object.__setattr__(self, "params", MappingProxyType(full))
        packed = np.ascontiguousarray(self._pack(full), dtype=np.float64)
        packed.setflags(write=False)
        object.__setattr__(self, "_packed", packed)
        object.__setattr__(self, "n_state", self._n_state(full))
        object.__setattr__(self, "rate_independent", self._rate_independent(full))
        object.__setattr__(self, "breakaway_force", self._breakaway(full))
        object.__setattr__(self, "_frozen", True)

    # subclass hooks ---------------------------------------------------------------------------
    def _extra_names(self, params: Mapping[str, Any]) -> tuple[str, ...]:
        return ()

    def _validate(self, p: dict[str, float]) -> None:
        raise NotImplementedError

    def _complete(self, p: dict[str, float]) -> dict[str, float]:
        return p

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        raise NotImplementedError

    def _n_state(self, p: Mapping[str, float]) -> int:
        return 0

    def _rate_independent(self, p: Mapping[str, float]) -> bool:
        return False

    def _breakaway(self, p: Mapping[str, float]) -> float:
        return p["F_s"]

    def _init_row(self, row: NDArray[np.float64], x0: float) -> None:
        """Fill one state row for a virgin element at position ``x0``."""

    @property
    def rest_stiffness(self) -> float:
        """Stiffness of the contact at rest (small displacement), N/m; 0 for static maps."""
        p = self.params
        if self.name == "paper":
            return math.pi * p["F_s"] / (2.0 * p["Z_b"])
        return float(p.get("sigma0", 0.0))

    @property
    def rest_damping(self) -> float:
        """Velocity coefficient of the force at rest (damping), N·s/m."""
        p = self.params
        return float(p.get("sigma", 0.0) + p.get("sigma1", 0.0) + p.get("sigma2", 0.0))

    # public API ---------------------------------------------------------------------------------
    def __setattr__(self, key: str, value: object) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"make_model({self.name!r}, {args})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FrictionModel) and (self.name, dict(self.params)) == (
            other.name,
            dict(other.params),
        )

    def __hash__(self) -> int:
        return hash((self.name, tuple(sorted(self.params.items()))))

    @property
    def kernel_params(self) -> NDArray[np.float64]:
        """Packed parameter vector for :mod:`friction_plant.kernels` (read-only)."""
        return self._packed

    def initial_state(self, batch: int | None = None, x0: float = 0.0) -> NDArray[np.float64]:
        """Return a virgin state: shape ``(n_state,)``, or ``(batch, n_state)``.

        Parameters
        ----------
        batch : int, optional
            Number of independent elements; ``None`` for a single 1-D state.
        x0 : float
            Initial position, m (the reference of displacement-driven models).

        Returns
        -------
        numpy.ndarray
            The state, zero bristle deflection / force, no memory.
        """
        if batch is not None and (int(batch) != batch or batch < 0):
            raise ValueError(f"batch must be a non-negative integer, got batch={batch!r}")
        x0 = check_finite("x0", x0)
        rows = 1 if batch is None else int(batch)
        s = np.zeros((rows, self.n_state))
        for r in range(rows):
            self._init_row(s[r], x0)
        return s[0] if batch is None else s

    def step(
        self, state: NDArray[np.float64], x: ArrayLike, v: ArrayLike, dt: ArrayLike
    ) -> NDArray[np.float64]:
        """Advance ``state`` in place over ``dt``; return the mean friction force over the step.

        Parameters
        ----------
        state : numpy.ndarray
            ``(batch, n_state)`` float64, C-contiguous (or ``(n_state,)`` for one element);
            modified in place.
        x : array_like
            Position at the end of the step, m, shape ``(batch,)`` or scalar.
        v : array_like
            Velocity held over the step, m/s, shape ``(batch,)`` or scalar.
        dt : array_like
            Step length, s (scalar or per element), ``>= 0``.

        Returns
        -------
        numpy.ndarray
            Friction force, N, shape ``(batch,)`` (or a 0-d array for a 1-D state).

        Raises
        ------
        ValueError
            If the shapes do not match or the state is not a writable C-contiguous float64 array.
        """
        single = state.ndim == 1
        S = state[None, :] if single else state
        if S.ndim != 2 or S.shape[1] != self.n_state:
            raise ValueError(
                f"state must have shape (batch, {self.n_state}), got state.shape={state.shape}"
            )
        if S.dtype != np.float64 or not S.flags.c_contiguous or not S.flags.writeable:
            raise ValueError("state must be a writable C-contiguous float64 array")
        B = S.shape[0]
        X = np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (B,)))
        V = np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=np.float64), (B,)))
        DT = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64), (B,)))
        out = np.empty(B)
        kernels.batch_step(self.kind, self._packed, S, X, V, DT, out)
        return out.reshape(()) if single else out

    def drive(
        self, state: NDArray[np.float64], x: ArrayLike, v: ArrayLike, dt: ArrayLike
    ) -> NDArray[np.float64]:
        """Step one element along a path in time, in one compiled loop.

        Equivalent to ``[self.step(state, x[k], v[k], dt[k]) for k in range(len(x))]``.

        Parameters
        ----------
        state : numpy.ndarray
            ``(n_state,)`` float64, C-contiguous; modified in place.
        x, v : array_like
            Positions at the end of each step (m) and velocities held over each step (m/s),
            shape ``(n,)``.
        dt : array_like
            Step lengths, s, scalar or ``(n,)``.

        Returns
        -------
        numpy.ndarray
            Mean friction force of each step, N, shape ``(n,)``.

        Raises
        ------
        ValueError
            If the state is not a writable C-contiguous ``(n_state,)`` float64 array.
        """
        if (
            state.ndim != 1 or state.shape[0] != self.n_state or state.dtype != np.float64
            or not state.flags.c_contiguous or not state.flags.writeable
        ):
            raise ValueError(
                f"state must be a writable float64 array of shape ({self.n_state},), "
                f"got state.shape={state.shape}"
            )
        X = np.ascontiguousarray(np.asarray(x, dtype=np.float64).ravel())
        n = X.shape[0]
        V = np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)))
        DT = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64), (n,)))
        out = np.empty(n)
        kernels.path_step(self.kind, self._packed, state, X, V, DT, out)
        return out

    def steady_state_force(self, v: ArrayLike) -> NDArray[np.float64]:
        """Sliding friction at constant velocity ``v`` (the Stribeck/Coulomb curve), N.

        Parameters
        ----------
        v : array_like
            Velocity, m/s.

        Returns
        -------
        numpy.ndarray
            Force, same shape as ``v``; 0 at ``v == 0``.
        """
        v = np.asarray(v, dtype=np.float64)
        return self._steady(v)

    def potential_energy(self, state: NDArray[np.float64]) -> float:
        """Elastic energy stored in one element's state (bristles), J; 0 where none is defined."""
        return float(kernels.friction_potential(self.kind, self._packed, state))

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        raise NotImplementedError


def _stribeck(v: NDArray[np.float64], p: Mapping[str, float], delta: float) -> NDArray[np.float64]:
    mag = p["F_c"] + (p["F_s"] - p["F_c"]) * np.exp(-((np.abs(v) / p["v_s"]) ** delta))
    return np.sign(v) * mag


class CoulombFriction(FrictionModel):
    """Coulomb + viscous friction ``F = F_c sgn(v) + sigma v``.

    Parameters: ``F_c`` (Coulomb level, N, >= 0, default 1), ``sigma`` (viscous coefficient,
    N·s/m, >= 0, default 0). Breakaway force ``F_c``. Set-valued at ``v = 0`` (see module notes).
    """

    name = "coulomb"
    kind = kernels.COULOMB
    DEFAULTS: ClassVar[dict[str, float]] = {"F_c": 1.0, "sigma": 0.0}
    __slots__ = ()

    def _validate(self, p: dict[str, float]) -> None:
        _nonneg(p, "F_c", "sigma")

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        return [p["F_c"], p["sigma"]]

    def _rate_independent(self, p: Mapping[str, float]) -> bool:
        return p["sigma"] == 0.0

    def _breakaway(self, p: Mapping[str, float]) -> float:
        return p["F_c"]

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.params["F_c"] * np.sign(v) + self.params["sigma"] * v


class StribeckFriction(FrictionModel):
    """Static Stribeck map ``F = sgn(v) (F_c + (F_s - F_c) exp(-(|v|/v_s)^delta)) + sigma v``.

    Parameters: ``F_c`` (N, >= 0, default 1), ``F_s`` (stiction, N, >= F_c, default 1.5),
    ``v_s`` (Stribeck velocity, m/s, > 0, default 0.001), ``delta`` (exponent, > 0, default 2),
    ``sigma`` (viscous, N·s/m, >= 0, default 0). Breakaway force ``F_s``.
    """

    name = "stribeck"
    kind = kernels.STRIBECK
    DEFAULTS: ClassVar[dict[str, float]] = {
        "F_c": 1.0, "F_s": 1.5, "v_s": 0.001, "delta": 2.0, "sigma": 0.0
    }
    __slots__ = ()

    def _validate(self, p: dict[str, float]) -> None:
        _nonneg(p, "F_c", "F_s", "sigma")
        _positive(p, "v_s", "delta")
        _fc_le_fs(p)

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        return [p["F_c"], p["F_s"], p["v_s"], p["delta"], p["sigma"]]

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return _stribeck(v, self.params, self.params["delta"]) + self.params["sigma"] * v


class KarnoppFriction(StribeckFriction):
    """Karnopp model: the Stribeck map outside a stick band ``|v| < Dv``, stiction inside it.

    Parameters as :class:`StribeckFriction` plus ``Dv`` (half-width of the stick band, m/s, > 0,
    default 1e-4). In the plant, a mass decelerating into the band while ``|applied| <= F_s``
    sticks (``v`` set to 0, its remaining kinetic energy counted as dissipated); a stuck mass
    breaks away when ``|applied| > F_s`` and feels ``F_s`` until it leaves the band. The
    motion-driven ``step`` returns 0 inside the band.
    """

    name = "karnopp"
    kind = kernels.KARNOPP
    DEFAULTS: ClassVar[dict[str, float]] = {**StribeckFriction.DEFAULTS, "Dv": 1e-4}
    __slots__ = ()

    def _validate(self, p: dict[str, float]) -> None:
        super()._validate(p)
        _positive(p, "Dv")

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        return [*super()._pack(p), p["Dv"]]

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        f = super()._steady(v)
        return np.where(np.abs(v) < self.params["Dv"], 0.0, f)


class DahlFriction(FrictionModel):
    """Dahl model ``dF/dx = sigma0 |1 - F sgn(v)/F_c|^exponent sgn(1 - F sgn(v)/F_c)``.

    Parameters: ``sigma0`` (rest stiffness, N/m, > 0, default 1e5), ``F_c`` (Coulomb level, N,
    > 0, default 1), ``exponent`` (shape, > 0, default 1). Rate independent; the state
    ``[x_prev, F]`` is advanced exactly in displacement. Stored energy ``F^2/(2 sigma0)``.
    """

    name = "dahl"
    kind = kernels.DAHL
    DEFAULTS: ClassVar[dict[str, float]] = {"sigma0": 1e5, "F_c": 1.0, "exponent": 1.0}
    __slots__ = ()

    def _validate(self, p: dict[str, float]) -> None:
        _positive(p, "sigma0", "F_c", "exponent")

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        return [p["sigma0"], p["F_c"], p["exponent"]]

    def _n_state(self, p: Mapping[str, float]) -> int:
        return 2

    def _rate_independent(self, p: Mapping[str, float]) -> bool:
        return True

    def _breakaway(self, p: Mapping[str, float]) -> float:
        return p["F_c"]

    def _init_row(self, row: NDArray[np.float64], x0: float) -> None:
        row[0] = x0

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.params["F_c"] * np.sign(v)


class LuGreFriction(FrictionModel):
    """LuGre model (Canudas de Wit et al. 1995).

    ``dz/dt = v - sigma0 |v| z / g(v)``, ``F = sigma0 z + sigma1 dz/dt + sigma2 v``,
    ``g(v) = F_c + (F_s - F_c) exp(-(|v|/v_s)^delta)``.

    Parameters: ``sigma0`` (bristle stiffness, N/m, > 0, default 1e5), ``sigma1`` (bristle
    damping, N·s/m, >= 0, default sqrt(1e5)), ``sigma2`` (viscous, N·s/m, >= 0, default 0.4),
    ``F_c`` (N, > 0, default 1), ``F_s`` (N, >= F_c, default 1.5), ``v_s`` (m/s, > 0, default
    0.001), ``delta`` (Stribeck exponent, > 0, default 2). State ``[z]`` (m), updated exactly for
    the velocity held over a step. Stored energy ``sigma0 z^2 / 2``.
    """

    name = "lugre"
    kind = kernels.LUGRE
    DEFAULTS: ClassVar[dict[str, float]] = {
        "sigma0": 1e5,
        "sigma1": math.sqrt(1e5),
        "sigma2": 0.4,
        "F_c": 1.0,
        "F_s": 1.5,
        "v_s": 0.001,
        "delta": 2.0,
    }
    __slots__ = ()

    def _validate(self, p: dict[str, float]) -> None:
        _positive(p, "sigma0", "F_c", "v_s", "delta")
        _nonneg(p, "sigma1", "sigma2", "F_s")
        _fc_le_fs(p)

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        return [p[k] for k in ("sigma0", "sigma1", "sigma2", "F_c", "F_s", "v_s", "delta")]

    def _n_state(self, p: Mapping[str, float]) -> int:
        return 1

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return _stribeck(v, self.params, self.params["delta"]) + self.params["sigma2"] * v


class GmsFriction(FrictionModel):
    """Generalized Maxwell-slip model (Al-Bender, Lampaert, Swevers 2005), ``N`` elements.

    Element ``i`` (stiffness ``k_i``, fraction ``alpha_i``) sticks, ``dF_i/dt = k_i v``, while
    ``sgn(v) F_i < alpha_i s(v)``; it slips once it reaches that limit, attracted to it as
    ``dF_i/dt = C (sgn(v) alpha_i s(v) - F_i)``. ``s(v)`` is the Stribeck curve with ``F_c, F_s,
    v_s, delta``; ``F = sum (F_i + sigma1_i dz_i/dt) + sigma2 v`` with ``z_i = F_i / k_i`` and
    ``sigma1_i = sigma1 k_i / sigma0`` (micro-damping shared in proportion to stiffness, as LuGre's
    sigma1; without it the undamped pre-slide ringing drives the velocity up the Stribeck slope and
    the mass breaks away below F_s). Element updates are exact for a held velocity.

    Parameters: ``N`` (number of elements, integer 1..64, default 4), ``sigma0`` (total rest
    stiffness sum k_i, N/m, > 0, default 1e5), ``F_c``, ``F_s``, ``v_s``, ``delta`` (as LuGre),
    ``sigma1`` (total micro-damping, N·s/m, >= 0, default sqrt(1e5)), ``sigma2`` (viscous,
    N·s/m, >= 0, default 0.4), ``C`` (attraction rate, 1/s, > 0, default
    1e4), optional ``k_0 .. k_{N-1}`` (N/m, > 0) and ``alpha_0 .. alpha_{N-1}`` (> 0, summing to
    1). Default distribution: ``alpha_i = 1/N`` and ``k_i`` proportional to ``N - i`` (scaled to
    ``sigma0``), so the elements yield one after another. Given ``k_i`` override ``sigma0``.
    Stored energy ``sum F_i^2 / (2 k_i)``.
    """

    name = "gms"
    kind = kernels.GMS
    DEFAULTS: ClassVar[dict[str, float]] = {
        "N": 4.0,
        "sigma0": 1e5,
        "F_c": 1.0,
        "F_s": 1.5,
        "v_s": 0.001,
        "delta": 2.0,
        "sigma1": math.sqrt(1e5),
        "sigma2": 0.4,
        "C": 1e4,
    }
    __slots__ = ()

    def _count(self, params: Mapping[str, Any]) -> int:
        n = check_finite("N", params.get("N", self.DEFAULTS["N"]))
        if not (n == int(n) and 1 <= n <= 64):
            raise ValueError(f"N must be an integer in 1..64, got N={n!r}")
        return int(n)

    def _extra_names(self, params: Mapping[str, Any]) -> tuple[str, ...]:
        n = self._count(params)
        return tuple(f"k_{i}" for i in range(n)) + tuple(f"alpha_{i}" for i in range(n))

    def _validate(self, p: dict[str, float]) -> None:
        _positive(p, "sigma0", "F_c", "v_s", "delta", "C")
        _nonneg(p, "sigma1", "sigma2", "F_s")
        _fc_le_fs(p)
        for key, val in p.items():
            if key.startswith(("k_", "alpha_")) and val <= 0.0:
                raise ValueError(f"{key} must be > 0, got {key}={val!r}")

    def _complete(self, p: dict[str, float]) -> dict[str, float]:
        n = int(p["N"])
        have_k = [f"k_{i}" in p for i in range(n)]
        have_a = [f"alpha_{i}" in p for i in range(n)]
        if any(have_k) and not all(have_k):
            raise ValueError(f"give all of k_0..k_{n - 1} or none, got k={have_k!r}")
        if any(have_a) and not all(have_a):
            raise ValueError(f"give all of alpha_0..alpha_{n - 1} or none, got alpha={have_a!r}")
        if not all(have_k):
            w = [float(n - i) for i in range(n)]
            for i in range(n):
                p[f"k_{i}"] = p["sigma0"] * w[i] / sum(w)
        else:
            p["sigma0"] = sum(p[f"k_{i}"] for i in range(n))
        if not all(have_a):
            for i in range(n):
                p[f"alpha_{i}"] = 1.0 / n
        total = sum(p[f"alpha_{i}"] for i in range(n))
        if abs(total - 1.0) > 1e-9:
            raise ValueError(f"alpha_i must sum to 1, got sum(alpha)={total!r}")
        return p

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        n = int(p["N"])
        head = [p[k] for k in ("N", "F_c", "F_s", "v_s", "delta", "sigma2", "C")]
        head.append(p["sigma1"] / p["sigma0"])
        return head + [p[f"k_{i}"] for i in range(n)] + [p[f"alpha_{i}"] for i in range(n)]

    def _n_state(self, p: Mapping[str, float]) -> int:
        return int(p["N"])

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return _stribeck(v, self.params, self.params["delta"]) + self.params["sigma2"] * v


class PaperFriction(FrictionModel):
    """The paper's hysteretic model, exactly as defined in docs/ARCHITECTURE.md.

    Pre-slide (``z = x``): branches ``F = F_r + (F_t - F_r) sin((z - z_r)/(z_t - z_r) pi/2)``
    from the last reversal point ``(z_r, F_r)`` to a target ``(z_t, F_t)``: the reversal point
    that opened the current inner loop, or for the outermost branch the saturation point
    ``(z_r + s Z_b |s F_s - F_r| / F_s, s F_s)`` (``s`` the direction of motion). Initial stiffness
    ``pi F_s / (2 Z_b)`` on every outer branch. Wiping-out: a branch reaching its target pops both
    points and the force continues on the interrupted branch exactly. The bottom of the memory
    stack is the origin of the outermost branch: the virgin point (x0, 0), or where motion
    reversed in gross sliding. The virgin point is not a reversal point: the branch from the
    first reversal on the virgin curve is outermost (it heads for saturation), and an inner loop
    closing on the virgin curve continues on the virgin curve exactly. A reversal point from
    sliding is one: an inner branch that returns to it continues as the outermost branch from it
    in the current direction (heading for saturation). In pre-slide the
    force is ``F_branch(z) + sigma v``. Reaching ``s F_s`` on the outermost branch starts gross
    sliding: ``tau dF/dt = F_ss(v) - F``, ``F_ss(v) = sgn(v) (F_c + (F_s - F_c)
    exp(-(v/v_s)^2))``, the lag starting from the total force at saturation (F is continuous);
    a reversal in sliding opens a new outermost branch from the current ``(x, F)``.

    Parameters
    ----------
    F_s : float
        Stiction (saturation) force, N, > 0. Default 1.
    F_c : float
        Coulomb force, N, ``0 <= F_c <= F_s``. Default 0.6.
    Z_b : float
        Breakaway displacement, m, > 0. Default 0.001.
    v_s : float
        Stribeck velocity, m/s, > 0. Default 0.01.
    sigma : float
        Pre-slide damping, N·s/m, >= 0. Default 100. The paper leaves its sigma undefined; the
        team's chosen meaning (docs/ARCHITECTURE.md) is the micro-damping of the pre-slide
        contact, the analogue of LuGre's sigma1: ``sigma v`` is added to the branch force in
        pre-slide and absent in gross sliding. With the defaults the stuck mode (stiffness
        ``pi F_s / (2 Z_b)``, m = 1 kg) has a damping ratio of about 1.26.
    tau : float
        Frictional-lag time constant in gross sliding, s, >= 0 (0 = no lag). Default 0.002.
    max_depth : int
        Size of the reversal-point stack, integer >= 4. Default 64. When it is full, the two
        innermost points are forgotten at the next reversal.

    Notes
    -----
    State ``[x_prev, F, mode, dir, n, (z_r, F_r) * max_depth]``, mode 0 pre-slide, 1 gross
    sliding, 2 pre-slide with the virgin point at the bottom of the stack. The step
    returns the trapezoidal mean of the force over the step in pre-slide and the exact mean of
    the lag in sliding. No stored energy is defined (all friction work is counted as absorbed).
    """

    name = "paper"
    kind = kernels.PAPER
    DEFAULTS: ClassVar[dict[str, float]] = {
        "F_s": 1.0,
        "F_c": 0.6,
        "Z_b": 0.001,
        "v_s": 0.01,
        "sigma": 100.0,
        "tau": 0.002,
        "max_depth": 64.0,
    }
    __slots__ = ()

    def _validate(self, p: dict[str, float]) -> None:
        _positive(p, "F_s", "Z_b", "v_s")
        _nonneg(p, "F_c", "sigma", "tau")
        _fc_le_fs(p)
        d = p["max_depth"]
        if d != int(d) or d < 4 or d > 100000:
            raise ValueError(f"max_depth must be an integer in 4..100000, got max_depth={d!r}")

    def _pack(self, p: Mapping[str, float]) -> list[float]:
        return [p[k] for k in ("F_s", "F_c", "Z_b", "v_s", "sigma", "tau", "max_depth")]

    def _n_state(self, p: Mapping[str, float]) -> int:
        return kernels.PAPER_HEADER + 2 * int(p["max_depth"])

    def _init_row(self, row: NDArray[np.float64], x0: float) -> None:
        row[0] = x0
        row[2] = 2.0  # pre-slide from the virgin point
        row[4] = 1.0  # one point on the stack: the virgin origin (x0, 0)
        row[kernels.PAPER_HEADER] = x0

    def _steady(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return _stribeck(v, self.params, 2.0)

    @property
    def preslide_stiffness(self) -> float:
        """Initial stiffness of every outer branch, ``pi F_s / (2 Z_b)``, N/m."""
        return math.pi * self.params["F_s"] / (2.0 * self.params["Z_b"])

    @staticmethod
    def describe_state(state: NDArray[np.float64]) -> dict[str, Any]:
        """Decode one state row: position, force, regime, direction and the reversal stack."""
        n = int(state[4])
        H = kernels.PAPER_HEADER
        stack = [(float(state[H + 2 * i]), float(state[H + 2 * i + 1])) for i in range(n)]
        return {
            "x": float(state[0]),
            "F": float(state[1]),
            "sliding": bool(state[2] == 1.0),
            "virgin": bool(state[2] == 2.0),
            "direction": float(state[3]),
            "stack": stack,
        }


_CLASSES: dict[str, type[FrictionModel]] = {
    c.name: c
    for c in (
        CoulombFriction,
        StribeckFriction,
        KarnoppFriction,
        DahlFriction,
        LuGreFriction,
        GmsFriction,
        PaperFriction,
    )
}

MODEL_NAMES: tuple[str, ...] = tuple(_CLASSES)


def make_model(name: str, **params: float) -> FrictionModel:
    """Build a friction model by name.

    Parameters
    ----------
    name : str
        One of :data:`MODEL_NAMES`.
    **params : float
        Model parameters; omitted ones take the model's defaults.

    Returns
    -------
    FrictionModel
        The validated, immutable model.

    Raises
    ------
    ValueError
        On an unknown model name or parameter, or an invalid value.

    Example
    -------
    >>> make_model("paper", Z_b=0.002).breakaway_force
    1.0
    """
    try:
        cls = _CLASSES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown friction model {name!r} ({_did_you_mean(name, MODEL_NAMES)}known: "
            f"{', '.join(MODEL_NAMES)})"
        ) from None
    return cls(**params)


def warm_up() -> float:
    """Compile (or load from the numba cache) every kernel for every model; return seconds.

    The first call in a fresh process costs the cache load (about a second); without a cache
    it compiles everything (several seconds).
    """
    import time

    t0 = time.perf_counter()
    for name in MODEL_NAMES:
        m = make_model(name)
        s = m.initial_state(batch=1)
        m.step(s, np.zeros(1), np.full(1, 1e-3), 1e-3)
        y = np.zeros(kernels.Y_SIZE)
        kernels.plant_advance(
            m.kind, m.kernel_params, m.breakaway_force, s[0], y, 0.1, 0.0, 1.0, 1e-5, 1
        )
        m.potential_energy(s[0])
    return time.perf_counter() - t0
