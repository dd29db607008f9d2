"""A mass with friction, ``m x'' = u - F_f + f_ext``, stepped with an explicit ``dt``.

:class:`Plant` holds ``u`` over each ``step(u, dt)`` and integrates with a fixed internal substep
in the compiled loop :func:`friction_plant.kernels.plant_advance`, which calls the same friction
kernel as :meth:`FrictionModel.step`. Dynamic models use a second-order predictor/velocity-held
scheme with exact exponential updates of their internal states; static (set-valued) models have
sticking resolved exactly (a stuck mass stays at rest while ``|u + f_ext| <= breakaway_force``).

Energy bookkeeping (J): ``work_u`` and ``work_ext`` (work of ``u`` and of ``f_ext``),
``dissipated`` (friction work minus the change of the elastic energy stored in the friction
element), ``kinetic`` and ``potential``; since the scheme makes the work of the net force equal the
kinetic-energy change of each substep, ``work_in = kinetic + potential - initial_energy +
dissipated`` holds to round-off.

Example
-------
>>> from friction_plant.models import make_model
>>> plant = Plant(PlantParams(mass=1.0, substep=1e-5), make_model("lugre"))
>>> s = plant.step(0.5, 0.005)
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from friction_plant import kernels
from friction_plant.models import FrictionModel, make_model
from friction_plant.models import check_finite as _finite

__all__ = [
    "DEFAULT_SUBSTEP",
    "JOINT_KEYS",
    "MAX_SUBSTEPS_PER_PERIOD",
    "PLANT_KEYS",
    "REQUIRED_PARAMETERS",
    "Plant",
    "PlantParams",
    "PlantState",
    "plant_from_parameters",
]

#: Default internal physics step, s. Halving it changes the canudas1995 LuGre hunting amplitude
#: by about 1e-6 relative (test/test_plant.py asserts < 0.1 %); the Plant refuses substeps with
#: sqrt(k/m) * substep > 1 for the contact's rest stiffness k (canudas1995: 0.03).
DEFAULT_SUBSTEP = 1e-4
#: Most substeps one control period may take (``control_period / substep``): 1e7 substeps are
#: 0.5 to 5 s of compute, far more than any real-time period can afford and 2e5 times the
#: shipped scenarios' 50.
MAX_SUBSTEPS_PER_PERIOD = 10_000_000
#: Parameters :func:`plant_from_parameters` reads (besides ``friction.*``), with their defaults.
PLANT_KEYS: dict[str, float] = {
    "mass": 1.0, "substep": DEFAULT_SUBSTEP, "external_force": 0.0, "x0": 0.0, "v0": 0.0,
}
#: Parameters each joint of a multi-joint plant has of its own (besides its ``friction`` map;
#: ``joint_type`` is the node's, :class:`friction_plant.lockstep.NodeConfig`). Every other plant
#: parameter (``control_period``, ``substep``, the clock and watchdog settings) is shared by all
#: joints: one node, one clock, one control period.
JOINT_KEYS: tuple[str, ...] = ("mass", "external_force", "x0", "v0", "joint_type")
#: Parameters a plant node must be given (per joint: its own or the shared one): a node started
#: without them refuses to start rather than run a default mass or friction law.
REQUIRED_PARAMETERS: tuple[str, ...] = ("mass", "friction.model")


@dataclass(frozen=True)
class PlantParams:
    """Plant parameters, validated on construction.

    Parameters
    ----------
    mass : float
        Moving mass, kg, > 0.
    substep : float
        Internal fixed physics step, s, > 0 (default :data:`DEFAULT_SUBSTEP`). A ``step(u, dt)``
        is split into ``ceil(dt / substep)`` equal substeps (rounding off float noise).
    external_force : float
        Constant external force ``f_ext``, N (default 0).

    Raises
    ------
    ValueError
        If a value is non-finite or out of range.
    """

    mass: float
    substep: float = DEFAULT_SUBSTEP
    external_force: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "substep", "external_force"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if self.mass <= 0.0:
            raise ValueError(f"mass must be > 0, got mass={self.mass!r}")
        if self.substep <= 0.0:
            raise ValueError(f"substep must be > 0, got substep={self.substep!r}")


_LEADING_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]* (must|is|needs)\b")


def _named(where: str, err: ValueError) -> ValueError:
    """``err`` with the parameter group it is about: ``plant.mass must ...``."""
    msg = str(err).strip().splitlines()[0] if str(err).strip() else "invalid value"
    return ValueError(f"{where}{'.' if _LEADING_KEY.match(msg) else ': '}{msg}")


def plant_from_parameters(params: Mapping[str, Any], *, where: str = "plant") -> Plant:
    """Build and check the whole plant from its parameters, as the plant node or a scenario
    holds them: the one validation path for plant parameters.

    Parameters
    ----------
    params : mapping
        ``mass``, ``substep``, ``external_force``, ``x0``, ``v0`` (defaults
        :data:`PLANT_KEYS`), optionally ``control_period``, and the friction model as a nested
        ``friction: {model, ...}`` map or as flat ``friction.model``, ``friction.F_s``, ... keys
        (ROS parameter names). Other keys (node settings such as ``clock_mode``) are ignored:
        :class:`friction_plant.lockstep.NodeConfig` checks those.
    where : str
        Prefix of the names in messages (``plant`` gives ``plant.friction.F_s``).

    Returns
    -------
    Plant
        A plant at ``(x0, v0)``, built with its friction model and contact-stability check.

    Raises
    ------
    ValueError
        One line naming the key and the value: a missing or unknown friction model, a value of
        the wrong type (types are checked before any arithmetic), a non-finite or out-of-range
        value, a substep too large for the contact or larger than ``control_period``, or more
        than :data:`MAX_SUBSTEPS_PER_PERIOD` substeps per control period.

    Examples
    --------
    >>> plant = plant_from_parameters({"mass": 2.0, "friction.model": "coulomb"})
    >>> plant.params.mass
    2.0
    >>> plant_from_parameters({"mass": "heavy", "friction": {"model": "lugre"}})
    Traceback (most recent call last):
    ...
    ValueError: plant.mass must be a number, got plant.mass='heavy'
    """
    if not isinstance(params, Mapping):
        raise ValueError(f"{where} parameters must be a map, got {type(params).__name__}")
    friction: dict[str, Any] = {}
    nested = params.get("friction")
    if nested is not None:
        if not isinstance(nested, Mapping):
            raise ValueError(f"{where}.friction must be a map, got {where}.friction="
                             f"{_short(nested)}")
        friction.update({str(k): v for k, v in nested.items()})
    for key, val in params.items():
        if isinstance(key, str) and key.startswith("friction."):
            friction[key[len("friction."):]] = val
    model = friction.pop("model", None)
    if model is None:
        raise ValueError(f"{where}.friction.model is missing")
    if not isinstance(model, str):
        raise ValueError(f"{where}.friction.model must be a string, got {where}.friction.model="
                         f"{_short(model)}")
    values = {k: _finite(f"{where}.{k}", params.get(k, d)) for k, d in PLANT_KEYS.items()}
    for key, val in friction.items():
        _finite(f"{where}.friction.{key}", val)
    try:
        model_obj = make_model(model, **friction)
    except ValueError as err:
        raise _named(f"{where}.friction", err) from None
    try:
        plant = Plant(
            PlantParams(values["mass"], values["substep"], values["external_force"]),
            model_obj, x0=values["x0"], v0=values["v0"],
        )
    except ValueError as err:
        raise _named(where, err) from None
    if "control_period" in params:
        period = _finite(f"{where}.control_period", params["control_period"])
        if period <= 0.0:
            raise ValueError(f"{where}.control_period must be > 0, got {where}.control_period="
                             f"{period!r}")
        h = values["substep"]
        if h > period:
            raise ValueError(f"{where}.substep must be <= {where}.control_period, got "
                             f"substep={h!r}, control_period={period!r}")
        if period / h > MAX_SUBSTEPS_PER_PERIOD:
            raise ValueError(
                f"{where}.substep is refused: control_period / substep = {period / h:.3g} "
                f"substeps per control period (limit {MAX_SUBSTEPS_PER_PERIOD:.0e}), got "
                f"substep={h!r}, control_period={period!r}"
            )
    return plant


def _short(value: Any, limit: int = 60) -> str:
    if isinstance(value, int) and value.bit_length() > 1000:
        return f"<integer of {value.bit_length()} bits>"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class PlantState(NamedTuple):
    """Snapshot of the plant after a step (SI units, energies in J); an immutable tuple."""

    t: float
    x: float
    v: float
    friction_force: float
    work_u: float
    work_ext: float
    dissipated: float
    kinetic: float
    potential: float

    @property
    def work_in(self) -> float:
        """Total work done on the mass by ``u`` and ``f_ext``, J."""
        return self.work_u + self.work_ext


class Plant:
    """Mass + friction stepper.

    Parameters
    ----------
    params : PlantParams
        Mass, substep and external force.
    friction : FrictionModel
        The friction model (its kernel runs in the substep loop).
    x0, v0 : float
        Initial position (m) and velocity (m/s); the friction element starts virgin at ``x0``.

    Raises
    ------
    ValueError
        On non-finite initial conditions, wrong argument types, or a substep too large for the
        contact: ``sqrt(k/m) * substep > 1`` or ``c * substep / m > 1`` with ``k`` and ``c`` the
        friction model's ``rest_stiffness`` and ``rest_damping``.
    """

    def __init__(
        self, params: PlantParams, friction: FrictionModel, x0: float = 0.0, v0: float = 0.0
    ) -> None:
        if not isinstance(params, PlantParams):
            raise ValueError(f"params must be a PlantParams, got params={params!r}")
        if not isinstance(friction, FrictionModel):
            raise ValueError(f"friction must be a FrictionModel, got friction={friction!r}")
        # the explicit part of the scheme resolves the contact's rest mode only if
        # sqrt(k/m) h and c h/m stay below 1 (accurate well below; default: 0.03 for canudas1995)
        h, m = params.substep, params.mass
        wh = math.sqrt(friction.rest_stiffness / m) * h
        ch = friction.rest_damping * h / m
        if wh > 1.0 or ch > 1.0:
            h_max = 1.0 / max(math.sqrt(friction.rest_stiffness / m), friction.rest_damping / m)
            raise ValueError(
                f"substep must be <= {h_max:.3g} s for this contact (rest stiffness k="
                f"{friction.rest_stiffness:.3g}, damping c={friction.rest_damping:.3g} of the "
                f"{friction.name} friction parameters, mass m={m:.3g}: sqrt(k/m)*substep="
                f"{wh:.3g}, c*substep/m={ch:.3g}, both must be <= 1), got substep={h!r}"
            )
        self.params = params
        self.friction = friction
        self._kind = friction.kind
        self._p = friction.kernel_params
        self._breakaway = float(friction.breakaway_force)
        self._mass = params.mass
        self._fext = params.external_force
        self._fs = friction.initial_state(x0=_finite("x0", x0))
        self._y = np.zeros(kernels.Y_SIZE)
        self._y[kernels.Y_X] = float(x0)
        self._y[kernels.Y_V] = _finite("v0", v0)
        self._t = 0.0
        self._rebase()

    # ------------------------------------------------------------------------------------------
    def _rebase(self) -> None:
        self._y[kernels.Y_WU : kernels.Y_WFRIC + 1] = 0.0
        self._potential0 = self._potential()
        self._y[kernels.Y_POT] = self._potential0
        self._energy0 = self._kinetic() + self._potential0

    def _kinetic(self) -> float:
        v = self._y[kernels.Y_V]
        return float(0.5 * self.params.mass * v * v)

    def _potential(self) -> float:
        return float(kernels.friction_potential(self._kind, self._p, self._fs))

    @property
    def initial_energy(self) -> float:
        """Kinetic + stored energy at construction (or at the last ``set_state_vector``), J."""
        return self._energy0

    @property
    def state(self) -> PlantState:
        """The current :class:`PlantState`."""
        y = self._y.tolist()
        v = y[kernels.Y_V]
        pot = y[kernels.Y_POT]
        return PlantState(
            self._t,
            y[kernels.Y_X],
            v,
            y[kernels.Y_FREPORT],
            y[kernels.Y_WU],
            y[kernels.Y_WEXT],
            y[kernels.Y_WFRIC] - (pot - self._potential0),
            0.5 * self._mass * v * v,
            pot,
        )

    def step(self, u: float, dt: float) -> PlantState:
        """Hold ``u`` over ``dt`` and integrate with the internal substep.

        Parameters
        ----------
        u : float
            Control force, N (finite).
        dt : float
            Duration, s, ``>= 0`` (0 returns the current state unchanged).

        Returns
        -------
        PlantState
            The state at the end of the step.

        Raises
        ------
        ValueError
            If ``u`` or ``dt`` is non-finite or ``dt < 0``.
        """
        try:  # the fast path: one cheap check per control period
            ok = math.isfinite(u) and math.isfinite(dt) and dt >= 0.0
        except TypeError:
            ok = False
        if not ok:
            u = _finite("u", u)
            dt = _finite("dt", dt)
            raise ValueError(f"dt must be >= 0, got dt={dt!r}")
        if dt > 0.0:
            n = max(1, math.ceil(dt / self.params.substep - 1e-9))
            kernels.plant_advance(
                self._kind, self._p, self._breakaway, self._fs, self._y,
                float(u), self._fext, self._mass, dt / n, n,
            )
            self._t += dt
        return self.state

    def get_state_vector(self) -> NDArray[np.float64]:
        """Flat copy ``(x, v, *friction_state, F_last)``.

        ``F_last`` is the mean friction force of the last substep (the predictor's estimate);
        restoring the full vector reproduces the trajectory bit for bit.
        """
        y = self._y
        return np.concatenate(([y[kernels.Y_X], y[kernels.Y_V]], self._fs, [y[kernels.Y_FLAST]]))

    def set_state_vector(self, s: ArrayLike) -> None:
        """Restore a vector from :meth:`get_state_vector` (energy bookkeeping restarts at 0).

        Parameters
        ----------
        s : array_like
            ``(x, v, *friction_state)`` or ``(x, v, *friction_state, F_last)``; without
            ``F_last`` the predictor starts from the instantaneous force of the restored state.

        Raises
        ------
        ValueError
            If the length is wrong or a value is non-finite.
        """
        arr = np.asarray(s, dtype=np.float64).ravel()
        n = self.friction.n_state
        if arr.size not in (n + 2, n + 3):
            raise ValueError(f"state vector must have length {n + 3}, got length {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"state vector must be finite, got {arr!r}")
        self._y[kernels.Y_X] = arr[0]
        self._y[kernels.Y_V] = arr[1]
        self._fs[:] = arr[2 : 2 + n]
        if arr.size == n + 3:
            f_last = float(arr[n + 2])
        else:
            # the instantaneous force of the restored state: the step-mean over a vanishing step
            f_last = float(
                kernels.friction_step(
                    self._kind, self._p, self._fs.copy(), arr[0], arr[1], 1e-9 * self.params.substep
                )
            )
        self._y[kernels.Y_FLAST] = f_last
        self._y[kernels.Y_FREPORT] = f_last
        self._rebase()
