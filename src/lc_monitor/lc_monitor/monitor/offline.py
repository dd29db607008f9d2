"""Offline analysis of a recorded bag: the online monitor's measurement and prediction, again.

:func:`analyze_joints` reads a rosbag2 MCAP bag without ROS (:mod:`lc_monitor.recording.reader`),
picks a ``sensor_msgs/msg/JointState`` topic and replays every joint (or the ones asked for)
through the container the monitor node runs, :class:`lc_monitor.monitor.joints.JointMonitors`:
one decode per message, one :class:`~lc_monitor.monitor.core.MonitorCore` per joint, positions
stamped by their header stamps (the receive time when a stamp is zero).

Each joint's loop model is rebuilt as the node builds it, by a
:class:`~lc_monitor.monitor.joint_models.ModelBook` with the monitor's recorded settings
(``plant_node``, ``controller_node``, ``controllers``, ``model_file`` when that file is readable
here): our plant and pid nodes' parameters are the scenario stored in the bag (``lcsim_scenario``,
single- or multi-joint, over the nodes' defaults the book reads) or the one given by the caller,
and every parameter change recorded on ``/parameter_events`` (of those nodes, of the
controllers, a new ``model_file`` of the monitor) is applied at its place in the log-time order.
A recorded ``robot_description`` and the monitor's ``joint_types`` give the units; its
``detector.*`` and ``hunting.*`` declarations the detector's and the classifier's settings.

References: the monitor publishes each reference it applied, with the stamp of the sample after
which it applied (``<monitor>/applied_reference``); when the bag holds that log, each joint's
core gets the same references before the same samples. Without it, a recorded reference topic
(the monitor's ``reference_topic``, or the one asked for) is replayed in log-time order, as the
node takes it on arrival.

The monitor's own statuses (``/diagnostics``, one per joint, named ``<node>: <joint>``, with the
key/values ``samples`` and ``last_stamp_ns``) are read first; whenever a joint's offline core has
consumed the same samples up to the same stamp, its status is compared with the published one,
so for our own bags the result says "offline == online" or lists the differences.

What is compared is what the data and the parameters determine: every key/value, and the level
when the online one is OK or WARN (the data's verdict). ERROR and STALE depend on when messages
arrived at the monitor, which a recording does not reproduce: such statuses are counted
(``online_levels``) and their key/values compared, their level is not. A ``joint_type`` one
side does not know (offline: no URDF or parameter recorded; online: not fetched yet) is not a
difference either, nor is a prediction one side has no model for (online: before the model's
sources answered; offline: a robot's controller gains, which only their parameter services
told the node): such statuses are counted.

:func:`analyze_bag` is the one-joint view (the joint asked for, else the scenario's
``monitor.joint_name``, else the first joint). A bag from elsewhere (a robot) works the same:
without a scenario the analysis is measurement only. The HTML report of a result is
:func:`lc_monitor.app.bag_report.write_report`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from friction_plant.cdr import JointStateDecoder
from lc_monitor.params import flatten_params
from lc_monitor.recording.reader import Bag, BagError, open_bag

__all__ = [
    "JOINT_STATE",
    "AnalysisResult",
    "BagAnalysis",
    "OnlineStatus",
    "analyze_bag",
    "analyze_joints",
    "iter_offline_statuses",
    "parameter_value",
    "scenario_from_bag",
]

JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
DIAGNOSTICS = "/diagnostics"
PARAMETER_EVENTS = "/parameter_events"
# Relative tolerance for comparing numbers the monitor published as text.
TEXT_RTOL = 1e-9
# A gap in the samples: consecutive stamps further apart than this many median intervals.
GAP_FACTOR = 1.5
LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")  # diagnostic_msgs levels 0..3
# The monitor's status of the stream while it watches every joint and knows none yet.
ALL_JOINTS = "(all joints)"
# Keys compared only when both sides know them (configuration learnt at some point, not data).
_KNOWN_ONLY = frozenset({"joint_type"})


@dataclass(frozen=True)
class OnlineStatus:
    """One status the online monitor published on ``/diagnostics``."""

    log_time_ns: int
    name: str
    level: int
    message: str
    values: dict[str, str]
    hardware_id: str = ""

    @property
    def joint(self) -> str:
        """The joint: the status name after ``": "`` (``/arm1/monitor: elbow``; older monitors
        named it ``lc_monitor: <joint>``), else the hardware_id (a node name has no ``:``)."""
        _node, sep, joint = self.name.partition(": ")
        return joint if sep else self.hardware_id

    @property
    def node(self) -> str:
        """The monitor node that published it (the status name before ``": "``)."""
        node, sep, _ = self.name.partition(": ")
        return node if sep else ""

    @property
    def samples(self) -> int | None:
        """``samples`` key/value (the number of samples the monitor had consumed)."""
        return _int_or_none(self.values.get("samples"))

    @property
    def last_stamp_ns(self) -> int | None:
        """``last_stamp_ns`` key/value (stamp of the last sample consumed)."""
        return _int_or_none(self.values.get("last_stamp_ns"))

    @property
    def level_name(self) -> str:
        """``OK``, ``WARN``, ``ERROR``, ``STALE`` (or the number of an unknown level)."""
        return LEVEL_NAMES[self.level] if 0 <= self.level < len(LEVEL_NAMES) else str(self.level)


@dataclass
class AnalysisResult:
    """What the analysis found for one joint. ``offline`` is the final status of its core."""

    bag: str
    topic: str
    joint: str
    samples: int
    first_stamp_ns: int | None
    last_stamp_ns: int | None
    scenario_name: str | None
    scenario_source: str | None  # "bag", "file" or None
    parameter_changes: int
    offline: dict[str, Any]
    online: dict[str, Any] | None
    online_statuses: int
    compared: int
    mismatches: list[str]
    unmatched: int  # online statuses not compared (more samples than the bag holds, no key)
    truncated: bool
    core: str  # which core produced `offline`
    pending_predictions: int = 0  # compared statuses whose online prediction was pending
    gaps: int = 0  # holes in the sample stamps (an interval > GAP_FACTOR x the median one)
    longest_gap_s: float = 0.0  # the longest such interval [s] (0 without gaps)
    recording: dict[str, Any] | None = None  # the recorder's drop accounting, when it wrote one
    gap_after: NDArray[np.int64] = field(repr=False,
                                         default_factory=lambda: np.empty(0, dtype=np.int64))
    stale_predictions: int = 0  # ... or still that of the parameters before a change
    offline_without_model: int = 0  # compared statuses whose offline core had no model
    model: str = ""  # the offline model of the joint at the end (the log line the node writes)
    reference: str | None = None  # where its references came from (a topic), None: none
    references: int = 0  # references applied to its core
    online_levels: dict[str, int] = field(default_factory=dict)  # statuses per online level
    levels_not_compared: int = 0  # compared statuses whose level was ERROR/STALE (receipt time)
    t: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.empty(0))
    x: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.empty(0))
    v: NDArray[np.float64] | None = field(repr=False, default=None)
    effort: NDArray[np.float64] | None = field(repr=False, default=None)
    friction: NDArray[np.float64] | None = field(repr=False, default=None)
    scenario: Any = field(repr=False, default=None)
    status_object: Any = field(repr=False, default=None)

    @property
    def equal(self) -> bool | None:
        """True when every compared online status equals the offline one; None: nothing compared."""
        if self.compared == 0:
            return None
        return not self.mismatches

    @property
    def units(self) -> Any:
        """The joint's :class:`~lc_monitor.units.Units`: its scenario's, else those of the joint
        type the analysis found, else unknown."""
        from lc_monitor.units import Units, joint_type_of

        if self.scenario is not None:
            return self.scenario.units
        jt = joint_type_of(str(self.offline.get("joint_type") or ""))
        return Units.of(jt) if jt else Units.unknown()

    @property
    def dropped(self) -> int:
        """Messages the recorder counted as dropped (all topics; 0 without its accounting)."""
        return int(self.recording.get("dropped_total", 0)) if self.recording else 0

    @property
    def complete(self) -> bool:
        """No gap in the sample stamps and no message dropped by the recorder."""
        return self.gaps == 0 and self.dropped == 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no sample arrays)."""
        return {
            "bag": self.bag, "topic": self.topic, "joint": self.joint, "samples": self.samples,
            "first_stamp_ns": self.first_stamp_ns, "last_stamp_ns": self.last_stamp_ns,
            "duration": (None if self.first_stamp_ns is None or self.last_stamp_ns is None
                         else (self.last_stamp_ns - self.first_stamp_ns) * 1e-9),
            "scenario": self.scenario_name, "scenario_source": self.scenario_source,
            "parameter_changes": self.parameter_changes, "core": self.core,
            "offline": self.offline, "online": self.online,
            "online_statuses": self.online_statuses, "compared": self.compared,
            "offline_equals_online": self.equal, "mismatches": list(self.mismatches),
            "unmatched_online_statuses": self.unmatched,
            "online_predictions_pending": self.pending_predictions,
            "online_predictions_stale": self.stale_predictions,
            "offline_predictions_without_model": self.offline_without_model,
            "model": self.model, "reference": self.reference, "references": self.references,
            "online_levels": dict(self.online_levels),
            "online_levels_not_compared": self.levels_not_compared,
            "gaps": self.gaps, "longest_gap_s": self.longest_gap_s,
            "recording_drops": self.recording, "complete": self.complete,
            "truncated": self.truncated,
        }


@dataclass
class BagAnalysis:
    """What :func:`analyze_joints` found: one :class:`AnalysisResult` per joint with samples.

    ``primary`` is the joint of the one-joint view (:func:`analyze_bag`'s choice);
    ``without_samples`` the joints watched or published that yielded no sample;
    ``online_only`` the joints the monitor published statuses of that the topic never carried
    (a misspelled joint: online ERROR), by joint.
    """

    bag: str
    topic: str
    primary: str
    joints: dict[str, AnalysisResult]
    without_samples: list[str] = field(default_factory=list)
    online_only: dict[str, list[OnlineStatus]] = field(default_factory=dict)
    not_followed: int = 0  # joints beyond JointMonitors' max_joints
    truncated: bool = False
    recording: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)  # what could not be rebuilt, one line each

    @property
    def result(self) -> AnalysisResult:
        """The primary joint's result."""
        return self.joints[self.primary]

    @property
    def equal(self) -> bool | None:
        """False when any joint differs; True when some were compared and none differs."""
        verdicts = [r.equal for r in self.joints.values() if r.equal is not None]
        return None if not verdicts else all(verdicts)

    @property
    def complete(self) -> bool:
        """Every joint complete (no gap, no recorder drop)."""
        return all(r.complete for r in self.joints.values())

    def to_dict(self) -> dict[str, Any]:
        """The primary joint's summary (the one-joint JSON) with every joint's under ``joints``."""
        out = self.result.to_dict()
        out.update(
            joints={j: r.to_dict() for j, r in self.joints.items()},
            joints_without_samples=list(self.without_samples),
            online_only_joints={j: _online_summary(sts) for j, sts in self.online_only.items()},
            joints_not_followed=self.not_followed,
            joints_equal=self.equal, joints_complete=self.complete, notes=list(self.notes))
        return out


def _online_summary(statuses: Sequence[OnlineStatus]) -> dict[str, Any]:
    last = statuses[-1]
    return {"statuses": len(statuses), "level": last.level_name, "message": last.message,
            "samples": last.samples}


def _int_or_none(text: str | None) -> int | None:
    if text is None:
        return None
    try:
        return int(str(text).strip())
    except ValueError:
        try:
            f = float(text)
        except ValueError:
            return None
        return int(f) if math.isfinite(f) and f == int(f) else None


# -- parameters
def parameter_value(value: Any) -> Any:
    """The Python value of a decoded ``rcl_interfaces/msg/ParameterValue`` (None when unset)."""
    kind = int(getattr(value, "type", 0))
    field_by_type = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                     5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                     8: "double_array_value", 9: "string_array_value"}
    name = field_by_type.get(kind)
    if name is None:
        return None
    out = getattr(value, name)
    if kind >= 5:
        return list(out)
    return out


def _stored_sections(bag: Bag) -> tuple[dict[str, Any], str] | None:
    """The checked sections of the scenario stored in the bag and its name, or None.

    Raises
    ------
    BagError
        When the stored text is not a valid scenario.
    """
    text = bag.scenario_yaml
    if not text:
        return None
    from lc_monitor.scenario import check_sections

    m = re.search(r"lcsim scenario '([^']+)'", text)
    name = m.group(1) if m else Path(str(bag.path)).name
    try:
        sections = check_sections(yaml.safe_load(text), name)
    except (yaml.YAMLError, ValueError, TypeError, AttributeError) as err:
        raise BagError(f"bag {bag.path}: stored scenario is invalid: {err}") from None
    return sections, name


def _joint_scenarios(sections: Mapping[str, Any], name: str, origin: str) -> dict[str, Any]:
    """``{joint: Scenario}`` of checked sections: each joint of a multi-joint scenario, or the
    single joint's (its ``plant.joint_name``)."""
    from lc_monitor.scenario import joint_names, joint_sections, scenario_from_sections

    try:
        joints = joint_names(sections)
        if not joints:
            scen = scenario_from_sections(sections, name)
            plant = scen.sections.get("plant", {}).get("ros__parameters", {})
            return {str(plant.get("joint_name", "joint1")): scen}
        return {j: scenario_from_sections(joint_sections(sections, j), f"{name}/{j}")
                for j in joints}
    except (ValueError, TypeError, AttributeError) as err:
        raise BagError(f"{origin}: stored scenario is invalid: {err}") from None


def scenario_from_bag(bag: Bag) -> tuple[Any, str] | None:
    """The single-joint scenario stored in the bag, as ``(Scenario, name)``, or None when it has
    none (a multi-joint one: :func:`analyze_joints` splits it per joint).

    Raises
    ------
    BagError
        When the stored text is not a valid single-joint scenario.
    """
    found = _stored_sections(bag)
    if found is None:
        return None
    from lc_monitor.scenario import scenario_from_sections

    sections, name = found
    try:
        return scenario_from_sections(sections, name), name
    except ValueError as err:
        raise BagError(f"bag {bag.path}: stored scenario is invalid: {err}") from None


# -- the core
def _as_dict(obj: Any) -> dict[str, Any]:
    if obj is None:
        return {}
    if isinstance(obj, Mapping):
        return dict(obj)
    if hasattr(obj, "to_dict"):
        return dict(obj.to_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    return {"value": obj}


# What our plant and pid nodes declare beside a scenario's values that the model book reads
# (friction_plant/node.py, lc_pid/node.py): a single-joint node's joint_name, the plant's
# joint_type.
_NODE_DEFAULTS = {"plant": {"joint_type": "prismatic", "joint_name": "joint1"},
                  "pid": {"joint_name": "joint1"}}
# The monitor's defaults of the settings that name the model's sources (monitor/node.py).
_SOURCE_DEFAULTS = {"plant_node": "plant", "controller_node": "pid", "controllers": [],
                    "model_file": ""}
APPLIED_REFERENCE = "applied_reference"  # the monitor's log of applied references (~/...)
FLOAT64 = "std_msgs/msg/Float64"


def _detector(monitor_params: Mapping[str, Any], declared: Mapping[str, Any]) -> dict[str, Any]:
    """Detector settings the online monitor used: its recorded declarations, else the
    scenario's ``monitor.detector.*`` over the node's defaults."""
    from lc_monitor.monitor import core as monitor_core

    det = dict(monitor_core.NODE_DETECTOR_DEFAULTS)
    det.update(monitor_core.detector_config(flatten_params(monitor_params)))
    det.update(monitor_core.detector_config(
        {k: v for k, v in declared.items() if k.startswith("detector.")}))
    return det


def _hunting(monitor_params: Mapping[str, Any], declared: Mapping[str, Any]) -> dict[str, float]:
    """Classifier settings the online monitor used: its recorded ``hunting.*`` declarations,
    else the scenario's ``monitor.hunting.*`` over the node's defaults (bad ones: the node
    refused to start with them, so they are not what it ran)."""
    from lc_monitor.hunting import hunting_settings
    from lc_monitor.monitor.core import NODE_HUNTING_DEFAULTS

    out = dict(NODE_HUNTING_DEFAULTS)
    for params in (flatten_params(monitor_params), declared):
        try:
            out.update(hunting_settings({k: v for k, v in params.items()
                                         if str(k).startswith("hunting.")}))
        except ValueError:
            pass
    return out


def _node_parameters(sections: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """What our plant and pid nodes report when started with these scenario sections: their
    values as flat ROS names, over the node defaults the model book reads; a multi-joint
    scenario's pid gets the plant's joint list when it has none (as ``joint_sections`` splits
    it)."""
    out = {sec: flatten_params(sections.get(sec, {}).get("ros__parameters", {}))
           for sec in ("plant", "pid")}
    joints = out["plant"].get("joints")
    for sec, defaults in _NODE_DEFAULTS.items():
        for key, val in defaults.items():
            if key == "joint_name" and joints:
                continue
            out[sec].setdefault(key, val)
    if joints:
        out["pid"].setdefault("joints", list(joints))
    return out


def _given_parameters(models: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Our nodes' parameters for scenarios given per joint (``{joint: Scenario}``): one joint
    as a single-joint node runs it (named as the bag's joint), several as a multi-joint node."""
    if len(models) == 1:
        ((joint, sc),) = models.items()
        out = _node_parameters(sc.sections)
        for sec in out:
            out[sec].pop("joints", None)
            out[sec]["joint_name"] = joint
        out["plant"]["joint_type"] = sc.joint_type
        return out
    nodes: dict[str, dict[str, Any]] = {"plant": {"joints": list(models)},
                                        "pid": {"joints": list(models)}}
    for joint, sc in models.items():
        for sec in ("plant", "pid"):
            body = dict(sc.sections.get(sec, {}).get("ros__parameters", {}))
            for key in ("joints", "joint_name"):
                body.pop(key, None)
            if sec == "plant":
                body["joint_type"] = sc.joint_type
            nodes[sec][joint] = body
    return {sec: flatten_params(body) for sec, body in nodes.items()}


@dataclass
class _MonitorSettings:
    """The online monitor as the bag shows it: its name, its start-up settings (recorded
    declarations over the stored scenario's monitor section) and their last values."""

    node: str | None
    namespace: str
    start: dict[str, Any]
    last: dict[str, Any]


def _resolved(name: Any, namespace: str) -> str | None:
    from lc_monitor.monitor.joint_models import resolve_node_name

    if not isinstance(name, str) or not name:
        return None
    try:
        return resolve_node_name(name, namespace)
    except ValueError:
        return None  # the node refused to start with it


def _model_book(settings: _MonitorSettings, notes: list[str]) -> Any:
    """The node's :class:`ModelBook`, from its recorded settings (a model file when it is
    readable here)."""
    from lc_monitor.monitor.joint_models import ModelBook

    cfg = {**_SOURCE_DEFAULTS, **settings.start}
    ns = settings.namespace
    model_file = _model_file(cfg.get("model_file"), notes)
    controllers = [c for c in (_resolved(n, ns) for n in cfg.get("controllers") or []) if c]
    try:
        return ModelBook(model_file=model_file, controllers=controllers,
                         plant_node=_resolved(cfg.get("plant_node"), ns),
                         pid_node=_resolved(cfg.get("controller_node"), ns))
    except ValueError as err:  # a node named twice: the node refused to start so
        notes.append(f"monitor model sources not rebuilt: {err}")
        return ModelBook(model_file=model_file)


def _model_file(path: Any, notes: list[str]) -> Any:
    from lc_monitor.monitor.joint_models import read_model_file

    if not isinstance(path, str) or not path:
        return None
    try:
        return read_model_file(path)
    except ValueError as err:
        notes.append(f"the monitor's model_file is not used offline: {err}")
        return None


def _status_values(status: Any) -> dict[str, str]:
    """The key/values the monitor node publishes for a status (the same conversion)."""
    from lc_monitor.monitor.core import status_key_values

    return status_key_values(status)


def _same(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        fa, fb = float(a), float(b)
    except ValueError:
        return a.strip().lower() == b.strip().lower()
    if math.isnan(fa) and math.isnan(fb):
        return True
    return math.isclose(fa, fb, rel_tol=TEXT_RTOL, abs_tol=0.0)


class _Comparer:
    """Compare online statuses with the offline core's at the same sample.

    The node computes predictions in a worker, so an online status may still say ``pending``
    (or ``no_model`` before the model's sources answered), or carry the prediction of the
    parameters before a change, while the offline core (which predicts on the spot) is already
    up to date: such predicted values are not differences, they are counted as ``pending`` /
    ``stale``; so are predictions the offline core has no model for (``without_model``).
    An online level OK/WARN is the data's verdict and is compared; ERROR/STALE come from receipt
    times and are counted in ``levels_not_compared``.
    Everything else must be equal.
    """

    def __init__(self, predict: bool = True) -> None:
        self.predict = predict  # False: measurements only (predictions are not compared)
        self.compared = 0
        self.pending = 0
        self.stale = 0
        self.without_model = 0
        self.levels_not_compared = 0
        self.mismatches: list[str] = []
        self._history: list[dict[str, str]] = []  # offline predicted key/values, per change

    def check(self, online: OnlineStatus, offline: dict[str, str], level: int) -> None:
        self.compared += 1
        if online.level in (0, 1):
            if online.level != level:
                self.mismatches.append(f"samples={online.samples}: level online="
                                       f"{online.level_name} offline={LEVEL_NAMES[level]}")
        else:
            self.levels_not_compared += 1
        skip_pred = not self.predict
        if self.predict:
            pred = {k: v for k, v in offline.items() if k.startswith("predicted_")}
            if not self._history or self._history[-1] != pred:
                self._history.append(pred)
            on_pred = {k: v for k, v in online.values.items() if k.startswith("predicted_")}
            on_state, off_state = on_pred.get("predicted_state"), pred.get("predicted_state")
            if on_state in ("pending", "no_model") and not _all_same(on_pred, pred):
                self.pending += 1  # the worker or the model's sources had not answered yet
                skip_pred = True
            elif off_state == "no_model" and on_state != "no_model":
                self.without_model += 1  # the node had a model the bag does not hold
                skip_pred = True
            elif not _all_same(on_pred, pred) and any(_all_same(on_pred, old)
                                                      for old in self._history[:-1]):
                self.stale += 1
                skip_pred = True
        for key, val in online.values.items():
            if skip_pred and key.startswith("predicted_"):
                continue
            if key in _KNOWN_ONLY and not (val and offline.get(key)):
                continue  # one side had not learnt it (yet): not a difference in the data
            if key in offline and not _same(val, offline[key]):
                self.mismatches.append(
                    f"samples={online.samples}: {key} online={val} offline={offline[key]}")


def _all_same(a: Mapping[str, str], b: Mapping[str, str]) -> bool:
    return all(_same(v, b[k]) for k, v in a.items() if k in b)


# -- reading
def _namespace(name: str) -> str:
    return name.rstrip("/").rsplit("/", 1)[0]


def _pick_topic(bag: Bag, topic: str | None) -> str:
    """The JointState topic: ``topic``, else the only one, else the only one named
    ``joint_states`` in any namespace (our runs also record ``joint_commands``, a JointState)."""
    if topic is not None:
        name = topic if topic.startswith("/") else "/" + topic
        t = bag.require_topic(name)
        if t.type != JOINT_STATE:
            raise BagError(f"topic {name} in {bag.path} has type {t.type}, not {JOINT_STATE}")
        return name
    # the monitor's log of applied references is a JointState too
    cands = [c for c in bag.topics_of_type(JOINT_STATE)
             if c.rstrip("/").rsplit("/", 1)[-1] != APPLIED_REFERENCE]
    if not cands:
        raise BagError(f"bag {bag.path} has no {JOINT_STATE} topic")
    if len(cands) == 1:
        return cands[0]
    states = [c for c in cands if c.rstrip("/").rsplit("/", 1)[-1] == "joint_states"]
    if len(states) == 1:
        return states[0]
    raise BagError(f"bag {bag.path} has several {JOINT_STATE} topics ({', '.join(cands)}); "
                   "choose one with --topic")


def _online_statuses(bag: Bag) -> list[OnlineStatus]:
    if DIAGNOSTICS not in bag.topics:
        return []
    out = []
    for m, arr in bag.decoded([DIAGNOSTICS]):
        for st in getattr(arr, "status", []):
            values = {str(kv.key): str(kv.value) for kv in st.values}
            if "samples" in values and "last_stamp_ns" in values:
                level = st.level if isinstance(st.level, int) else int.from_bytes(
                    bytes(st.level), "little")
                out.append(OnlineStatus(m.log_time_ns, str(st.name), level, str(st.message),
                                        values, str(st.hardware_id)))
    return out


def _statuses_by_joint(online: Iterable[OnlineStatus], topic: str
                       ) -> dict[str, list[OnlineStatus]]:
    """The monitor statuses per joint. When several monitor nodes published a joint (two robots
    in one recording), those in the topic's namespace are taken if there are any."""
    by_node: dict[str, dict[str, list[OnlineStatus]]] = {}
    for st in online:
        if st.joint and st.joint != ALL_JOINTS:
            by_node.setdefault(st.joint, {}).setdefault(st.node, []).append(st)
    ns = _namespace(topic)
    out: dict[str, list[OnlineStatus]] = {}
    for joint, nodes in by_node.items():
        mine = {n: sts for n, sts in nodes.items() if _namespace(n) == ns}
        chosen = mine if len(nodes) > 1 and mine else nodes
        out[joint] = sorted((st for sts in chosen.values() for st in sts),
                            key=lambda st: st.log_time_ns)
    return out


def _monitor_settings(bag: Bag, topic: str, online: Sequence[OnlineStatus],
                      monitor_params: Mapping[str, Any]) -> _MonitorSettings:
    """The online monitor's settings: its declarations recorded on /parameter_events (the
    node that published the statuses, else one named ``monitor``; in the topic's namespace when
    there are several) over the stored scenario's ``monitor`` section."""
    declared: dict[str, dict[str, Any]] = {}  # node -> its declarations (start-up values)
    last: dict[str, dict[str, Any]] = {}
    if PARAMETER_EVENTS in bag.topics:
        for _m, ev in bag.decoded([PARAMETER_EVENTS]):
            node = str(ev.node)
            new = {str(p.name): parameter_value(p.value) for p in ev.new_parameters}
            changed = {str(p.name): parameter_value(p.value) for p in ev.changed_parameters}
            first = declared.setdefault(node, {})
            for key, val in new.items():
                first.setdefault(key, val)
            last.setdefault(node, {}).update(new | changed)
    ns = _namespace(topic) or "/"
    # (old monitors named their statuses "lc_monitor: <joint>": not a node name)
    publishers = list(dict.fromkeys(st.node for st in online if st.node.startswith("/")))
    named = [n for n in declared if n.rstrip("/").rsplit("/", 1)[-1] == "monitor"]
    node = None
    for cands in ([n for n in publishers if n in declared], named, publishers):
        mine = [n for n in cands if (_namespace(n) or "/") == ns]
        if cands:
            node = (mine or cands)[0]
            break
    flat = flatten_params(monitor_params)
    start = {**flat, **declared.get(node or "", {})}
    return _MonitorSettings(node=node, namespace=(_namespace(node) or "/") if node else ns,
                            start=start, last={**flat, **last.get(node or "", {})})


def _reference_log(bag: Bag, node: str | None) -> tuple[str | None, dict[str, Any]]:
    """The monitor's log of applied references, ``{joint: deque[(after_ns, value)]}``, and its
    topic (None: the bag has none)."""
    if node is None:
        return None, {}
    name = node.rstrip("/") + "/" + APPLIED_REFERENCE
    if name not in bag.topics or bag.topics[name].type != JOINT_STATE:
        return None, {}
    out: dict[str, Any] = {}
    decode = JointStateDecoder()
    for m in bag.messages([name], file_order=bag.file_order_is_time_order):
        try:
            sec, nsec, names, position, _, _ = decode(m.data)
        except ValueError as err:
            raise BagError(f"cannot decode a JointState on {name} in {bag.path}: {err}") from None
        after = sec * 1_000_000_000 + nsec
        for joint, value in zip(names, position, strict=False):
            out.setdefault(joint, deque()).append((after, float(value)))
    return name, out


def _reference_topic(bag: Bag, settings: _MonitorSettings, asked: str | None) -> str | None:
    """The recorded reference topic to replay: the one asked for, else the monitor's
    ``reference_topic`` resolved as the node resolves it (None: none in the bag)."""
    if asked is not None:
        name = asked if asked.startswith("/") else "/" + asked
        t = bag.require_topic(name)
        if t.type not in (JOINT_STATE, FLOAT64):
            raise BagError(f"reference topic {name} in {bag.path} has type {t.type}, not "
                           f"{JOINT_STATE} or {FLOAT64}")
        return name
    topic = settings.start.get("reference_topic")
    if not isinstance(topic, str) or not topic:
        return None
    if topic.startswith("~"):
        name = (settings.node or "/monitor") + topic[1:]
    elif topic.startswith("/"):
        name = topic
    else:
        name = settings.namespace.rstrip("/") + "/" + topic
    t = bag.topics.get(name)
    return name if t is not None and t.type in (JOINT_STATE, FLOAT64) else None


_FRICTION_TYPES = ("geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Float64")


def _friction_topic(bag: Bag) -> str | None:
    """A recorded friction force: a topic named ``*friction*`` of a type we can read (the plant
    node publishes ``friction_force`` as WrenchStamped, force.x, stamped like joint_states)."""
    for kind in _FRICTION_TYPES:
        for name, t in sorted(bag.topics.items()):
            if "friction" in name.lower() and t.type == kind:
                return name
    return None


def _friction_sample(m: Any, msg: Any) -> tuple[int, float, str]:
    """(stamp ns, force, frame_id) of a friction message: its header stamp when it has one
    (the plant puts its joint's name in frame_id)."""
    if hasattr(msg, "wrench"):
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        return (ns if ns else m.log_time_ns), float(msg.wrench.force.x), str(msg.header.frame_id)
    return m.log_time_ns, float(msg.data), ""


def _description_topic(bag: Bag) -> str | None:
    for name, t in sorted(bag.topics.items()):
        if t.type == STRING and name.rstrip("/").rsplit("/", 1)[-1] == "robot_description":
            return name
    return None


class _Replay:
    """One joint's offline replay: its samples, the online statuses to compare, the verdicts."""

    def __init__(self, joint: str, core: Any, online: list[OnlineStatus], predict: bool) -> None:
        self.joint = joint
        self.core = core
        self.online = online
        self.wanted: dict[int, list[OnlineStatus]] = {}
        for st in online:
            if st.samples is not None:
                self.wanted.setdefault(st.samples, []).append(st)
        self.cmp = _Comparer(predict)
        self.ts: list[int] = []
        self.xs: list[float] = []
        self.vs: list[float] = []
        self.es: list[float] = []
        self.have_v = self.have_e = True
        self.fr_t: list[int] = []
        self.fr_v: list[float] = []
        self.scenario: Any = None
        self.scenario_name: str | None = None
        self.model = ""
        self.reference: str | None = None
        self.refs: Any = ()  # the monitor's applied references of this joint, (after_ns, value)
        self.references = 0

    def apply_references(self, stamp: int) -> None:
        """Hold the references the monitor applied before the sample stamped ``stamp``."""
        refs = self.refs
        while refs and refs[0][0] < stamp:
            after, value = refs.popleft()
            self.core.on_reference(after, value)
            self.references += 1

    def compare(self, stamp: int | None) -> None:
        match = self.wanted.get(len(self.ts))
        if not match:
            return
        status = self.core.status()
        values = _status_values(status)
        level = 1 if status.level == "WARN" else 0
        for st in match:
            if stamp is not None and st.last_stamp_ns is not None and st.last_stamp_ns != stamp:
                self.cmp.compared += 1  # compared, and different: at another sample online
                self.cmp.mismatches.append(f"samples={st.samples}: last_stamp_ns online="
                                           f"{st.last_stamp_ns} offline={stamp}")
                continue
            self.cmp.check(st, values, level)

    def take(self, stamp: int, index: int, position: Sequence[float],
             velocity: Sequence[float], effort: Sequence[float]) -> None:
        self.ts.append(stamp)
        self.xs.append(float(position[index]))
        if self.have_v and index < len(velocity):
            self.vs.append(float(velocity[index]))
        else:
            self.have_v = False
        if self.have_e and index < len(effort):
            self.es.append(float(effort[index]))
        else:
            self.have_e = False
        self.compare(stamp)

    def result(self, *, bag: Bag, path: Any, topic: str, source: str | None, changes: int,
               core_name: str) -> AnalysisResult:
        ts = self.ts
        gap_after = _gaps(ts)
        status = self.core.status()
        online = self.online
        levels: dict[str, int] = {}
        for st in online:
            levels[st.level_name] = levels.get(st.level_name, 0) + 1
        t = ((np.asarray(ts, dtype=np.int64) - ts[0]) * 1e-9).astype(np.float64)
        friction = None
        if len(self.fr_t) > 1:
            order = np.argsort(np.asarray(self.fr_t, dtype=np.int64), kind="stable")
            f_t = np.asarray(self.fr_t, dtype=np.int64)[order]
            f_v = np.asarray(self.fr_v, dtype=np.float64)[order]
            # Same stamps as the samples in our runs: interpolation is then the identity.
            friction = np.interp(np.asarray(ts, dtype=np.int64) - ts[0], f_t - ts[0], f_v)
        return AnalysisResult(
            bag=str(path), topic=topic, joint=self.joint, samples=len(ts),
            first_stamp_ns=ts[0], last_stamp_ns=ts[-1],
            scenario_name=self.scenario_name, scenario_source=source if self.scenario_name
            else None, parameter_changes=changes,
            offline=status.to_dict(),
            online=(dict(online[-1].values) | {"level": online[-1].level,
                                               "message": online[-1].message})
            if online else None,
            online_statuses=len(online), compared=self.cmp.compared,
            mismatches=self.cmp.mismatches, unmatched=len(online) - self.cmp.compared,
            pending_predictions=self.cmp.pending, stale_predictions=self.cmp.stale,
            offline_without_model=self.cmp.without_model, model=self.model,
            reference=self.reference, references=self.references,
            online_levels=levels, levels_not_compared=self.cmp.levels_not_compared,
            truncated=bag.truncated, core=core_name, gaps=len(gap_after),
            longest_gap_s=(max(ts[i + 1] - ts[i] for i in gap_after) * 1e-9 if len(gap_after)
                           else 0.0),
            recording=bag.recording, gap_after=gap_after,
            t=t, x=np.asarray(self.xs), v=np.asarray(self.vs) if self.have_v and self.vs
            else None, effort=np.asarray(self.es) if self.have_e and self.es else None,
            friction=friction, scenario=self.scenario, status_object=status,
        )


def analyze_bag(
    path: str | Path,
    *,
    topic: str | None = None,
    joint: str | None = None,
    scenario: Any = None,
    recover: bool = False,
    predict: bool = True,
    reference_topic: str | None = None,
) -> AnalysisResult:
    """Measure (and, with a loop model, predict) the limit cycle of one joint of a bag.

    Parameters
    ----------
    path
        Bag folder or ``.mcap`` file.
    topic
        ``JointState`` topic (default: the only one, else the only ``joint_states``).
    joint
        Joint name (default: the scenario's ``monitor.joint_name``, else the first joint).
    scenario
        A :class:`~lc_monitor.scenario.Scenario` of this joint to use instead of the one stored
        in the bag (needed for a prediction on a foreign bag).
    recover
        Read a truncated recording up to its last complete chunk.
    predict
        False: measurement only (the loop parameters are not given to the core).
    reference_topic
        A recorded reference topic to replay when the bag has no log of the monitor's applied
        references (default: the monitor's ``reference_topic``).

    Returns
    -------
    AnalysisResult

    Raises
    ------
    BagError
        Unreadable bag, missing topic, unknown joint, no samples.
    ValueError
        Invalid scenario parameters in the bag.
    """
    return analyze_joints(path, topic=topic, joints=None if joint is None else [joint],
                          primary_only=joint is None, scenario=scenario, recover=recover,
                          predict=predict, reference_topic=reference_topic).result


def analyze_joints(
    path: str | Path,
    *,
    topic: str | None = None,
    joints: Sequence[str] | None = None,
    scenario: Any = None,
    recover: bool = False,
    predict: bool = True,
    primary_only: bool = False,
    reference_topic: str | None = None,
) -> BagAnalysis:
    """Replay every joint of a bag (or ``joints``) through the monitor's container and compare
    each with the statuses the online monitor published for it.

    Parameters
    ----------
    path
        Bag folder or ``.mcap`` file.
    topic
        ``JointState`` topic (default: the only one, else the only ``joint_states``).
    joints
        Joints to analyse (default: every joint the topic carries, as they appear).
    scenario
        The loop model instead of the one stored in the bag: a single-joint
        :class:`~lc_monitor.scenario.Scenario` (the model of the primary joint) or
        ``{joint: Scenario}``.
    recover
        Read a truncated recording up to its last complete chunk.
    predict
        False: measurement only (the loop parameters are not given to the cores).
    primary_only
        Analyse only the primary joint (the scenario's ``monitor.joint_name``, else the first
        joint of the first message): :func:`analyze_bag`'s view.
    reference_topic
        A recorded reference topic (sensor_msgs/JointState by joint name, or std_msgs/Float64
        of the monitor's ``reference_joint``, else the primary joint) to replay in log-time
        order when the bag has no log of the monitor's applied references (default: the
        monitor's ``reference_topic``, if recorded).

    Returns
    -------
    BagAnalysis

    Raises
    ------
    BagError
        Unreadable bag, missing topic, a joint asked for that the topic never carries, no
        samples at all.
    """
    from lc_monitor.monitor.joints import JointMonitors, parse_joint_types

    bag = open_bag(path, recover=recover)
    name = _pick_topic(bag, topic)
    source: str | None = None
    scen_name: str | None = None
    stored = None
    stored_scenarios: dict[str, Any] = {}
    file_models: dict[str, Any] = {}
    monitor_params: dict[str, Any] = {}
    if scenario is not None:
        source = "file"
        if isinstance(scenario, Mapping):
            file_models = dict(scenario)
            first = next(iter(file_models.values()), None)
            scen_name = str(getattr(first, "name", "scenario")).split("/")[0]
        else:
            scen_name = getattr(scenario, "name", "scenario")
        model_of = next(iter(file_models.values()), scenario)
        monitor_params = dict(model_of.sections.get("monitor", {}).get("ros__parameters", {}))
    else:
        stored = _stored_sections(bag)
        if stored is not None:
            source, scen_name = "bag", stored[1]
            monitor_params = dict(stored[0].get("monitor", {}).get("ros__parameters", {}))
            # each joint's Scenario (reports, Nyquist); also checks the stored text
            stored_scenarios = _joint_scenarios(stored[0], stored[1], f"bag {bag.path}")
    decode_state = JointStateDecoder()

    def decode_sample(data: bytes) -> Any:
        try:
            return decode_state(data)
        except ValueError as err:
            raise BagError(f"cannot decode a JointState on {name} in {bag.path}: {err}") from None

    primary = joints[0] if joints else monitor_params.get("joint_name") or None
    first_names: tuple[str, ...] | None = None
    for m in bag.messages([name], file_order=True):
        first_names = decode_sample(m.data)[2]
        break
    if primary is None and first_names:
        primary = first_names[0]
    if scenario is not None and not isinstance(scenario, Mapping):
        file_models = {str(primary): scenario} if primary is not None else {}
    watch = list(joints) if joints else ([str(primary)] if primary_only and primary else [])

    online = _online_statuses(bag)
    online_by_joint = _statuses_by_joint(online, name)
    settings = _monitor_settings(bag, name, online, monitor_params)
    notes: list[str] = []
    try:
        types = parse_joint_types(settings.last.get("joint_types") or [])
    except ValueError:
        types = {}  # the node refused them too
    # The loop models, built as the node builds them: our nodes' parameters are the scenario
    # (stored, or given instead), then whatever /parameter_events recorded.
    book = _model_book(settings, notes) if predict else None
    seeded: set[str] = set()  # our nodes whose start-up parameters the given scenario replaces
    if book is not None:
        nodes = _given_parameters(file_models) if file_models else (
            _node_parameters(stored[0]) if stored is not None else {})
        for role, params in nodes.items():
            node = next((n for n, r in book.sources.items() if r == role), None)
            if node is not None and params:
                book.on_parameters(node, params)
                if file_models:
                    seeded.add(node)
    container = JointMonitors(watch, detector=_detector(monitor_params, settings.last),
                              hunting=_hunting(monitor_params, settings.last), book=book,
                              auto_predict=predict, joint_types=types,
                              name=scen_name or "online")
    ref_log_topic, ref_log = _reference_log(bag, settings.node)
    ref_topic = None if ref_log_topic is not None else _reference_topic(bag, settings,
                                                                        reference_topic)
    ref_joint = str(settings.start.get("reference_joint") or "") or (
        str(primary) if primary is not None else "")
    replays: dict[str, _Replay] = {}

    def replay_of(joint: str) -> _Replay:
        r = _Replay(joint, container.core(joint), online_by_joint.get(joint, []), predict)
        model = file_models.get(joint)
        if model is not None:
            r.scenario, r.scenario_name = model, scen_name
        elif joint in stored_scenarios:
            r.scenario, r.scenario_name = stored_scenarios[joint], scen_name
        if ref_log_topic is not None:
            r.refs, r.reference = ref_log.get(joint) or deque(), ref_log_topic
        r.compare(None)  # statuses published before the first sample
        replays[joint] = r
        return r

    for j in container.joints:
        replay_of(j)
    friction_topic = _friction_topic(bag)
    desc_topic = _description_topic(bag)
    topics = [name]
    if PARAMETER_EVENTS in bag.topics and predict:
        topics.append(PARAMETER_EVENTS)
    for extra in (friction_topic, desc_topic, ref_topic):
        if extra:
            topics.append(extra)
    decoders: dict[str, Any] = {}

    def decode(m: Any) -> Any:
        dec = decoders.get(m.topic)
        if dec is None:
            dec = decoders[m.topic] = bag.decoder(m.topic)
        try:
            return dec(m.data)
        except Exception as err:  # the generic CDR decoder raises many kinds
            raise BagError(f"cannot decode a {m.type} message on {m.topic} in {bag.path}: "
                           f"{type(err).__name__}: {err}") from None

    changes = 0
    messages = 0
    carried: set[str] = set()
    layouts: dict[tuple[str, ...], list[tuple[_Replay, int]]] = {}
    friction_unassigned: list[tuple[int, float, str]] = []
    reference_messages = 0
    for m in bag.messages(topics, file_order=bag.file_order_is_time_order):
        if m.topic == PARAMETER_EVENTS:
            if book is not None and _parameter_event(book, container, settings, decode(m),
                                                     notes, seeded):
                changes += 1
            continue
        if m.topic == friction_topic:
            friction_unassigned.append(_friction_sample(m, decode(m)))
            continue
        if m.topic == desc_topic:
            try:
                container.set_urdf(str(decode(m).data))
            except ValueError:
                pass  # the node warns and keeps the previous one; so do we
            continue
        if m.topic == ref_topic:
            msg = decode(m)
            if bag.topics[ref_topic].type == FLOAT64:
                if ref_joint:
                    container.on_reference((ref_joint,), (float(msg.data),))
            elif len(msg.position) == len(msg.name):
                container.on_reference(list(msg.name), list(msg.position))
            reference_messages += 1
            continue
        messages += 1
        sec, nsec, names, position, velocity, effort = decode_sample(m.data)
        stamp = sec * 1_000_000_000 + nsec
        if stamp == 0:  # header stamp, as the node takes it; a robot that leaves it 0: receipt
            stamp = m.log_time_ns
        pairs = layouts.get(names)
        if pairs is None:
            carried.update(names)
            container.follow(names)
            for j in container.joints:
                if j not in replays:
                    replay_of(j)
            pairs = []
            for i, n in enumerate(names):
                r = replays.get(n)
                if r is not None and all(r is not q for q, _ in pairs):
                    pairs.append((r, i))
            layouts[names] = pairs
        if not pairs:
            continue
        for r, _ in pairs:
            if r.refs:
                r.apply_references(stamp)
        container.on_message(stamp, names, position, m.log_time_ns * 1e-9, velocity)
        for r, i in pairs:
            if r.core.samples != len(r.ts):  # the container took this joint's sample
                r.take(stamp, i, position, velocity, effort)
    if messages == 0:
        raise BagError(f"topic {name} in {bag.path} has no messages")
    for j in watch:
        if j not in carried:
            raise BagError(f"joint {j!r} is not in {name} of {bag.path} "
                           f"(joints: {', '.join(sorted(carried)) or 'none'})")
    if not carried:
        raise BagError(f"topic {name} in {bag.path} has no joint in any message")
    for ft, fv, frame in friction_unassigned:
        r = replays.get(frame) or replays.get(str(primary))
        if r is not None:
            r.fr_t.append(ft)
            r.fr_v.append(fv)
    if ref_topic is not None:
        for r in replays.values():
            r.reference = ref_topic
            r.references = reference_messages
    with_samples = {j: r for j, r in replays.items() if r.ts}
    if primary is None or primary not in with_samples:
        if primary is not None and (primary_only or joints):
            raise BagError(f"no samples of joint {primary!r} on {name} in {bag.path}")
        if not with_samples:
            raise BagError(f"no samples of any joint on {name} in {bag.path}")
        primary = next(iter(with_samples))
    for j, r in with_samples.items():
        r.model = book.model(j).line if book is not None else ""
    core_name = "joints.JointMonitors/core.MonitorCore"
    results = {j: r.result(bag=bag, path=path, topic=name, source=source, changes=changes,
                           core_name=core_name) for j, r in with_samples.items()}
    return BagAnalysis(
        bag=str(path), topic=name, primary=str(primary), joints=results,
        without_samples=[j for j in replays if j not in with_samples],
        online_only={j: sts for j, sts in online_by_joint.items()
                     if j not in carried and j not in replays},
        not_followed=container.joints_not_followed, truncated=bag.truncated,
        recording=bag.recording, notes=notes)


def _parameter_event(book: Any, container: Any, settings: _MonitorSettings, msg: Any,
                     notes: list[str], seeded: set[str]) -> bool:
    """Apply one recorded ParameterEvent as the node does (its model sources' parameters; a
    new ``model_file`` of the monitor); return whether it changed a source's parameters (a
    declaration is not a change). The declarations of the nodes in ``seeded`` are skipped: the
    given scenario stands for what they were started with."""
    node = str(msg.node)
    changed = {str(p.name): parameter_value(p.value) for p in msg.changed_parameters}
    declared = {} if node in seeded else {str(p.name): parameter_value(p.value)
                                          for p in msg.new_parameters}
    params = declared | changed
    if node in book.sources:
        deleted = [str(p.name) for p in msg.deleted_parameters]
        if not params and not deleted:
            return False
        container.models_changed(book.on_parameters(node, params, deleted))
        return bool(changed or deleted)
    if node == settings.node and "model_file" in {str(p.name) for p in msg.changed_parameters}:
        container.models_changed(book.set_model_file(_model_file(params["model_file"], notes)))
    return False


def _gaps(ts: list[int]) -> NDArray[np.int64]:
    """Indices ``i`` where ``ts[i + 1] - ts[i]`` exceeds :data:`GAP_FACTOR` median intervals."""
    if len(ts) < 3:
        return np.empty(0, dtype=np.int64)
    d = np.diff(np.asarray(ts, dtype=np.int64))
    med = float(np.median(d))
    if med <= 0:
        return np.empty(0, dtype=np.int64)
    return np.flatnonzero(d > GAP_FACTOR * med).astype(np.int64)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def iter_offline_statuses(result: AnalysisResult) -> Iterable[str]:
    """Human-readable lines of the final offline status (for the CLI)."""
    for k, v in flatten_params(result.offline).items():
        yield f"  {k}: {_fmt(v)}"
