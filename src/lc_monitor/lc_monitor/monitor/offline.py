"""Offline analysis of a recorded bag: the online monitor's measurement and prediction, again.

:func:`analyze_bag` reads a rosbag2 MCAP bag without ROS (:mod:`lc_monitor.recording.reader`),
picks a ``sensor_msgs/msg/JointState`` topic and one joint, and feeds the joint's positions —
stamped by their header stamps (the receive time when a stamp is zero) — into the same
:class:`lc_monitor.monitor.core.MonitorCore` the monitor node runs, together with the loop
parameters: the scenario stored in the bag (``lcsim_scenario``) or given by the caller, and every
parameter change recorded on ``/parameter_events``, applied at its place in the log-time order.
The monitor's own statuses (``/diagnostics``, key/values ``samples`` and ``last_stamp_ns``) are
read first; whenever the offline core has consumed the same samples up to the same stamp, its
status is compared with the published one, so for our own bags the result says
"offline == online" or lists the differences.

A bag from elsewhere (a robot) works the same: choose the topic and joint; without a scenario
the analysis is measurement only. The HTML report of a result is
:func:`lc_monitor.app.bag_report.write_report`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping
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
    "OnlineStatus",
    "analyze_bag",
    "iter_offline_statuses",
    "parameter_value",
    "scenario_from_bag",
]

JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTICS = "/diagnostics"
PARAMETER_EVENTS = "/parameter_events"
# Relative tolerance for comparing numbers the monitor published as text.
TEXT_RTOL = 1e-9
# A gap in the samples: consecutive stamps further apart than this many median intervals.
GAP_FACTOR = 1.5


@dataclass(frozen=True)
class OnlineStatus:
    """One status the online monitor published on ``/diagnostics``."""

    log_time_ns: int
    name: str
    level: int
    message: str
    values: dict[str, str]
    hardware_id: str = ""  # the monitor node puts its joint name here

    @property
    def samples(self) -> int | None:
        """``samples`` key/value (the number of samples the monitor had consumed)."""
        return _int_or_none(self.values.get("samples"))

    @property
    def last_stamp_ns(self) -> int | None:
        """``last_stamp_ns`` key/value (stamp of the last sample consumed)."""
        return _int_or_none(self.values.get("last_stamp_ns"))


@dataclass
class AnalysisResult:
    """What :func:`analyze_bag` found. ``offline`` is the final status of the offline core."""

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
            "gaps": self.gaps, "longest_gap_s": self.longest_gap_s,
            "recording_drops": self.recording, "complete": self.complete,
            "truncated": self.truncated,
        }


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


def scenario_from_bag(bag: Bag) -> tuple[Any, str] | None:
    """The scenario stored in the bag, as ``(Scenario, name)``, or None when it has none.

    Raises
    ------
    BagError
        When the stored text is not a valid scenario.
    """
    text = bag.scenario_yaml
    if not text:
        return None
    from lc_monitor.scenario import scenario_from_sections

    m = re.search(r"lcsim scenario '([^']+)'", text)
    name = m.group(1) if m else Path(str(bag.path)).name
    try:
        sections = yaml.safe_load(text)
        scenario = scenario_from_sections(sections, name)
    except (yaml.YAMLError, ValueError, TypeError, AttributeError) as err:
        raise BagError(f"bag {bag.path}: stored scenario is invalid: {err}") from None
    return scenario, name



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


# Sections the monitor node itself learns (parameter services of the plant and PID nodes); the
# lcsim section only reaches the loop model when the user gives the scenario.
_ONLINE_SECTIONS = ("plant", "pid")


def _detector(scenario: Any, declared: Mapping[str, Any]) -> dict[str, Any]:
    """Detector settings the online monitor used: its recorded declarations, else the
    scenario's ``monitor.detector.*`` over the node's defaults."""
    from lc_monitor.monitor import core as monitor_core

    det = dict(monitor_core.NODE_DETECTOR_DEFAULTS)
    if scenario is not None:
        mon = scenario.sections.get("monitor", {}).get("ros__parameters", {})
        det.update(monitor_core.detector_config(flatten_params(mon)))
    det.update(monitor_core.detector_config(dict(declared)))
    return det


def _make_core(scenario: Any, source: str | None, declared: Mapping[str, Any],
               predict: bool) -> tuple[Any, str]:
    from lc_monitor.monitor import core as monitor_core

    core = monitor_core.MonitorCore(detector=_detector(scenario, declared), auto_predict=predict,
                                    name=getattr(scenario, "name", "online"))
    if scenario is not None and predict:
        sections = scenario.sections if source == "file" else {
            k: v for k, v in scenario.sections.items() if k in _ONLINE_SECTIONS}
        for node, body in sections.items():
            core.on_parameters(node, flatten_params(body.get("ros__parameters", {})))
    return core, "monitor_core.MonitorCore"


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

    The node computes predictions in a worker, so an online status may still say ``pending``,
    or carry the prediction of the parameters before a change, while the offline core (which
    predicts on the spot) is already up to date: such predicted values are not differences, they
    are counted as ``pending`` / ``stale``. Everything else must be equal.
    """

    def __init__(self, predict: bool = True) -> None:
        self.predict = predict  # False: measurements only (predictions are not compared)
        self.compared = 0
        self.pending = 0
        self.stale = 0
        self.mismatches: list[str] = []
        self._history: list[dict[str, str]] = []  # offline predicted key/values, per change

    def check(self, online: OnlineStatus, offline: dict[str, str]) -> None:
        self.compared += 1
        if not self.predict:
            for key, val in online.values.items():
                if (not key.startswith("predicted_") and key in offline
                        and not _same(val, offline[key])):
                    self.mismatches.append(
                        f"samples={online.samples}: {key} online={val} offline={offline[key]}")
            return
        pred = {k: v for k, v in offline.items() if k.startswith("predicted_")}
        if not self._history or self._history[-1] != pred:
            self._history.append(pred)
        on_pred = {k: v for k, v in online.values.items() if k.startswith("predicted_")}
        skip_pred = False
        if on_pred.get("predicted_state") == "pending":
            self.pending += 1
            skip_pred = True
        elif not _all_same(on_pred, pred) and any(_all_same(on_pred, old)
                                                  for old in self._history[:-1]):
            self.stale += 1
            skip_pred = True
        for key, val in online.values.items():
            if skip_pred and key.startswith("predicted_"):
                continue
            if key in offline and not _same(val, offline[key]):
                self.mismatches.append(
                    f"samples={online.samples}: {key} online={val} offline={offline[key]}")


def _all_same(a: Mapping[str, str], b: Mapping[str, str]) -> bool:
    return all(_same(v, b[k]) for k, v in a.items() if k in b)


# -- reading
def _pick_topic(bag: Bag, topic: str | None) -> str:
    if topic is not None:
        name = topic if topic.startswith("/") else "/" + topic
        t = bag.require_topic(name)
        if t.type != JOINT_STATE:
            raise BagError(f"topic {name} in {bag.path} has type {t.type}, not {JOINT_STATE}")
        return name
    cands = bag.topics_of_type(JOINT_STATE)
    if not cands:
        raise BagError(f"bag {bag.path} has no {JOINT_STATE} topic")
    if len(cands) == 1:
        return cands[0]
    if "/joint_states" in cands:
        return "/joint_states"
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


def _monitor_declarations(bag: Bag) -> dict[str, Any]:
    """The ``monitor`` node's own parameters as recorded on /parameter_events (detector.*)."""
    out: dict[str, Any] = {}
    if PARAMETER_EVENTS not in bag.topics:
        return out
    for _m, ev in bag.decoded([PARAMETER_EVENTS]):
        if str(ev.node).rstrip("/").rsplit("/", 1)[-1] == "monitor":
            for p in [*ev.new_parameters, *ev.changed_parameters]:
                if str(p.name).startswith("detector."):
                    out[str(p.name)] = parameter_value(p.value)
    return out


_FRICTION_TYPES = ("geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Float64")


def _friction_topic(bag: Bag) -> str | None:
    """A recorded friction force: a topic named ``*friction*`` of a type we can read (the plant
    node publishes ``friction_force`` as WrenchStamped, force.x, stamped like joint_states)."""
    for kind in _FRICTION_TYPES:
        for name, t in sorted(bag.topics.items()):
            if "friction" in name.lower() and t.type == kind:
                return name
    return None


def _friction_sample(m: Any, msg: Any) -> tuple[int, float]:
    """(stamp ns, force) of a friction message: its header stamp when it has one."""
    if hasattr(msg, "wrench"):
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        return (ns if ns else m.log_time_ns), float(msg.wrench.force.x)
    return m.log_time_ns, float(msg.data)


def analyze_bag(
    path: str | Path,
    *,
    topic: str | None = None,
    joint: str | None = None,
    scenario: Any = None,
    recover: bool = False,
    predict: bool = True,
) -> AnalysisResult:
    """Measure (and, with a loop model, predict) the limit cycle recorded in a bag.

    Parameters
    ----------
    path
        Bag folder or ``.mcap`` file.
    topic
        ``JointState`` topic (default: the only one, or ``/joint_states``).
    joint
        Joint name (default: the scenario's ``monitor.joint_name``, else the first joint).
    scenario
        A :class:`~lc_monitor.scenario.Scenario` to use instead of the one stored in the bag
        (needed for a prediction on a foreign bag).
    recover
        Read a truncated recording up to its last complete chunk.
    predict
        False: measurement only (the loop parameters are not given to the core).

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
    bag = open_bag(path, recover=recover)
    name = _pick_topic(bag, topic)
    source = None
    scen_name = None
    if scenario is not None:
        source, scen_name = "file", getattr(scenario, "name", "scenario")
    else:
        found = scenario_from_bag(bag)
        if found is not None:
            scenario, scen_name = found
            source = "bag"
    if joint is None and scenario is not None:
        joint = (scenario.sections.get("monitor", {}).get("ros__parameters", {})
                 .get("joint_name"))
    decode_state = JointStateDecoder()

    def decode_sample(data: bytes) -> Any:
        try:
            return decode_state(data)
        except ValueError as err:
            raise BagError(f"cannot decode a JointState on {name} in {bag.path}: {err}") from None

    if joint is None:  # the first joint of the first message, as below
        for m in bag.messages([name], file_order=True):
            first_names = decode_sample(m.data)[2]
            if first_names:
                joint = first_names[0]
            break
    online = _online_statuses(bag)
    # Several monitors (one per joint) may publish: keep ours when they say which is which.
    if joint is not None and any(st.hardware_id == joint for st in online):
        online = [st for st in online if st.hardware_id == joint]
    wanted: dict[int, list[OnlineStatus]] = {}
    for st in online:
        if st.samples is not None:
            wanted.setdefault(st.samples, []).append(st)
    declared = _monitor_declarations(bag)
    core, core_name = _make_core(scenario, source, declared, predict)
    friction_topic = _friction_topic(bag)
    topics = [name]
    if PARAMETER_EVENTS in bag.topics and predict:
        topics.append(PARAMETER_EVENTS)
    if friction_topic:
        topics.append(friction_topic)

    ts: list[int] = []
    xs: list[float] = []
    vs: list[float] = []
    es: list[float] = []
    fr_t: list[int] = []
    fr_v: list[float] = []
    have_v = have_e = True
    index: int | None = None
    names_seen: tuple[str, ...] | None = None
    changes = 0
    cmp = _Comparer(predict)
    for st in wanted.get(0, []):  # published before the first sample
        cmp.check(st, _status_values(core.status()))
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

    for m in bag.messages(topics, file_order=bag.file_order_is_time_order):
        if m.topic == PARAMETER_EVENTS:
            msg = decode(m)
            params = {p.name: parameter_value(p.value)
                      for p in [*msg.new_parameters, *msg.changed_parameters]}
            # The node takes events of its plant and PID nodes only (by role).
            role = str(msg.node).rstrip("/").rsplit("/", 1)[-1]
            if params and role in _ONLINE_SECTIONS:
                core.on_parameters(role, params)
                changes += 1
            continue
        if m.topic == friction_topic:
            ft, fv = _friction_sample(m, decode(m))
            fr_t.append(ft)
            fr_v.append(fv)
            continue
        sec, nsec, names, position, velocity, effort = decode_sample(m.data)
        stamp = sec * 1_000_000_000 + nsec
        if names != names_seen:
            names_seen = names
            if not names:
                index = None  # a JointState of no joint carries nothing to measure
                continue
            if joint is None:
                joint = names[0]
            if joint not in names:
                raise BagError(f"joint {joint!r} is not in {name} of {bag.path} "
                               f"(joints: {', '.join(names)})")
            index = names.index(joint)
        if index is None or index >= len(position):
            continue  # a JointState without positions carries nothing to measure
        # Header stamp, as the node takes it (a robot that leaves it 0: the receive time).
        if stamp == 0:
            stamp = m.log_time_ns
        x = float(position[index])
        if not math.isfinite(x):
            continue  # the core skips it too; keep the sample counts aligned
        try:
            # the velocity as the node takes it (NaN when the message has none for the joint)
            core.on_sample(stamp, x, float(velocity[index]) if index < len(velocity) else math.nan)
        except ValueError:
            continue  # a stamp going back: the node logs and ignores it, so do we
        ts.append(stamp)
        xs.append(x)
        if have_v and index < len(velocity):
            vs.append(float(velocity[index]))
        else:
            have_v = False
        if have_e and index < len(effort):
            es.append(float(effort[index]))
        else:
            have_e = False
        match = wanted.get(len(ts))
        if match:
            offline_values = _status_values(core.status())
            for st in match:
                if st.last_stamp_ns is not None and st.last_stamp_ns != stamp:
                    cmp.compared += 1  # compared, and different: at another sample online
                    cmp.mismatches.append(f"samples={st.samples}: last_stamp_ns online="
                                          f"{st.last_stamp_ns} offline={stamp}")
                    continue
                cmp.check(st, offline_values)
    if not ts:
        if names_seen is None:
            raise BagError(f"topic {name} in {bag.path} has no messages")
        if joint is None:
            raise BagError(f"topic {name} in {bag.path} has no joint in any message")
        raise BagError(f"no samples of joint {joint!r} on {name} in {bag.path}")
    gap_after = _gaps(ts)
    compared, mismatches = cmp.compared, cmp.mismatches
    status = core.status()
    t = ((np.asarray(ts, dtype=np.int64) - ts[0]) * 1e-9).astype(np.float64)
    friction = None
    if len(fr_t) > 1:
        order = np.argsort(np.asarray(fr_t, dtype=np.int64), kind="stable")
        f_t = np.asarray(fr_t, dtype=np.int64)[order]
        f_v = np.asarray(fr_v, dtype=np.float64)[order]
        # Same stamps as the samples in our runs: interpolation is then the identity.
        friction = np.interp(np.asarray(ts, dtype=np.int64) - ts[0], f_t - ts[0], f_v)
    return AnalysisResult(
        bag=str(path), topic=name, joint=str(joint), samples=len(ts),
        first_stamp_ns=ts[0], last_stamp_ns=ts[-1],
        scenario_name=scen_name, scenario_source=source, parameter_changes=changes,
        offline=_as_dict(status) if not hasattr(status, "to_dict") else status.to_dict(),
        online=(dict(online[-1].values) | {"level": online[-1].level,
                                           "message": online[-1].message}) if online else None,
        online_statuses=len(online), compared=compared, mismatches=mismatches,
        unmatched=len(online) - cmp.compared,
        pending_predictions=cmp.pending, stale_predictions=cmp.stale,
        truncated=bag.truncated, core=core_name, gaps=len(gap_after),
        longest_gap_s=(max(ts[i + 1] - ts[i] for i in gap_after) * 1e-9 if len(gap_after)
                       else 0.0),
        recording=bag.recording, gap_after=gap_after,
        t=t, x=np.asarray(xs), v=np.asarray(vs) if have_v and vs else None,
        effort=np.asarray(es) if have_e and es else None, friction=friction,
        scenario=scenario, status_object=status,
    )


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
