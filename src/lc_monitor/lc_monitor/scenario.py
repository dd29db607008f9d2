"""Scenarios: one ROS 2 parameters file configures the nodes and the ``lcsim`` CLI.

A scenario file is a ROS 2 parameters file (``node_name: ros__parameters: {...}``). Each node reads
its own section (``--ros-args --params-file FILE``); the CLI reads all of them. The shipped files
key the nodes' sections with the wildcard ``/**/plant`` (any namespace; ``plant`` alone matches
only ``/plant``, see :func:`section_of`), and :meth:`Scenario.to_yaml` writes them so. Sections:

``plant`` (friction_plant ``plant`` node)
    ``mass`` [kg], ``control_period`` [s] (one lock-step period), ``substep`` [s] (internal physics
    step), ``external_force`` [N], ``x0`` [m], ``v0`` [m/s], ``joint_name``, ``joint_type``
    (``prismatic``, the default: m, N, kg; or ``revolute``: the same equations read in rad, N·m,
    kg·m², see :class:`Units`), and ``friction``:
    ``model`` (one of :data:`friction_plant.models.MODEL_NAMES`) plus that model's parameters
    (names as in :mod:`friction_plant.models`).
``pid`` (lc_pid ``pid`` node)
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

Validation: every scenario file and every override value is read by :func:`load_yaml` (YAML 1.2
floats, so ``1e-3`` is a number as in ROS; at most :data:`MAX_YAML_DEPTH` levels of nesting and
:data:`MAX_YAML_NODES` nodes after alias expansion; files of at most :data:`MAX_FILE_BYTES`), and
:func:`scenario_from_sections` accepts a parameter set only if every object it configures can be
built from it: the plant with its friction model and contact-stability check
(:func:`friction_plant.plant.plant_from_parameters`), the PID gains
(:class:`lc_pid.pid.PidGains`) and the monitor's detector
(:func:`lc_monitor.measure.detector_settings`). Types are checked before any arithmetic; every
error is one line naming the key (``pid.p``) and the value.
"""

from __future__ import annotations

import copy
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from friction_plant.lockstep import NodeConfig
from friction_plant.models import FrictionModel, make_model
from friction_plant.plant import JOINT_KEYS, Plant, PlantParams, plant_from_parameters
from lc_monitor.measure import LimitCycleDetector, detector_settings
from lc_monitor.params import did_you_mean, flatten_params, nest_params
from lc_monitor.units import JOINT_TYPES, Units
from lc_pid.pid import Pid, PidGains

SECTIONS: tuple[str, ...] = ("plant", "pid", "monitor", "lcsim")
#: Key of a section's joint list in a multi-joint scenario (see :func:`joint_sections`).
JOINTS_KEY = "joints"
_JOINT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
#: Node-key prefix that matches a node name in every namespace (``/**/plant``).
WILDCARD = "/**/"
DEFAULT_DURATION = 60.0
#: Largest scenario file read, bytes (the shipped ones are ~1 KiB).
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of YAML collections accepted (a parameters file needs about 6).
MAX_YAML_DEPTH = 64
#: Most YAML nodes accepted in one document after alias expansion (refuses "billion laughs").
MAX_YAML_NODES = 100_000
#: Longest scenario name (a shipped one is a file stem; longer names are refused as unknown).
MAX_NAME_LENGTH = 100
# Work budget of the CLI's computations (``simulate``, ``orbit``, ``predict``): inputs whose
# estimated cost exceeds it are refused before the work starts, the estimate in the message.
#: Most plant substeps one command may integrate in all: 2e9 substeps are about 2 (LuGre) to
#: 15 (paper model) minutes of compute, with progress lines on stderr; the shipped scenarios
#: need 2e6 (simulate) and about 1e7 (orbit).
MAX_SUBSTEPS = 2_000_000_000
#: Most substeps one integrated period of the orbit search may take (one compiled call that
#: cannot report progress: up to about 90 s for the paper model).
MAX_PERIOD_SUBSTEPS = 200_000_000
#: Largest memory the time series of one simulation may take, bytes (2 GiB: 3.3e7 samples,
#: 46 hours at the shipped 5 ms control period; the shipped scenarios use 2.2 MiB).
MAX_ARRAY_BYTES = 2 << 30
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
    "integrator_dead_band",
    "friction_feedforward",
    "feedforward_velocity_dead_zone",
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
            "joints",
        }
    ),
    "pid": frozenset({*_PID_FIELDS, "setpoint", "joint_name", "joints"}),
    "monitor": frozenset(),  # the monitor node owns its keys; any are passed through
    "lcsim": frozenset({"duration", "description", "linear_plant", "nonlinearity", "box"}),
}


# What a plant joint's own subsection may set; the rest is the plant node's, shared by its joints.
_PLANT_JOINT_KEYS = frozenset({*JOINT_KEYS, "friction"})


class _Limit(ValueError):
    """A YAML document over one of the loader's limits."""


# YAML 1.2 (and ROS's params parser) read 1e-3 as a number; PyYAML's 1.1 resolver needs a dot.
_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class _ScenarioLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 exponent floats, a nesting limit and an expansion limit."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # PyYAML hook
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _Limit(f"nested deeper than {MAX_YAML_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self) -> Any:  # PyYAML hook
        node = super().get_single_node()
        if node is not None:
            size = _expanded_size(node, {})
            if size > MAX_YAML_NODES:
                raise _Limit(f"expands to more than {MAX_YAML_NODES} nodes (aliases)")
        return node


for _first in "-+0123456789.":
    _ScenarioLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, [_first])


def _expanded_size(node: yaml.Node, memo: dict[int, int]) -> int:
    """Nodes of the tree ``node`` stands for, every alias expanded (memoised per node)."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = MAX_YAML_NODES + 1  # a node reached again while being counted: a cycle
    size = 1
    if isinstance(node, yaml.SequenceNode):
        for item in node.value:
            size += _expanded_size(item, memo)
            if size > MAX_YAML_NODES:
                break
    elif isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            size += _expanded_size(k, memo) + _expanded_size(v, memo)
            if size > MAX_YAML_NODES:
                break
    memo[key] = size
    return size


def load_yaml(text: str, origin: str) -> Any:
    """Parse one YAML document the way scenario files and ``--set`` values are read.

    Parameters
    ----------
    text : str
        The YAML text.
    origin : str
        What it is, for the message (``"scenario file x.yaml"``, ``"override 'pid.p=...'"``).

    Returns
    -------
    Any
        The document (SafeLoader types; ``1e-3`` is a float as in YAML 1.2 and ROS).

    Raises
    ------
    ValueError
        One line naming ``origin``: invalid YAML, nesting deeper than :data:`MAX_YAML_DEPTH`, or
        more than :data:`MAX_YAML_NODES` nodes once aliases are expanded.

    Examples
    --------
    >>> load_yaml("{p: 1e-3}", "example")
    {'p': 0.001}
    """
    loader: _ScenarioLoader | None = None
    try:
        loader = _ScenarioLoader(text)  # the reader checks the characters here
        return loader.get_single_data()
    except _Limit as err:
        raise ValueError(f"{origin} is refused: {err}") from None
    except yaml.YAMLError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"{origin} is not valid YAML: {first}") from None
    except RecursionError:  # the constructor of a pathological document (the composer is capped)
        raise ValueError(f"{origin} is refused: nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def _hint(word: str, choices: Sequence[str]) -> str:
    """``"did you mean X? "`` before a message's list of known names, or ``""``."""
    hint = did_you_mean(word, choices) if len(word) <= MAX_NAME_LENGTH else ""
    return f"{hint} " if hint else ""


def show(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for one-line error messages."""
    if isinstance(value, int) and value.bit_length() > 1000:  # repr fails past 4300 digits
        return f"<integer of {value.bit_length()} bits>"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def yaml_number(value: float) -> str:
    """A float as YAML reads it back exactly (PyYAML takes ``1e-05`` for a string), for
    overrides built from numbers (``pid.i=1.0e-05``).

    Examples
    --------
    >>> yaml_number(1e-05), yaml_number(0.25)
    ('1.0e-05', '0.25')
    """
    text = repr(float(value))
    if "e" in text and "." not in text.split("e")[0]:
        mant, exp = text.split("e")
        text = f"{mant}.0e{exp}"
    return text


def config_dir() -> Path:
    """Return the folder holding the installed scenario files (``share/lc_monitor/config``)."""
    here = Path(__file__).resolve().parent.parent / "config"
    if here.is_dir():  # source tree or --symlink-install
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("lc_monitor")) / "config"
    except (ImportError, LookupError):  # no ament index, or lc_monitor not in it (PackageNotFound
        return here  # is a KeyError): the source tree's folder, whose absence the caller reports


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
    joint_type: str = "prismatic"
    """``prismatic`` or ``revolute`` (``plant.joint_type``)."""

    @property
    def units(self) -> Units:
        """Units of position, velocity, force and mass in this loop (none for a textbook one)."""
        return Units.of(None if self.linear_plant is not None else self.joint_type)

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
        return sections_yaml(self.sections, self.name)


def sections_yaml(sections: Mapping[str, Any], name: str) -> str:
    """Scenario sections as a ROS 2 parameters file, nodes keyed ``/**/NAME``."""
    header = f"# lcsim scenario '{name}' (ROS 2 parameters file)\n"
    # wildcard node keys: the file configures the nodes in whatever namespace they run
    keyed = {f"{WILDCARD}{sec}": body for sec, body in _to_plain(sections).items()}
    return header + yaml.safe_dump(keyed, sort_keys=False)


@dataclass(frozen=True)
class ScenarioFile:
    """A scenario file as a whole: what the nodes load and every joint's loop.

    Build one with :func:`load_scenario_file` or :func:`scenario_file_from_sections`. A
    single-joint file has one joint (its ``plant.joint_name``); a multi-joint one lists them in
    ``plant.joints``. Each joint's loop is a :class:`Scenario` (the joints of one plant node are
    independent loops that share a control period and a clock).
    """

    name: str
    sections: Mapping[str, Any] = field(repr=False)
    """Checked sections, numbers typed for ROS (what :meth:`to_yaml` writes, the nodes read)."""
    joints: Mapping[str, Scenario] = field(repr=False)
    """Every joint's loop, in JointState order."""

    @property
    def multi_joint(self) -> bool:
        """Whether the file lists its joints (``plant.joints``)."""
        return bool(joint_names(self.sections))

    @property
    def first(self) -> Scenario:
        """The first joint's loop (the shared control period, duration and clock are its)."""
        return next(iter(self.joints.values()))

    def joint(self, name: str | None = None) -> Scenario:
        """One joint's loop; ``name`` may be None for a single-joint file.

        Raises
        ------
        ValueError
            ``name`` is None for a multi-joint file, or no joint of the file, listing the joints.
        """
        if name is None and len(self.joints) == 1:
            return self.first
        joints = ", ".join(self.joints)
        if name is None:
            raise ValueError(f"scenario {self.name} has {len(self.joints)} joints ({joints}): "
                             "choose one (lcsim: --joint NAME)")
        if name not in self.joints:
            raise ValueError(f"no joint {show(name)} in scenario {self.name} "
                             f"({_hint(str(name), list(self.joints))}joints: {joints})")
        return self.joints[name]

    def to_yaml(self) -> str:
        """The whole file as a ROS 2 parameters file (every joint; what the nodes load)."""
        return sections_yaml(self.sections, self.name)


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
        try:
            return float(value)
        except OverflowError:
            raise ValueError(f"{key} must be a finite number, got {key}={show(value)}") from None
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
    if not isinstance(name_or_path, str) or not name_or_path or "\0" in name_or_path:
        raise ValueError(f"scenario must be a name or a file path, got {show(name_or_path)}")
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or os.sep in name_or_path:
        try:
            found = p.is_file()
        except OSError as err:  # e.g. a name too long for the file system
            raise ValueError(f"cannot read scenario file {show(name_or_path)}: "
                             f"{err.strerror}") from None
        if not found:
            raise ValueError(f"scenario file not found: {show(name_or_path)}")
        return p
    candidate = config_dir() / f"{name_or_path}.yaml"
    if len(name_or_path) > MAX_NAME_LENGTH or not candidate.is_file():
        names = available_scenarios()
        hint = _hint(name_or_path, names)
        known = ", ".join(names) or "none installed"
        raise ValueError(f"unknown scenario {show(name_or_path)} ({hint}known: {known}; "
                         "lcsim scenarios describes them)")
    return candidate


def read_sections(path: Path) -> dict[str, Any]:
    """Read and structurally check a ROS 2 parameters file.

    Raises
    ------
    ValueError
        If the file is not valid YAML or not in the ``node: ros__parameters:`` format.
    """
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ValueError(f"cannot read scenario file {path}: {err.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"scenario file {path} is refused: larger than {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"scenario file {path} is not UTF-8 text (byte {err.start})") from None
    data = load_yaml(text, f"scenario file {path}")
    return check_sections(data, str(path))


def section_of(key: Any) -> str | None:
    """The section a parameters-file node key configures, or None.

    ``plant``, ``/plant`` and the wildcard ``/**/plant`` all mean the section ``plant``. The
    shipped files use the wildcard: it matches a node named ``plant`` in any namespace (``-r
    __ns:=/arm1``, ``PushRosNamespace``), where ``plant:`` would match only ``/plant`` and leave a
    namespaced node with its defaults.
    """
    if not isinstance(key, str):
        return None
    name = key[len(WILDCARD):] if key.startswith(WILDCARD) else key.removeprefix("/")
    return name if name in SECTIONS else None


def check_sections(data: Any, origin: str) -> dict[str, Any]:
    """Check the ``node: ros__parameters:`` structure; return a deep copy."""
    if not isinstance(data, Mapping) or not data:
        raise ValueError(f"scenario {origin} must map node names to 'ros__parameters', got "
                         f"{type(data).__name__} {show(data)}")
    out: dict[str, Any] = {}
    for key, body in data.items():
        sec = section_of(key)
        if sec is None:
            raise ValueError(
                f"scenario {origin}: unknown section {show(key)} (known: {', '.join(SECTIONS)}, "
                "each also as /**/NAME)"
            )
        if sec in out:
            raise ValueError(f"scenario {origin}: section '{sec}' given twice (as {show(key)})")
        if not isinstance(body, Mapping) or not isinstance(body.get("ros__parameters"), Mapping):
            raise ValueError(f"scenario {origin}: section {show(key)} needs a 'ros__parameters' "
                             "map")
        out[sec] = {"ros__parameters": copy.deepcopy(dict(body["ros__parameters"]))}
    for sec, body in out.items():
        params = body["ros__parameters"]
        joints = _joint_list(params, sec, origin)
        _check_keys(params, sec, sec, origin)
        for joint in joints:
            own = params.get(joint, {})
            if not isinstance(own, Mapping):
                raise ValueError(f"scenario {origin}: {sec}.{joint} (a joint of {sec}.joints) "
                                 f"must be a map, got {show(own)}")
            if sec in ("plant", "pid") and ({"joint_name", JOINTS_KEY} & set(own)):
                raise ValueError(f"scenario {origin}: {sec}.{joint} may not set joint_name or "
                                 "joints (the subsection's name is the joint's name)")
            _check_keys(own, sec, f"{sec}.{joint}", origin)
            shared = sorted(str(k) for k in own if sec == "plant" and k not in _PLANT_JOINT_KEYS)
            if shared:
                raise ValueError(
                    f"scenario {origin}: plant.{joint}.{shared[0]} is shared by every joint of "
                    f"the plant node (give it once, beside joints); a joint sets only "
                    f"{', '.join(sorted(_PLANT_JOINT_KEYS))}")
    return out


def _joint_list(params: Mapping[str, Any], sec: str, origin: str) -> tuple[str, ...]:
    """``params["joints"]`` checked: distinct joint names usable as ROS parameter names."""
    if JOINTS_KEY not in params:
        return ()
    joints = params[JOINTS_KEY]
    if not isinstance(joints, list | tuple) or not all(isinstance(j, str) for j in joints):
        raise ValueError(f"scenario {origin}: {sec}.joints must be a list of joint names, got "
                         f"{show(joints)}")
    for j in joints:
        if not _JOINT_NAME.fullmatch(j) or j in _KNOWN.get(sec, ()) or j == "friction":
            raise ValueError(f"scenario {origin}: {sec}.joints has {show(j)}: a joint name here "
                             "must be a ROS parameter name (letters, digits, _; starting with a "
                             "letter) and not a parameter of the section")
    if len(set(joints)) != len(joints):
        raise ValueError(f"scenario {origin}: {sec}.joints repeats a name: {show(joints)}")
    if sec == "monitor":
        return ()  # the monitor's joints only say which to watch; its keys are its own
    return tuple(joints)


def _check_keys(params: Mapping[str, Any], sec: str, where: str, origin: str) -> None:
    joints = set(params.get(JOINTS_KEY, ())) if where == sec and sec != "monitor" else set()
    for key in list(params):
        if sec == "plant" and key == "friction":
            if not isinstance(params[key], Mapping):
                raise ValueError(f"scenario {origin}: {where}.friction must be a map")
            continue
        if not isinstance(key, str):
            raise ValueError(f"scenario {origin}: keys must be names, got {where}.{show(key)}")
        if key in joints:
            continue
        if _KNOWN[sec] and key not in _KNOWN[sec]:
            hint = did_you_mean(f"{where}.{key}", [f"{where}.{k}" for k in sorted(_KNOWN[sec])])
            raise ValueError(f"scenario {origin}: unknown key '{where}.{key}'"
                             + (f" ({hint})" if hint else ""))


def joint_names(sections: Mapping[str, Any]) -> tuple[str, ...]:
    """The joints of a multi-joint scenario (``plant.joints``, JointState order); ``()`` for a
    single-joint one.

    Parameters
    ----------
    sections : mapping
        Checked sections (:func:`check_sections`, ``Scenario.sections``).
    """
    plant = sections.get("plant", {}).get("ros__parameters", {})
    return tuple(plant.get(JOINTS_KEY, ()))


def joint_sections(sections: Mapping[str, Any], joint: str) -> dict[str, Any]:
    """The single-joint sections of one joint of a multi-joint scenario.

    In each section with a ``joints`` list, the keys shared by all joints are overlaid with the
    joint's own subsection (``plant.elbow.mass`` over ``plant.mass``; a subsection's
    ``friction`` map replaces the shared one whole when it names a ``model``, else it is
    merged in), the other joints' subsections are dropped, and ``joint_name`` is the joint.
    Sections without ``joints`` are copied unchanged. The result is a single-joint scenario's
    sections (:func:`scenario_from_sections` builds and checks it).

    Raises
    ------
    ValueError
        If ``joint`` is not in ``plant.joints`` (naming the joints there).
    """
    joints = joint_names(sections)
    if joint not in joints:
        raise ValueError(f"no joint {show(joint)} in this scenario ({_hint(str(joint), joints)}"
                         f"joints: {', '.join(joints) or 'none: it is a single-joint scenario'})")
    out: dict[str, Any] = {}
    for sec, body in sections.items():
        params = copy.deepcopy(dict(body.get("ros__parameters", {})))
        listed = params.pop(JOINTS_KEY, None)
        if listed is None:
            out[sec] = {"ros__parameters": params}
            continue
        mine = params.get(joint, {}) if sec != "monitor" else {}
        merged = {k: v for k, v in params.items() if sec == "monitor" or k not in listed}
        for key, val in mine.items():
            base = merged.get(key)
            if key == "friction" and isinstance(base, Mapping) and "model" not in val:
                merged[key] = {**base, **val}
            else:
                merged[key] = copy.deepcopy(val)
        merged["joint_name"] = joint
        out[sec] = {"ros__parameters": merged}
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
            raise ValueError(f"override {show(item)} must look like SECTION.KEY=VALUE")
        lhs, rhs = item.split("=", 1)
        lhs = lhs.strip()
        if lhs.startswith("friction."):
            lhs = "plant." + lhs
        parts = lhs.split(".")
        if len(parts) < 2 or not all(parts):
            raise ValueError(f"override {show(item)} must look like SECTION.KEY=VALUE")
        sec = parts[0]
        if sec not in SECTIONS:
            raise ValueError(f"override {show(item)}: unknown section '{sec}' "
                             f"({_hint(sec, [*SECTIONS, 'friction'])}known: "
                             f"{', '.join(SECTIONS)}, or friction.KEY)")
        value = load_yaml(rhs, f"override {show(item)}") if rhs.strip() else ""
        params = out.setdefault(sec, {"ros__parameters": {}})["ros__parameters"]
        if sec != "monitor" and len(parts) >= 3 and parts[1] in params.get(JOINTS_KEY, ()):
            # SECTION.JOINT.KEY=VALUE: that joint's own value (multi-joint scenarios)
            own = params.setdefault(parts[1], {})
            if not isinstance(own, dict):
                raise ValueError(f"override {show(item)}: {sec}.{parts[1]} is not a map")
            params, label, parts = own, f"{sec}.{parts[1]}", [sec, *parts[2:]]
        else:
            label = sec
        if sec == "plant" and parts[1] == "friction":
            if len(parts) != 3:
                raise ValueError(f"override {show(item)}: use friction.KEY=VALUE")
            fr = params.setdefault("friction", {})
            if parts[2] == "model" and fr.get("model") != value:
                fr.clear()
            fr[parts[2]] = value
            continue
        key = ".".join(parts[1:])
        if _KNOWN[sec] and key not in _KNOWN[sec]:
            hint = _hint(f"{label}.{key}", [f"{label}.{k}" for k in sorted(_KNOWN[sec])])
            raise ValueError(f"override {show(item)}: unknown key '{label}.{key}' ({hint}known: "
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
        raise ValueError(f"{where}.{key} must be a number, got {where}.{key}={show(val)}")
    try:
        out = float(val)
    except OverflowError:
        raise ValueError(f"{where}.{key} must be a finite number, got {where}.{key}="
                         f"{show(val)}") from None
    if math.isnan(out) or (math.isinf(out) and not (where == "pid" and key.startswith("u_clamp"))):
        raise ValueError(f"{where}.{key} must be finite, got {where}.{key}={show(val)}")
    return out


def _text(params: Mapping[str, Any], key: str, default: str, where: str) -> str:
    val = params.get(key, default)
    if not isinstance(val, str):
        raise ValueError(f"{where}.{key} must be a string, got {where}.{key}={show(val)}")
    return val


def _positive(value: float, name: str) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {name}={value}")
    return value


_LEADING_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]* (must|is|needs)\b")


def _in(where: str, build: Any) -> Any:
    """``build()``, its ValueError given the section it is about (``pid.p must ...``)."""
    try:
        return build()
    except ValueError as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else "invalid"
        sep = "." if _LEADING_KEY.match(msg) else ": "
        raise ValueError(f"{where}{sep}{msg}") from None


def _numbers(value: Any, where: str, *, length: int | None = None) -> tuple[float, ...]:
    """A list of finite numbers (``length`` of them if given), named ``where`` in errors."""
    if not isinstance(value, list | tuple) or not value or (length and len(value) != length):
        want = f"a list of {length} numbers" if length else "a non-empty list of numbers"
        raise ValueError(f"{where} must be {want}, got {where}={show(value)}")
    out = []
    for j, c in enumerate(value):
        out.append(_num({str(j): c}, str(j), None, where))
    return tuple(out)


def _structured(cli: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """``lcsim.linear_plant``, ``lcsim.nonlinearity`` and ``lcsim.box``, shape-checked."""
    linear_plant = None
    if "linear_plant" in cli:
        lp = cli["linear_plant"]
        if not isinstance(lp, Mapping) or "num" not in lp or "den" not in lp:
            raise ValueError("lcsim.linear_plant needs 'num' and 'den' coefficient lists, got "
                             f"lcsim.linear_plant={show(lp)}")
        unknown = sorted(str(k) for k in lp if k not in ("num", "den"))
        if unknown:
            raise ValueError(f"lcsim.linear_plant: unknown key {unknown[0]!r} (known: num, den)")
        num = _numbers(lp["num"], "lcsim.linear_plant.num")
        den = _numbers(lp["den"], "lcsim.linear_plant.den")
        if den[0] == 0.0 or len(num) > len(den):
            raise ValueError("lcsim.linear_plant must be proper with a non-zero leading "
                             f"denominator coefficient, got num={list(num)}, den={list(den)}")
        linear_plant = (num, den)
    nonlinearity = None
    if "nonlinearity" in cli:
        nl_in = cli["nonlinearity"]
        if not isinstance(nl_in, Mapping) or "model" not in nl_in:
            raise ValueError("lcsim.nonlinearity needs a 'model', got "
                             f"lcsim.nonlinearity={show(nl_in)}")
        nl = dict(nl_in)
        nl_name = _text(nl, "model", "", "lcsim.nonlinearity")
        del nl["model"]
        nonlinearity = (nl_name, {str(k): _num(nl, k, None, "lcsim.nonlinearity") for k in nl})
    box = None
    if "box" in cli:
        box_in = cli["box"]
        if not isinstance(box_in, Mapping):
            raise ValueError("lcsim.box must map amplitude and omega to [lo, hi], got "
                             f"lcsim.box={show(box_in)}")
        box = {}
        for k, v in box_in.items():
            if k not in ("amplitude", "omega"):
                raise ValueError(f"lcsim.box: unknown key {show(k)} (known: amplitude, omega)")
            lo, hi = _numbers(v, f"lcsim.box.{k}", length=2)
            if not 0.0 < lo < hi:
                raise ValueError(f"lcsim.box.{k} must satisfy 0 < lo < hi, got "
                                 f"lcsim.box.{k}={show(v)}")
            box[k] = (lo, hi)
    return linear_plant, nonlinearity, box


def _typed_sections(sections: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Sections with ROS-typed values (numbers as doubles), nested or dotted keys accepted,
    structure checked (:func:`check_sections`)."""
    typed: dict[str, Any] = {}
    for sec, body in sections.items():
        params = body.get("ros__parameters", body) if isinstance(body, Mapping) else {}
        if not isinstance(params, Mapping):
            raise ValueError(f"scenario {name}: section {show(sec)} needs a 'ros__parameters' "
                             f"map, got {show(params)}")
        flat = {k: _coerce(f"{sec}.{k}", v) for k, v in flatten_params(params).items()}
        typed[sec] = {"ros__parameters": nest_params(flat)}
    return check_sections(typed, name)


def scenario_from_sections(sections: Mapping[str, Any], name: str) -> Scenario:
    """Build and validate a :class:`Scenario` from parameter sections.

    Every object the sections configure is built once, so a scenario exists only if the plant
    (with its contact-stability check), the PID gains and the monitor's detector can be made
    from it.

    Parameters
    ----------
    sections
        ``{"plant": {"ros__parameters": {...}}, "pid": ..., ...}``; nested or dotted keys.
    name
        Scenario name, for messages and reports.

    Raises
    ------
    ValueError
        Naming the first missing or invalid value (``section.key`` and the value).
    """
    secs = _typed_sections(sections, name)
    joints = joint_names(secs)
    if joints:
        raise ValueError(f"scenario {name} has {len(joints)} joints ({', '.join(joints)}): "
                         "one joint's loop is joint_sections(sections, joint) (lcsim: --joint)")
    plant = secs.get("plant", {}).get("ros__parameters", {})
    pid = secs.get("pid", {}).get("ros__parameters", {})
    cli = secs.get("lcsim", {}).get("ros__parameters", {})
    monitor = secs.get("monitor", {}).get("ros__parameters", {})

    friction = dict(plant.get("friction", {}))
    model = friction.pop("model", None)
    if model is None:
        raise ValueError("scenario is missing required parameter plant.friction.model")
    if not isinstance(model, str):
        raise ValueError(f"plant.friction.model must be a string, got plant.friction.model="
                         f"{show(model)}")
    gains_kw: dict[str, Any] = {}
    for key in _PID_FIELDS:
        if key in pid:
            if key in ("antiwindup_strategy", "derivative_on"):
                gains_kw[key] = _text(pid, key, "", "pid")
            else:
                gains_kw[key] = _num(pid, key, None, "pid")
    for key in ("p", "i", "d"):
        gains_kw.setdefault(key, 0.0)
    gains = _in("pid", lambda: PidGains(**gains_kw))
    for sec_name, sec in (("plant", plant), ("pid", pid), ("monitor", monitor)):
        if "joint_name" in sec and not _text(sec, "joint_name", "", sec_name):
            raise ValueError(f"{sec_name}.joint_name must be non-empty, got "
                             f"{sec_name}.joint_name=''")
    detector = _in("monitor", lambda: detector_settings(flatten_params(monitor)))
    _in("monitor.detector", lambda: LimitCycleDetector(**detector))

    substep = None if "substep" not in plant else _positive(
        _num(plant, "substep", None, "plant"), "plant.substep")
    linear_plant, nonlinearity, box = _structured(cli)

    joint_type = _text(plant, "joint_type", "prismatic", "plant")
    if joint_type not in JOINT_TYPES:
        raise ValueError(f"plant.joint_type must be one of {', '.join(JOINT_TYPES)}, got "
                         f"plant.joint_type={show(joint_type)}")
    scenario = Scenario(
        name=name,
        friction_model=model,
        friction_params={k: v for k, v in friction.items()},
        mass=_num(plant, "mass", 1.0, "plant"),
        control_period=_positive(
            _num(plant, "control_period", 0.005, "plant"), "plant.control_period"
        ),
        substep=substep,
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
        joint_type=joint_type,
    )
    if "description" in cli:
        _text(cli, "description", "", "lcsim")
    # Build the plant (and the plant node's settings) once so every invalid value is reported
    # now, by name.
    plant_from_parameters({**plant, "control_period": scenario.control_period})
    timeouts = {k: _num(plant, k, d, "plant")
                for k, d in (("command_timeout", 0.05), ("lockstep_timeout", 0.5))}
    _in("plant", lambda: NodeConfig(
        control_period=scenario.control_period, x0=scenario.x0, v0=scenario.v0,
        joint_name=plant.get("joint_name", "joint1"),
        clock_mode=plant.get("clock_mode", "lockstep"),
        publish_friction=plant.get("publish_friction", True), wait_for_subscribers=0,
        end_time=0.0, joint_type=joint_type, **timeouts))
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


def scenario_file_from_sections(sections: Mapping[str, Any], name: str) -> ScenarioFile:
    """Build and validate a :class:`ScenarioFile`: every joint's loop, and the sections typed
    for ROS (numbers are doubles, as in :func:`scenario_from_sections`).

    Raises
    ------
    ValueError
        As :func:`scenario_from_sections`, naming the joint whose values are invalid.
    """
    typed = _typed_sections(sections, name)
    joints = joint_names(typed)
    if not joints:
        scen = scenario_from_sections(typed, name)
        plant = scen.sections.get("plant", {}).get("ros__parameters", {})
        return ScenarioFile(name, scen.sections, {str(plant.get("joint_name", "joint1")): scen})
    loops = {j: scenario_from_sections(joint_sections(typed, j), f"{name}/{j}") for j in joints}
    return ScenarioFile(name, typed, loops)


def load_scenario_file(name_or_path: str, overrides: Sequence[str] = ()) -> ScenarioFile:
    """Load a scenario file (shipped name or path) with overrides, whole: every joint's loop.

    Overrides ``SECTION.JOINT.KEY=VALUE`` set one joint's value (``pid.elbow.p=5``).

    Raises
    ------
    ValueError
        As :func:`load_scenario`, naming the joint whose values are invalid.

    Examples
    --------
    >>> arm = load_scenario_file("arm")
    >>> arm.multi_joint, len(arm.joints) >= 3
    (True, True)
    >>> load_scenario_file("paper").joint().name
    'paper'
    """
    path = resolve_scenario_path(name_or_path)
    sections = apply_overrides(read_sections(path), overrides)
    return scenario_file_from_sections(sections, path.stem)


def load_joint_scenarios(name_or_path: str, overrides: Sequence[str] = ()) -> dict[str, Scenario]:
    """Every joint's loop of a scenario file: ``{joint: Scenario}`` in ``plant.joints`` order.

    A single-joint scenario gives ``{joint_name: scenario}``. Each joint's scenario is built and
    checked from :func:`joint_sections` (its name is ``<file stem>/<joint>``).

    Raises
    ------
    ValueError
        As :func:`load_scenario`, naming the joint whose values are invalid.
    """
    return dict(load_scenario_file(name_or_path, overrides).joints)
