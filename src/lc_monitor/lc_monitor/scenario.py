"""Scenarios: one ROS 2 parameters file configures the nodes and the ``lcsim`` CLI.

A scenario file is a ROS 2 parameters file (``node_name: ros__parameters: {...}``). Each node reads
its own section (``--ros-args --params-file FILE``); the CLI reads all of them. Sections:

``plant`` (friction_plant ``plant`` node)
    ``mass`` [kg], ``control_period`` [s] (one lock-step period), ``substep`` [s] (internal physics
    step), ``external_force`` [N], ``x0`` [m], ``v0`` [m/s], ``joint_name``, and ``friction``:
    ``model`` (one of :data:`friction_plant.models.MODEL_NAMES`) plus that model's parameters
    (names as in :mod:`friction_plant.models`).
``pid`` (pid_controller ``pid`` node)
    ``p``, ``i``, ``d``, ``u_clamp_min``, ``u_clamp_max``, ``antiwindup_strategy``,
    ``tracking_time_constant``, ``derivative_on``, ``derivative_filter_time_constant``,
    ``setpoint`` [m].
``monitor`` (lc_monitor ``monitor`` node)
    ``joint_name`` and detector settings.
``lcsim`` (CLI only; nodes ignore it)
    ``duration`` [s], ``description``; optionally ``linear_plant: {num, den}``,
    ``nonlinearity: {model, ...}`` and ``box: {amplitude: [lo, hi], omega: [lo, hi]}`` for textbook
    describing-function cases posed without a mass/PID loop.

Overrides use ``SECTION.KEY=VALUE`` (``pid.p=5``, ``plant.mass=2``, ``lcsim.duration=50``);
``friction.KEY`` is short for ``plant.friction.KEY``. Values parse as YAML scalars. Overriding
``friction.model`` drops the file's friction parameters (they belong to the old model), so the new
model starts from its defaults plus any ``friction.*`` overrides given.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from friction_plant.models import FrictionModel, make_model
from friction_plant.plant import Plant, PlantParams
from lc_monitor.params import flatten_params, nest_params
from pid_controller.pid import Pid, PidGains

SECTIONS: tuple[str, ...] = ("plant", "pid", "monitor", "lcsim")
DEFAULT_DURATION = 60.0
# Friction parameters that are integers; every other numeric value is a float for ROS typing.
INT_KEYS: frozenset[str] = frozenset()

# The PidGains fields, as the pid section names them.
_PID_FIELDS = (
    "p",
    "i",
    "d",
    "u_clamp_min",
    "u_clamp_max",
    "antiwindup_strategy",
    "tracking_time_constant",
    "derivative_on",
    "derivative_filter_time_constant",
)
# Keys each section accepts (besides plant.friction.* which the friction model validates).
_KNOWN: dict[str, frozenset[str]] = {
    "plant": frozenset(
        {
            "mass",
            "control_period",
            "substep",
            "external_force",
            "x0",
            "v0",
            "joint_name",
            "joint_type",
            "clock_mode",
            "command_timeout",
            "lockstep_timeout",
            "publish_friction",
        }
    ),
    "pid": frozenset({*_PID_FIELDS, "setpoint", "joint_name"}),
    "monitor": frozenset(),  # the monitor node owns its keys; any are passed through
    "lcsim": frozenset({"duration", "description", "linear_plant", "nonlinearity", "box"}),
}


def config_dir() -> Path:
    """Return the folder holding the installed scenario files (``share/lc_monitor/config``)."""
    here = Path(__file__).resolve().parent.parent / "config"
    if here.is_dir():  # source tree or --symlink-install
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("lc_monitor")) / "config"
    except Exception:
        return here


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped with lc_monitor."""
    return sorted(p.stem for p in config_dir().glob("*.yaml"))


@dataclass(frozen=True)
class Scenario:
    """A fully validated closed-loop scenario.

    Build one with :func:`load_scenario` or :func:`scenario_from_sections`; ``sections`` keeps
    the full parameter structure (what :meth:`to_yaml` writes and the nodes read).
    """

    name: str
    friction_model: str
    friction_params: Mapping[str, float]
    mass: float
    control_period: float
    substep: float | None
    external_force: float
    x0: float
    v0: float
    gains: PidGains
    setpoint: float
    duration: float
    sections: Mapping[str, Any] = field(repr=False)
    linear_plant: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    nonlinearity: tuple[str, dict[str, float]] | None = None
    box: dict[str, tuple[float, float]] | None = None

    @property
    def control_period_ns(self) -> int:
        """The control period in integer nanoseconds (stamps are ``k * control_period_ns``)."""
        return round(self.control_period * 1e9)

    def make_friction(self) -> FrictionModel:
        """A fresh friction model of this scenario."""
        return make_model(self.friction_model, **self.friction_params)

    def plant_params(self) -> PlantParams:
        """The plant parameters of this scenario."""
        kw: dict[str, float] = {"mass": self.mass, "external_force": self.external_force}
        if self.substep is not None:
            kw["substep"] = self.substep
        return PlantParams(**kw)

    def make_plant(self) -> Plant:
        """A fresh plant at the scenario's initial state."""
        return Plant(self.plant_params(), self.make_friction(), x0=self.x0, v0=self.v0)

    def make_pid(self) -> Pid:
        """A fresh PID controller with the scenario's gains."""
        return Pid(self.gains)

    def flat_parameters(self) -> dict[str, Any]:
        """All parameters as ``{"section.key": value}`` (nested keys joined with dots)."""
        out: dict[str, Any] = {}
        for sec, body in self.sections.items():
            for key, val in flatten_params(body.get("ros__parameters", {})).items():
                out[f"{sec}.{key}"] = val
        return out

    def to_yaml(self) -> str:
        """The scenario as a ROS 2 parameters file (what the nodes load)."""
        header = f"# lcsim scenario '{self.name}' (ROS 2 parameters file)\n"
        return header + yaml.safe_dump(_to_plain(self.sections), sort_keys=False)


def _to_plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_to_plain(v) for v in obj]
    return obj


def _coerce(key: str, value: Any) -> Any:
    """ROS parameters are typed: numbers are doubles unless the key is integral."""
    leaf = key.rsplit(".", 1)[-1]
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and leaf not in INT_KEYS:
        return float(value)
    if isinstance(value, float) and leaf in INT_KEYS and value.is_integer():
        return int(value)
    return value


def resolve_scenario_path(name_or_path: str) -> Path:
    """Map a scenario name or a file path to an existing file.

    Raises
    ------
    ValueError
        If it is neither a shipped scenario nor an existing file.
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or os.sep in name_or_path:
        if not p.is_file():
            raise ValueError(f"scenario file not found: {name_or_path}")
        return p
    candidate = config_dir() / f"{name_or_path}.yaml"
    if not candidate.is_file():
        known = ", ".join(available_scenarios()) or "none installed"
        raise ValueError(f"unknown scenario '{name_or_path}' (known: {known})")
    return candidate


def read_sections(path: Path) -> dict[str, Any]:
    """Read and structurally check a ROS 2 parameters file.

    Raises
    ------
    ValueError
        If the file is not valid YAML or not in the ``node: ros__parameters:`` format.
    """
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0]
        raise ValueError(f"scenario file {path} is not valid YAML: {first}") from None
    except OSError as err:
        raise ValueError(f"cannot read scenario file {path}: {err.strerror}") from None
    return check_sections(data, str(path))


def check_sections(data: Any, origin: str) -> dict[str, Any]:
    """Check the ``node: ros__parameters:`` structure; return a deep copy."""
    if not isinstance(data, Mapping) or not data:
        raise ValueError(f"scenario {origin} must map node names to 'ros__parameters'")
    out: dict[str, Any] = {}
    for sec, body in data.items():
        if sec not in SECTIONS:
            raise ValueError(
                f"scenario {origin}: unknown section '{sec}' (known: {', '.join(SECTIONS)})"
            )
        if not isinstance(body, Mapping) or not isinstance(body.get("ros__parameters"), Mapping):
            raise ValueError(f"scenario {origin}: section '{sec}' needs a 'ros__parameters' map")
        out[str(sec)] = {"ros__parameters": copy.deepcopy(dict(body["ros__parameters"]))}
    for sec, body in out.items():
        params = body["ros__parameters"]
        for key in list(params):
            if sec == "plant" and key == "friction":
                if not isinstance(params[key], Mapping):
                    raise ValueError(f"scenario {origin}: plant.friction must be a map")
                continue
            if _KNOWN[sec] and key not in _KNOWN[sec]:
                raise ValueError(f"scenario {origin}: unknown key '{sec}.{key}'")
    return out


def apply_overrides(sections: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``SECTION.KEY=VALUE`` overrides; return a new sections dict.

    Raises
    ------
    ValueError
        For a malformed override, an unknown section or key.
    """
    out = copy.deepcopy(sections)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override '{item}' must look like SECTION.KEY=VALUE")
        lhs, rhs = item.split("=", 1)
        lhs = lhs.strip()
        if lhs.startswith("friction."):
            lhs = "plant." + lhs
        parts = lhs.split(".")
        if len(parts) < 2 or not all(parts):
            raise ValueError(f"override '{item}' must look like SECTION.KEY=VALUE")
        sec = parts[0]
        if sec not in SECTIONS:
            raise ValueError(f"override '{item}': unknown section '{sec}' (known: "
                             f"{', '.join(SECTIONS)}, or friction.KEY)")
        try:
            value = yaml.safe_load(rhs) if rhs.strip() else ""
        except yaml.YAMLError:
            raise ValueError(f"override '{item}': value '{rhs}' is not a YAML scalar") from None
        params = out.setdefault(sec, {"ros__parameters": {}})["ros__parameters"]
        if sec == "plant" and parts[1] == "friction":
            if len(parts) != 3:
                raise ValueError(f"override '{item}': use friction.KEY=VALUE")
            fr = params.setdefault("friction", {})
            if parts[2] == "model" and fr.get("model") != value:
                fr.clear()
            fr[parts[2]] = value
            continue
        key = ".".join(parts[1:])
        if _KNOWN[sec] and key not in _KNOWN[sec]:
            raise ValueError(f"override '{item}': unknown key '{sec}.{key}' (known: "
                             f"{', '.join(sorted(_KNOWN[sec]))})")
        params[key] = value
    return out


def _num(params: Mapping[str, Any], key: str, default: float | None, where: str) -> float:
    if key not in params:
        if default is None:
            raise ValueError(f"scenario is missing required parameter {where}.{key}")
        return default
    val = params[key]
    if isinstance(val, bool) or not isinstance(val, int | float):
        raise ValueError(f"{where}.{key} must be a number, got {val!r}")
    return float(val)


def _positive(value: float, name: str) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {name}={value}")
    return value


def scenario_from_sections(sections: Mapping[str, Any], name: str) -> Scenario:
    """Build and validate a :class:`Scenario` from parameter sections.

    Parameters
    ----------
    sections
        ``{"plant": {"ros__parameters": {...}}, "pid": ..., ...}``; nested or dotted keys.
    name
        Scenario name, for messages and reports.

    Raises
    ------
    ValueError
        Naming the first missing or invalid value.
    """
    secs: dict[str, Any] = {}
    for sec, body in sections.items():
        params = body.get("ros__parameters", body) if isinstance(body, Mapping) else {}
        flat = {k: _coerce(k, v) for k, v in flatten_params(params).items()}
        secs[sec] = {"ros__parameters": nest_params(flat)}
    secs = check_sections(secs, name)
    plant = secs.get("plant", {}).get("ros__parameters", {})
    pid = secs.get("pid", {}).get("ros__parameters", {})
    cli = secs.get("lcsim", {}).get("ros__parameters", {})

    friction = dict(plant.get("friction", {}))
    model = friction.pop("model", None)
    if model is None:
        raise ValueError("scenario is missing required parameter plant.friction.model")
    gains_kw: dict[str, Any] = {}
    for key in _PID_FIELDS:
        if key in pid:
            gains_kw[key] = pid[key]
    for key in ("p", "i", "d"):
        gains_kw.setdefault(key, 0.0)
    gains = PidGains(**gains_kw)

    substep = plant.get("substep")
    linear_plant = None
    if "linear_plant" in cli:
        lp = cli["linear_plant"]
        if not isinstance(lp, Mapping) or "num" not in lp or "den" not in lp:
            raise ValueError("lcsim.linear_plant needs 'num' and 'den' coefficient lists")
        linear_plant = (tuple(float(c) for c in lp["num"]), tuple(float(c) for c in lp["den"]))
    nonlinearity = None
    if "nonlinearity" in cli:
        nl = dict(cli["nonlinearity"])
        if "model" not in nl:
            raise ValueError("lcsim.nonlinearity needs a 'model'")
        nl_name = str(nl.pop("model"))
        nonlinearity = (nl_name, {k: float(v) for k, v in nl.items()})
    box = None
    if "box" in cli:
        box = {k: (float(v[0]), float(v[1])) for k, v in dict(cli["box"]).items()}

    scenario = Scenario(
        name=name,
        friction_model=str(model),
        friction_params={k: v for k, v in friction.items()},
        mass=_num(plant, "mass", 1.0, "plant"),
        control_period=_positive(
            _num(plant, "control_period", 0.005, "plant"), "plant.control_period"
        ),
        substep=None if substep is None else _positive(float(substep), "plant.substep"),
        external_force=_num(plant, "external_force", 0.0, "plant"),
        x0=_num(plant, "x0", 0.0, "plant"),
        v0=_num(plant, "v0", 0.0, "plant"),
        gains=gains,
        setpoint=_num(pid, "setpoint", 0.0, "pid"),
        duration=_positive(_num(cli, "duration", DEFAULT_DURATION, "lcsim"), "lcsim.duration"),
        sections=secs,
        linear_plant=linear_plant,
        nonlinearity=nonlinearity,
        box=box,
    )
    # Build the core objects once so every invalid value is reported now, by name.
    scenario.make_plant()
    if scenario.substep is not None and scenario.substep > scenario.control_period:
        raise ValueError(
            f"plant.substep must be <= plant.control_period, got substep={scenario.substep}, "
            f"control_period={scenario.control_period}"
        )
    return scenario


def load_scenario(name_or_path: str, overrides: Sequence[str] = ()) -> Scenario:
    """Load a shipped scenario by name, or a scenario file by path, with overrides.

    Parameters
    ----------
    name_or_path
        A name from :func:`available_scenarios` or a path to a ``.yaml`` parameters file.
    overrides
        ``SECTION.KEY=VALUE`` strings (``friction.KEY`` = ``plant.friction.KEY``).

    Returns
    -------
    Scenario

    Raises
    ------
    ValueError
        Unknown scenario, unknown key, invalid value: one line naming it.

    Examples
    --------
    >>> s = load_scenario("paper", ["pid.p=5"])
    >>> s.gains.p
    5.0
    """
    path = resolve_scenario_path(name_or_path)
    sections = apply_overrides(read_sections(path), overrides)
    return scenario_from_sections(sections, path.stem)
