"""Per-joint loop models for the monitor's prediction: a model file, our nodes, ros2_control gains.

On a real robot there is no ``plant`` or ``pid`` node of ours; the loop model of a joint (mass or
inertia, friction, PID gains, control period) then comes from two other places. A
:class:`ModelBook` combines, per joint, what three kinds of source give:

model file (:func:`read_model_file`)
    A scenario file (single- or multi-joint, the format of :mod:`lc_monitor.scenario`) naming
    each joint's mass or inertia, ``joint_type``, friction model and parameters, and optionally
    PID gains, setpoint and control period. It is what no controller knows: the mechanics.
our own nodes (``plant``, ``pid``)
    Their parameters (single-joint: they apply to ``joint_name``; multi-joint: ``joints`` plus
    ``<joint>.<key>`` over the shared keys), as the simulation runs them.
ros2_control controllers
    ``joint_trajectory_controller`` (``joints``, ``command_interfaces``, ``gains.<joint>.*``) and
    ros2_controllers' ``pid_controller`` (``dof_names``, ``command_interface``,
    ``reference_and_state_interfaces``, ``gains.<dof>.*``), plus every controller's
    ``update_rate`` [Hz].

Precedence, part by part (live values win over a file: the file may be stale, a node's
parameters are what runs):

- **mechanics** (mass/inertia, ``joint_type``, friction, ``substep``, ``external_force``,
  ``x0``, ``v0``): our ``plant`` node, else the model file. No controller knows them.
- **gains** (p, i, d, clamps, anti-windup, derivative): the first controller of
  ``controllers`` that lists the joint and runs a force loop on it, else our ``pid`` node, else
  the model file. A listed controller that lists the joint but does *not* run ``u = PID(e)`` on
  its effort (position or velocity command interfaces) means the joint has no model: the file's
  gains would describe a loop the robot does not run (remove the controller from
  ``controllers`` to use them).
- **control period**: the gains' controller's ``update_rate`` (``1 / update_rate`` s), else the
  mechanics' source's ``control_period``, else 0.005 s (said in the description).
- **setpoint**: the gains' source if it has one (our ``pid`` node, the file), else the file's
  ``pid.setpoint``, else 0; the friction-induced cycle's amplitude and period do not depend on
  it (the plant is translation invariant).

ros2_control's conventions against ours (checked in ros2_controllers' and control_toolbox's
jazzy sources): the error is ``reference - state`` as ours; with an ``effort`` command
interface the PID's output *is* the joint effort, in the same SI units as ours (N·m/rad,
N·m/(rad·s), N·m·s/rad for a revolute joint), so the gains carry over unchanged. JTC's
derivative acts on the error velocity ``v_ref - v``, i.e. ``-d v`` while it holds a position:
our ``derivative_on: measurement``. ``update_rate`` [Hz] becomes ``control_period = 1/rate``
[s]. What does not carry over is refused with the reason (the joint then has no model):
``velocity`` or ``position`` command interfaces (the PID outputs a velocity, or there is no
PID: no force loop ``u = PID(e)``), a finite integral clamp (``i_clamp*``), an error deadband,
a reference feed-forward (pid_controller with one interface). Approximations are kept in
:attr:`JointModel.notes`: the ``legacy`` anti-windup strategy (control_toolbox's default)
integrates the current error before the command where ours integrates the previous one (a
phase lead ``w T`` in the integral term, 0.3° at 1 rad/s and 200 Hz); pid_controller with a
single state interface differentiates the error by finite differences, modelled as ``-d v``.

The book is plain data and functions (no rclpy); :class:`~lc_monitor.monitor.model_feed.ModelFeed`
feeds it from the parameter services and ``/parameter_events``.

Example
-------
>>> book = ModelBook(controllers=["/jtc"])
>>> print(book.model("elbow").line)
prediction: no model for elbow (no model file; no controller gains: /jtc not reached yet)
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from friction_plant.models import make_model
from friction_plant.plant import PLANT_KEYS
from lc_monitor.params import flatten_params, nest_params
from lc_monitor.scenario import (
    JOINTS_KEY,
    joint_names,
    joint_sections,
    read_sections,
    scenario_from_sections,
    show,
)
from lc_monitor.units import Units
from lc_pid.pid import PidGains

__all__ = [
    "DEFAULT_CONTROL_PERIOD",
    "JointModel",
    "ModelBook",
    "ModelFile",
    "read_model_file",
    "resolve_node_name",
]

#: Control period used when no source gives one [s] (the scenario default).
DEFAULT_CONTROL_PERIOD = 0.005
#: Error deadbands up to this are taken as none (pid_controller's default 1e-16 only skips
#: integrating an exactly zero error); larger ones are the model's ``integrator_dead_band``.
NEGLIGIBLE_DEADBAND = 1e-12
#: Mechanics keys of the plant part (besides ``friction``); ``control_period`` is its own part.
MECHANICS_KEYS = (*PLANT_KEYS, "joint_type")
#: Gain keys of the PID part, as our ``pid`` section names them.
GAIN_KEYS = tuple(f.name for f in fields(PidGains))
# Controller parameters the book reads (besides gains.*); others never change a model.
_CONTROLLER_KEYS = frozenset({
    "joints", "command_joints", "command_interfaces", "open_loop_control", "update_rate",
    "dof_names", "reference_and_state_dof_names", "command_interface",
    "reference_and_state_interfaces", "enable_feedforward", "interface_name",
})
_NODE_NAME = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
Role = Literal["plant", "pid", "controller"]


def resolve_node_name(name: str, namespace: str = "/") -> str:
    """The fully qualified name of a node given relative to ``namespace`` or absolute.

    Parameters
    ----------
    name : str
        ``joint_trajectory_controller`` (relative: in ``namespace``) or ``/arm/jtc`` (absolute).
    namespace : str
        The resolving node's namespace (``/`` or ``/arm``).

    Raises
    ------
    ValueError
        If ``name`` is not a ROS node name (naming it).

    Examples
    --------
    >>> resolve_node_name("joint_trajectory_controller", "/arm")
    '/arm/joint_trajectory_controller'
    >>> resolve_node_name("/pid_controller", "/arm")
    '/pid_controller'
    """
    if not isinstance(name, str) or not _NODE_NAME.fullmatch(name):
        raise ValueError(f"node name must be relative (name) or absolute (/ns/name), letters, "
                         f"digits and _, got {show(name)}")
    if name.startswith("/"):
        return name
    return namespace.rstrip("/") + "/" + name


# ---------------------------------------------------------------------------- the model file
@dataclass(frozen=True)
class _FileEntry:
    """One joint of a model file, validated."""

    mechanics: dict[str, Any]          # nested plant keys (MECHANICS_KEYS + friction)
    control_period: float | None
    gains: dict[str, Any] | None       # GAIN_KEYS given (p, i, d at least), None: no gains
    setpoint: float | None
    lcsim: dict[str, Any]              # ``box`` only (a search box for the prediction)


@dataclass(frozen=True)
class ModelFile:
    """A validated model file: each joint's mechanics and, optionally, gains.

    Build it with :func:`read_model_file`.
    """

    path: Path
    entries: Mapping[str, _FileEntry] = field(repr=False)

    @property
    def label(self) -> str:
        """The file's name, as the descriptions cite it."""
        return self.path.name

    @property
    def joints(self) -> tuple[str, ...]:
        """The joints the file describes, in file order."""
        return tuple(self.entries)


def _file_error(err: ValueError, path: Path) -> ValueError:
    """A scenario loader's one-line error, reworded to name the model file."""
    msg = str(err).splitlines()[0] if str(err) else "invalid"
    for old in (f"scenario file {path}", f"scenario {path}"):
        if old in msg:
            return ValueError(msg.replace(old, f"model file {path}", 1))
    return ValueError(f"model file {path}: {msg}")


def read_model_file(path: str | Path) -> ModelFile:
    """Read and check a model file (the scenario format, one or many joints).

    A single-joint file names its joint with ``plant.joint_name``; a multi-joint one lists
    ``plant.joints`` (each joint its own subsection over the shared keys). Every joint needs
    ``mass`` (kg, or kg·m² when ``joint_type: revolute``) and ``friction.model``; PID gains are
    optional, but ``p``, ``i`` and ``d`` come together. The ``monitor`` section is ignored;
    ``lcsim`` may only carry ``duration``, ``description`` and ``box``.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    ModelFile

    Raises
    ------
    ValueError
        One line naming the file and the key: unreadable or invalid YAML, an unknown key, a
        missing ``mass`` or ``friction.model``, a bad value (as :func:`scenario_from_sections`
        reports it, with the joint).
    """
    path = Path(path)
    try:
        secs = read_sections(path)
    except ValueError as err:
        raise _file_error(err, path) from None
    where = f"model file {path}"
    if "plant" not in secs:
        raise ValueError(f"{where} has no plant section (a model file gives each joint's mass "
                         "or inertia and friction)")
    cli = secs.get("lcsim", {}).get("ros__parameters", {})
    for key in ("linear_plant", "nonlinearity"):
        if key in cli:
            raise ValueError(f"{where}: lcsim.{key} is refused (a model file describes a joint's "
                             "mass, friction and PID, not a textbook loop)")
    joints = joint_names(secs)
    pid = secs.get("pid", {}).get("ros__parameters", {})
    if joints:
        extra = [j for j in pid.get(JOINTS_KEY, ()) if j not in joints]
        if extra:
            raise ValueError(f"{where}: pid.joints has {show(extra[0])}, not in plant.joints "
                             f"({', '.join(joints)})")
        per_joint = {j: joint_sections(secs, j) for j in joints}
    else:
        name = secs["plant"]["ros__parameters"].get("joint_name")
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}: plant.joint_name is missing (a single-joint model file "
                             "names the joint it describes)")
        if pid.get("joint_name", name) != name:
            raise ValueError(f"{where}: pid.joint_name={show(pid['joint_name'])} is not "
                             f"plant.joint_name={show(name)}")
        per_joint = {name: secs}
    entries = {}
    for joint, js in per_joint.items():
        try:
            entries[joint] = _file_entry(js)
        except ValueError as err:
            msg = str(err).splitlines()[0]
            raise ValueError(f"{where}: joint {joint}: {msg}") from None
    return ModelFile(path=path, entries=entries)


def _file_entry(js: Mapping[str, Any]) -> _FileEntry:
    """One joint's single-joint sections as a :class:`_FileEntry` (ValueError naming the key)."""
    plant = dict(js["plant"]["ros__parameters"])
    pid = dict(js.get("pid", {}).get("ros__parameters", {}))
    cli = js.get("lcsim", {}).get("ros__parameters", {})
    if "mass" not in plant:
        raise ValueError("plant.mass is missing (kg, or kg·m² for a revolute joint)")
    if not isinstance(plant.get("friction"), Mapping) or "model" not in plant["friction"]:
        raise ValueError("plant.friction.model is missing")
    given = [k for k in ("p", "i", "d") if k in pid]
    if given and len(given) < 3:
        lack = next(k for k in ("p", "i", "d") if k not in pid)
        raise ValueError(f"pid.{lack} is missing (give p, i and d together, or none of them to "
                         "take the gains from a controller)")
    checked = {"plant": {"ros__parameters": plant}, "pid": {"ros__parameters": pid}}
    if "box" in cli:
        checked["lcsim"] = {"ros__parameters": {"box": cli["box"]}}
    sc = scenario_from_sections(checked, "model file")  # every value checked, by name
    mech = {k: plant[k] for k in MECHANICS_KEYS if k in plant}
    mech["friction"] = {"model": sc.friction_model, **sc.friction_params}
    gains = {k: pid[k] for k in GAIN_KEYS if k in pid} if given else None
    return _FileEntry(
        mechanics=mech,
        control_period=sc.control_period if "control_period" in plant else None,
        gains=gains,
        setpoint=sc.setpoint if "setpoint" in pid else None,
        lcsim={"box": copy.deepcopy(cli["box"])} if "box" in cli else {},
    )


# ---------------------------------------------------------------------------- joint models
@dataclass(frozen=True)
class JointModel:
    """The loop model of one joint, or why there is none.

    ``sections`` is ``{"plant": {...}, "pid": {...}}`` (nested bodies, plus ``"lcsim": {"box":
    ...}`` when the file gives a search box), what
    :func:`lc_monitor.monitor.core.predict_sections` takes; ``None`` when there is no model, and
    ``reason`` says why. ``description`` says where each part came from (one line), ``notes``
    the approximations made, ``sources`` the source of each part (``mechanics``, ``gains``,
    ``control_period``, ``setpoint``; without a model, of the parts there are).
    ``joint_type`` is the mechanics' ``joint_type`` whenever the mechanics are known (also
    without gains: the joint's units), None otherwise.
    """

    joint: str
    sections: Mapping[str, Mapping[str, Any]] | None
    description: str
    reason: str = ""
    notes: tuple[str, ...] = ()
    sources: Mapping[str, str] = field(default_factory=dict)
    joint_type: str | None = None

    @property
    def ok(self) -> bool:
        """Whether there is a model to predict with."""
        return self.sections is not None

    @property
    def line(self) -> str:
        """The start-up log line: ``prediction: elbow: ...`` or ``prediction: no model for ...``."""
        text = f"prediction: {self.description}"
        if self.notes:
            text += " [" + "; ".join(self.notes) + "]"
        return text


@dataclass(frozen=True)
class _Part:
    """One part of a joint's model and where it came from."""

    values: dict[str, Any]
    source: str
    period: float | None = None       # control period this source gives [s]
    period_source: str = ""
    setpoint: float | None = None
    notes: tuple[str, ...] = ()


class ModelBook:
    """Each joint's loop model, combined from a model file, our nodes and ros2_control.

    Parameters
    ----------
    model_file : ModelFile or None
        From :func:`read_model_file`.
    controllers : sequence of str
        Fully qualified names of the ros2_control controllers to read (:func:`resolve_node_name`),
        in order of precedence.
    plant_node, pid_node : str or None
        Fully qualified names of our own ``plant`` and ``pid`` nodes (None: none).

    Raises
    ------
    ValueError
        If a node name is given twice.

    Examples
    --------
    >>> book = ModelBook(controllers=["/jtc"])
    >>> sorted(book.on_parameters("/jtc", {"joints": ["elbow"], "command_interfaces": ["effort"],
    ...     "gains.elbow.p": 50.0, "gains.elbow.i": 10.0, "gains.elbow.d": 2.0}))
    ['elbow']
    >>> book.model("elbow").reason
    'no model file'
    """

    def __init__(self, *, model_file: ModelFile | None = None, controllers: Sequence[str] = (),
                 plant_node: str | None = None, pid_node: str | None = None) -> None:
        roles: dict[str, Role] = {}
        for name, role in [*((c, "controller") for c in controllers),
                           (plant_node, "plant"), (pid_node, "pid")]:
            if name is None:
                continue
            if name in roles:
                raise ValueError(f"node {show(name)} given twice (as {roles[name]} and {role})")
            roles[name] = role  # type: ignore[assignment]
        self._roles = roles
        self._controllers = tuple(c for c, r in roles.items() if r == "controller")
        self._file = model_file
        self._params: dict[str, dict[str, Any]] = {}
        self._watched: tuple[str, ...] = ()
        self._models: dict[str, JointModel] = {}
        self._refresh()

    # ---------------------------------------------------------------- inputs
    @property
    def sources(self) -> dict[str, Role]:
        """The nodes to read: fully qualified name -> ``plant``, ``pid`` or ``controller``."""
        return dict(self._roles)

    @property
    def model_file(self) -> ModelFile | None:
        """The model file in use."""
        return self._file

    def set_model_file(self, model_file: ModelFile | None) -> frozenset[str]:
        """Use another model file (None: none); return the joints whose model changed."""
        self._file = model_file
        return self._refresh()

    def watch(self, joints: Iterable[str]) -> frozenset[str]:
        """Also keep models of these joints (the ones the monitor watches); return the joints
        whose model is new or changed."""
        self._watched = tuple(dict.fromkeys(str(j) for j in joints))
        return self._refresh()

    def on_parameters(self, node: str, params: Mapping[str, Any],
                      deleted: Iterable[str] = ()) -> frozenset[str]:
        """Merge parameters of a source node (a fetch or a parameter event).

        Parameters
        ----------
        node : str
            Fully qualified node name; parameters of nodes not in :attr:`sources` are ignored.
        params : mapping
            New or changed parameters, flat ROS names (``gains.elbow.p``) or nested.
        deleted : iterable of str
            Names of parameters the node no longer has.

        Returns
        -------
        frozenset of str
            The joints whose model changed (empty when nothing that matters did).
        """
        role = self._roles.get(node)
        if role is None:
            return frozenset()
        first = node not in self._params  # "not reached yet" ends even if nothing matters
        cur = self._params.setdefault(node, {})
        before = dict(cur)
        for key in deleted:
            cur.pop(key, None)
        for key, val in flatten_params(params).items():
            if role == "controller" and key not in _CONTROLLER_KEYS \
                    and not key.startswith("gains."):
                continue  # constraints, interpolation, ...: never part of a loop model
            if key.startswith("qos_overrides."):
                continue
            cur[key] = val
        if cur == before and not first:
            return frozenset()
        return self._refresh()

    def reached(self, node: str) -> bool:
        """Whether ``node`` has given its parameters (a fetch answered or an event came)."""
        return node in self._params

    # ---------------------------------------------------------------- outputs
    @property
    def joints(self) -> tuple[str, ...]:
        """Every joint some source describes, plus the watched ones (file order first)."""
        found: dict[str, None] = {}
        if self._file is not None:
            found.update(dict.fromkeys(self._file.joints))
        for node in self._controllers:
            found.update(dict.fromkeys(_controller_joints(self._params.get(node, {}))))
        for role in ("plant", "pid"):
            node = self._node_of(role)
            if node is not None:
                found.update(dict.fromkeys(_own_joints(self._params.get(node, {}))))
        found.update(dict.fromkeys(self._watched))
        return tuple(found)

    def model(self, joint: str) -> JointModel:
        """The model of ``joint`` (or why there is none)."""
        cached = self._models.get(joint)
        return cached if cached is not None else self._compute(joint)

    def models(self) -> dict[str, JointModel]:
        """The model of every joint in :attr:`joints`."""
        return {j: self.model(j) for j in self.joints}

    def unmatched(self, present: Iterable[str]) -> list[str]:
        """One warning per model-file joint that is not among ``present`` (the JointState's
        names), with a close match when there is one."""
        names = list(present)
        if self._file is None:
            return []
        out = []
        for joint in self._file.joints:
            if joint in names:
                continue
            close = difflib.get_close_matches(joint, names, n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            out.append(f"model file {self._file.label} describes {joint}, which is not in "
                       f"joint_states (joints there: {', '.join(names) or 'none'}){hint}")
        return out

    # ---------------------------------------------------------------- combination
    def _node_of(self, role: Role) -> str | None:
        return next((n for n, r in self._roles.items() if r == role), None)

    def _refresh(self) -> frozenset[str]:
        new = {j: self._compute(j) for j in self.joints}
        changed = {j for j in new if self._models.get(j) != new[j]}
        changed |= {j for j in self._models if j not in new}
        self._models = new
        return frozenset(changed)

    def _compute(self, joint: str) -> JointModel:
        mech, mech_why = self._mechanics(joint)
        gains, gains_why = self._gains(joint)
        kind = mech.values.get("joint_type") if mech is not None else None
        kind = kind if isinstance(kind, str) else None
        if mech is None or gains is None:
            why = "; ".join(w for w in (mech_why, gains_why) if w)
            have = {k: p.source for k, p in (("mechanics", mech), ("gains", gains)) if p}
            return JointModel(joint, None, f"no model for {joint} ({why})", reason=why,
                              sources=have, joint_type=kind)
        entry = self._file.entries.get(joint) if self._file is not None else None
        if gains.period is not None:
            period, period_src = gains.period, gains.period_source
        elif mech.period is not None:
            period, period_src = mech.period, mech.source
        else:
            period, period_src = DEFAULT_CONTROL_PERIOD, "default"
        if gains.setpoint is not None:
            setpoint, sp_src = gains.setpoint, gains.source
        elif entry is not None and entry.setpoint is not None:
            setpoint, sp_src = entry.setpoint, self._file.label if self._file else ""
        else:
            setpoint, sp_src = 0.0, "default"
        sections: dict[str, dict[str, Any]] = {
            "plant": {**copy.deepcopy(mech.values), "control_period": period},
            "pid": {**gains.values, "setpoint": setpoint},
        }
        if entry is not None and entry.lcsim:
            sections["lcsim"] = copy.deepcopy(entry.lcsim)
        try:  # the combination must make a loop (e.g. the substep must fit the period)
            sc = scenario_from_sections({k: {"ros__parameters": v} for k, v in sections.items()},
                                        f"model of {joint}")
        except ValueError as err:
            why = f"the combined model is invalid: {str(err).splitlines()[0]}"
            return JointModel(joint, None, f"no model for {joint} ({why})", reason=why,
                              sources={"mechanics": mech.source, "gains": gains.source},
                              joint_type=kind)
        units = Units.of(sc.joint_type)
        inertia = "inertia" if sc.joint_type == "revolute" else "mass"
        g = sc.gains
        desc = (f"{joint}: {inertia} {sc.mass:.4g}{units.suffix('mass')} + {sc.friction_model} "
                f"friction from {mech.source}; gains p={g.p:.4g}, i={g.i:.4g}, d={g.d:.4g} "
                f"from {gains.source}; period {period * 1e3:.4g} ms "
                f"({period_src if period_src != 'default' else 'default: no source gives one'})")
        return JointModel(
            joint, sections, desc, notes=(*mech.notes, *gains.notes),
            sources={"mechanics": mech.source, "gains": gains.source,
                     "control_period": period_src, "setpoint": sp_src},
            joint_type=kind)

    def _mechanics(self, joint: str) -> tuple[_Part | None, str]:
        node = self._node_of("plant")
        if node is not None and node in self._params:
            body = _own_body(self._params[node], joint, "plant")
            if body is not None:
                mech = {k: body[k] for k in MECHANICS_KEYS if k in body}
                mech["friction"] = _model_friction(body.get("friction", {}))
                period = body.get("control_period")
                return _Part(mech, node, period=period if isinstance(period, float) else None), ""
        if self._file is None:
            return None, "no model file"
        entry = self._file.entries.get(joint)
        if entry is None:
            return None, "no model file entry"
        return _Part(copy.deepcopy(entry.mechanics), self._file.label,
                     period=entry.control_period), ""

    def _gains(self, joint: str) -> tuple[_Part | None, str]:
        refusals, unread = [], []
        for node in self._controllers:
            if node not in self._params:
                unread.append(node)
                continue
            got = _controller_part(node, self._params[node], joint)
            if isinstance(got, _Part):
                return got, ""
            if got is not None:
                refusals.append(got)
        if refusals:
            return None, "; ".join(refusals)
        node = self._node_of("pid")
        if node is not None and node in self._params:
            body = _own_body(self._params[node], joint, "pid")
            if body is not None:
                sp = body.get("setpoint")
                return _Part({k: body[k] for k in GAIN_KEYS if k in body}, node,
                             setpoint=sp if isinstance(sp, float) else None), ""
        entry = self._file.entries.get(joint) if self._file is not None else None
        if entry is not None and entry.gains is not None:
            return _Part(dict(entry.gains), self._file.label if self._file else "",
                         setpoint=entry.setpoint), ""
        detail = [f"{n} not reached yet" for n in unread]
        listed = [n for n in self._controllers if n in self._params]
        detail += [f"{n} does not list {joint}" for n in listed]
        return None, "no controller gains" + (": " + ", ".join(detail) if detail else "")


# ---------------------------------------------------------------------------- our own nodes
def _names(value: Any) -> list[str] | None:
    """A parameter that should be a list of names, or None if it is not one."""
    if isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
        return list(value)
    return None


def _own_joints(params: Mapping[str, Any]) -> list[str]:
    joints = _names(params.get(JOINTS_KEY))
    if joints:
        return joints
    name = params.get("joint_name")
    return [name] if isinstance(name, str) and name else []


def _own_body(params: Mapping[str, Any], joint: str, sec: str) -> dict[str, Any] | None:
    """Our ``plant`` or ``pid`` node's parameters for ``joint`` (nested), None if it does not
    run that joint: single-joint by ``joint_name``, multi-joint by ``joints`` + ``<joint>.*``."""
    joints = _names(params.get(JOINTS_KEY))
    if not joints:
        if params.get("joint_name") != joint:
            return None
        return nest_params({k: v for k, v in params.items() if k != "joint_name"})
    if joint not in joints:
        return None
    nested = nest_params({k: v for k, v in params.items() if k != "joint_name"})
    secs = {"plant": {"ros__parameters": {JOINTS_KEY: joints}},
            sec: {"ros__parameters": nested}}
    return dict(joint_sections(secs, joint)[sec]["ros__parameters"])


def _model_friction(friction: Any) -> dict[str, Any]:
    """The friction map without the parameters of models other than the configured one (our
    plant node declares every model's parameters)."""
    if not isinstance(friction, Mapping):
        return {}
    fr = dict(friction)
    try:
        known = set(make_model(str(fr.get("model"))).params)
    except ValueError:
        return fr  # unknown model: the scenario check names it
    return {k: v for k, v in fr.items() if k == "model" or k in known}


# ---------------------------------------------------------------------------- ros2_control
def _controller_joints(params: Mapping[str, Any]) -> list[str]:
    """The joints a controller's parameters name (JTC ``joints``; pid_controller's state dofs)."""
    if "dof_names" in params:
        return _names(params.get("reference_and_state_dof_names")) \
            or _names(params.get("dof_names")) or []
    return _names(params.get("joints")) or []


def _controller_part(node: str, params: Mapping[str, Any], joint: str) -> _Part | str | None:
    """Gains for ``joint`` from a controller, the reason they do not make our loop, or None if
    the controller does not name the joint."""
    if "dof_names" in params:
        return _pid_controller_part(node, params, joint)
    if "interface_name" in params and joint in (_names(params.get("joints")) or []):
        # forward_command_controller (effort_controllers/JointGroupEffortController, ...)
        return (f"{node} forwards {params['interface_name'] or '?'} commands (interface_name): "
                f"it runs no PID on {joint}")
    if "joints" in params:
        return _jtc_part(node, params, joint)
    return None


def _update_rate(node: str, params: Mapping[str, Any]) -> tuple[float | None, str]:
    rate = params.get("update_rate")
    if isinstance(rate, int | float) and not isinstance(rate, bool) and rate > 0:
        return 1.0 / float(rate), f"{node} update_rate {rate:g} Hz"
    return None, ""


def _jtc_part(node: str, params: Mapping[str, Any], joint: str) -> _Part | str | None:
    """joint_trajectory_controller: a PID on the position error only with a single ``effort``
    (force loop) or ``velocity`` (velocity loop) command interface."""
    joints = _names(params.get("joints")) or []
    if joint not in joints:
        return None
    commanded = _names(params.get("command_joints")) or []
    if commanded and joint not in commanded:
        return (f"{node} lists {joint} in joints but commands {', '.join(commanded)} "
                f"(command_joints): no PID of it acts on {joint}")
    itfs = _names(params.get("command_interfaces"))
    if itfs is None:
        return (f"{node} has no command_interfaces yet: cannot tell whether its PID outputs an "
                "effort")
    shown = f"command_interfaces [{', '.join(itfs)}]"
    if itfs == ["velocity"] and not params.get("open_loop_control", False):
        return (f"{node} commands velocity ({shown}): its PID outputs a velocity, not an effort, "
                f"so the force loop u = PID(e) does not hold for {joint}")
    if itfs != ["effort"]:
        return (f"{node} sends the trajectory itself ({shown}): no PID acts on {joint}'s effort "
                "(its gains are unused)")
    got = _ros2_control_gains(node, params, joint, derivative_on="measurement")
    if isinstance(got, str):
        return got
    values, notes = got
    ff = params.get(f"gains.{joint}.ff_velocity_scale", 0.0)
    if isinstance(ff, float) and ff != 0.0:
        notes += ("ff_velocity_scale acts on the reference velocity: none while holding",)
    period, period_src = _update_rate(node, params)
    return _Part(values, node, period=period, period_source=period_src, notes=notes)


def _pid_controller_part(node: str, params: Mapping[str, Any], joint: str) -> _Part | str | None:
    """ros2_controllers' pid_controller: our loop when it writes ``effort`` from a ``position``
    reference and state."""
    dofs = _names(params.get("dof_names")) or []
    states = _names(params.get("reference_and_state_dof_names")) or dofs
    if joint not in states:
        return None
    if len(states) != len(dofs):
        return (f"{node}: reference_and_state_dof_names and dof_names differ in length, cannot "
                f"tell which dof controls {joint}")
    dof = dofs[states.index(joint)]
    itf = params.get("command_interface")
    if itf != "effort":
        return (f"{node} writes {dof}/{itf or '?'} (command_interface): its PID output is not an "
                f"effort, so the force loop u = PID(e) does not hold for {joint}")
    refs = _names(params.get("reference_and_state_interfaces")) or []
    if not refs or refs[0] != "position":
        return (f"{node} controls {refs[0] if refs else '?'} (reference_and_state_interfaces "
                f"[{', '.join(refs)}]): not a position loop")
    two = len(refs) == 2
    got = _ros2_control_gains(node, params, dof, derivative_on="measurement" if two else "error")
    if isinstance(got, str):
        return got
    values, notes = got
    if not two:
        notes += ("derivative by position differences (one state interface), modelled as -d v",)
    ffg = params.get(f"gains.{dof}.feedforward_gain", 0.0)
    if params.get("enable_feedforward", False) and isinstance(ffg, float) and ffg != 0.0:
        if not two:
            return (f"{node}: the feed-forward gains.{dof}.feedforward_gain={ffg:g} x reference "
                    "(enable_feedforward) is not modelled")
        notes += ("feed-forward acts on the reference velocity: none while holding",)
    period, period_src = _update_rate(node, params)
    return _Part(values, node, period=period, period_source=period_src, notes=notes)


def _ros2_control_gains(node: str, params: Mapping[str, Any], dof: str, *,
                        derivative_on: str) -> tuple[dict[str, Any], tuple[str, ...]] | str:
    """Our PID keys from ``gains.<dof>.*`` (control_toolbox's PID), or why they do not map."""
    pre = f"gains.{dof}."
    raw = {k[len(pre):]: v for k, v in params.items() if k.startswith(pre)}
    lack = [k for k in ("p", "i", "d") if k not in raw]
    if lack:
        return f"{node} has no {pre}{lack[0]} yet"
    num: dict[str, float] = {}
    for key in ("p", "i", "d", "u_clamp_min", "u_clamp_max", "i_clamp", "i_clamp_max",
                "i_clamp_min", "tracking_time_constant", "error_deadband"):
        if key in raw:
            val = raw[key]
            if isinstance(val, bool) or not isinstance(val, int | float):
                return f"{node}: {pre}{key} must be a number, got {show(val)}"
            num[key] = float(val)
    notes: tuple[str, ...] = ()
    # JTC: i_clamp_max/min win over the deprecated symmetric i_clamp when finite
    i_clamp = num.get("i_clamp", math.inf)
    i_max = num.get("i_clamp_max", math.inf)
    i_min = num.get("i_clamp_min", -math.inf)
    i_max = i_max if math.isfinite(i_max) else i_clamp
    i_min = i_min if math.isfinite(i_min) else -i_clamp
    i_gain = num["i"]
    if i_max == 0.0 and i_min == 0.0:
        i_gain = 0.0  # the integral term is clamped to zero: no integral action at all
        notes += (f"{pre}i_clamp_* = 0: the integral term is held at 0 (modelled as i = 0)",)
    elif math.isfinite(i_max) or math.isfinite(i_min):
        name = "i_clamp_max" if math.isfinite(num.get("i_clamp_max", math.inf)) else (
            "i_clamp_min" if math.isfinite(num.get("i_clamp_min", -math.inf)) else "i_clamp")
        return (f"{node}: the integral clamp {pre}{name}={num[name]:g} is not modelled (it "
                "bounds the integral term)")
    deadband = num.get("error_deadband", 0.0)
    if deadband < 0.0:
        return f"{node}: {pre}error_deadband must be >= 0, got {pre}error_deadband={deadband:g}"
    strategy = raw.get("antiwindup_strategy", "legacy")  # absent: a release before strategies
    if strategy == "legacy":
        strategy = "none"
        notes += ("legacy anti-windup integrates the current error before the command (ours the "
                  "previous one): a phase lead w T in the integral term",)
    values: dict[str, Any] = {"p": num["p"], "i": i_gain, "d": num["d"],
                              "antiwindup_strategy": strategy, "derivative_on": derivative_on}
    if deadband > NEGLIGIBLE_DEADBAND:
        # control_toolbox skips the sample's whole integral increment where |e| <= b; ours
        # where |e| < b: the same law but on the band's edge
        values["integrator_dead_band"] = deadband
        notes += (f"{pre}error_deadband={deadband:g}: the integral is held where |e| <= "
                  f"{deadband:g} (modelled as integrator_dead_band)",)
    for key in ("u_clamp_min", "u_clamp_max", "tracking_time_constant"):
        if key in num:
            values[key] = num[key]
    try:
        PidGains(**values)
    except ValueError as err:
        return f"{node}: {pre}{str(err).splitlines()[0]}"
    return values, notes
