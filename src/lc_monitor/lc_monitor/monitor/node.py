"""The ``monitor`` node: online limit-cycle detection and prediction (ROS plumbing only).

Subscribes ``joint_states`` (sensor_msgs/JointState, decoded once per message),
``robot_description`` (std_msgs/String, transient local, as robot_state_publisher publishes it),
optionally the joints' reference (``reference_topic``) and, through
:class:`~lc_monitor.monitor.model_feed.ModelFeed`, the parameter services and
``/parameter_events`` of the nodes that describe the loop; runs
:class:`lc_monitor.monitor.joints.JointMonitors`, one
:class:`~lc_monitor.monitor.core.MonitorCore` per watched joint.

Which joints
    ``joints`` (string array): the joints to watch, in this order. Empty: ``joint_name`` if it
    is set (the one-joint shorthand), else every joint the JointState messages carry, followed
    as they appear (at most ``max_joints``). A non-empty ``joints`` wins over ``joint_name``.

Publishes, every ``1 / publish_rate`` s of wall time and at once when a joint's level may have
changed (a cycle starts or ends, its hunting verdict changes), a joint's model changes or a new
prediction arrives:

- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): one DiagnosticStatus per watched joint,
  named ``<fully qualified node name>: <joint>`` (``/arm1/monitor: elbow``), ``hardware_id``
  from the ``hardware_id`` parameter (``{joint}`` replaced by the joint's name; default: the
  joint's name), key/values from :func:`~lc_monitor.monitor.core.status_key_values` (measured
  and predicted values, ``joint_type``, and ``samples`` / ``last_stamp_ns`` for matching with
  offline analysis). Stamped with the newest sample's stamp. Levels:

  - OK (no cycle) / WARN (a sustained cycle): only while the joint's samples arrive;
  - ERROR: JointStates arrive but none carries the joint ("joint 'elbow' not in joint_states
    (present: ...; did you mean 'elbow_joint'?)");
  - STALE: nothing received yet (saying whether anybody publishes), or no sample of the joint
    for more than ``stale_timeout`` s of receipt (wall) time: "no sample for X s", its last
    measured values still in the key/values. Watching every joint before any is known, one
    STALE status named ``<node>: (all joints)`` says what arrived.
- plottable std_msgs/Float64 topics per joint, ``~/<joint>/measured/{amplitude,period,omega}``,
  ``~/<joint>/predicted/{amplitude,period,omega}`` and ``~/<joint>/cycle_detected`` (0/1). A
  joint name that is not a topic token is mapped by
  :func:`~lc_monitor.monitor.joints.topic_tokens` (other characters -> ``_``, ``_`` before a
  leading digit, ``_2``... on a clash); the log says where such a joint publishes.
- ``~/applied_reference`` (sensor_msgs/JointState, reliable, transient local, depth 1000): each
  change of a joint's held reference, ``position`` the value (NaN: none), the header stamp the
  joint's last consumed sample stamp when it was applied (it applies to later samples; -1 ns:
  before the first). ``lcsim analyze`` replays it, so a recorded run analyses offline == online.

Units per joint (m/N prismatic, rad/N·m revolute and continuous): ``joint_types``
(``JOINT=TYPE`` entries), else the URDF on ``robot_description`` (a URDF that does not parse is
a warning; the previous types stay), else the model's mechanics (our plant node's
``joint_type`` or ``<joint>.joint_type``, a model file's), else "units unknown".

Models (:class:`~lc_monitor.monitor.joint_models.ModelBook`, fed by
:class:`~lc_monitor.monitor.model_feed.ModelFeed`): ``model_file`` (the scenario format, one
section per joint: mechanics and optionally gains; "" = none; may change while running),
``controllers`` (ros2_control controllers whose gains to read, relative to this node's
namespace or absolute, in order of precedence), and our own ``plant_node`` / ``controller_node``
("" = none). The log says at start-up and on every change which model each joint uses
(``prediction: elbow: inertia ... from ...``), or ``prediction: no model for elbow (why)``,
which the joint's status then says too; once JointStates arrive, each model file joint they lack
is named. ``controllers``, ``plant_node`` and ``controller_node`` are fixed after start-up.

Reference (hunting around a constant reference, or commanded motion following a moving one):
``reference_topic`` ("" = none; relative names resolve in this node's namespace, reliable QoS)
of ``reference_type`` ``joint_state`` (sensor_msgs/JointState: ``position`` by ``name``, NaN =
none, as a controller's desired state) or ``float64`` (std_msgs/Float64, e.g. our PID's
``reference``, for the joint ``reference_joint``, else the one watched joint). A reference
applies to the samples processed after it arrives, held until the next one. All three may
change while running.

Other parameters: ``publish_rate`` (Hz), ``stale_timeout`` (s, > 0), ``predict``,
``max_joints``, ``detector.*`` and ``hunting.*`` (read-only: the detector's and the hunting
classifier's settings, :data:`~lc_monitor.monitor.core.NODE_DETECTOR_DEFAULTS` and
:data:`~lc_monitor.monitor.core.NODE_HUNTING_DEFAULTS`). The on-set callback checks every value
before a set is accepted and rejects it with the reason and the set's values otherwise.

Bad samples (undecodable, arrays of mismatched lengths, a non-finite or huge position, a
duplicate, backwards or zero stamp: :meth:`MonitorCore.check_sample`) are ignored with a
warning throttled per kind; a joint whose level becomes ERROR or STALE is logged once.

Predictions run in a worker process (a DF table for a new friction model can take seconds to
minutes; the worker keeps its tables, so a gain change is re-predicted in well under a second),
one joint at a time, at low CPU priority so the control loop is not starved, and never block
sample processing.
"""

from __future__ import annotations

from friction_plant.lifecycle import WarningThrottle, run_node, stop_quietly_while_importing

# before the heavy imports below (rclpy, numba): a stop while they run ends the process quietly
stop_quietly_while_importing()

import ctypes
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from friction_plant.cdr import JointStateDecoder
from friction_plant.transport import FastPath, take_raw
from lc_monitor.hunting import hunting_settings
from lc_monitor.measure import LimitCycleDetector
from lc_monitor.monitor.core import (
    NODE_DETECTOR_DEFAULTS,
    NODE_HUNTING_DEFAULTS,
    Prediction,
    predict_sections,
)
from lc_monitor.monitor.joint_models import (
    ModelBook,
    ModelFile,
    read_model_file,
    resolve_node_name,
)
from lc_monitor.monitor.joints import (
    DEFAULT_STALE_TIMEOUT,
    ERROR,
    LEVEL_NAMES,
    MAX_JOINTS,
    OK,
    STALE,
    WARN,
    JointMonitors,
    JointStatus,
    parse_joint_types,
    topic_tokens,
    watched_joints,
)
from lc_monitor.monitor.model_feed import ModelFeed

STATE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
# Outputs (wall-clock rate, a few per second): a reader that receives nothing for a while (a
# recorder frozen or starved) loses what the history overwrote. 1000 = minutes at that rate,
# bounded (each status a few hundred bytes).
OUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
# A reference topic: reliable (a best-effort publisher does not match), deep enough for the
# batches the monitor drains (every BATCH_SLEEP s) at any controller rate.
REFERENCE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST)
# The applied-reference log: a recorder that subscribes late gets what it missed (bounded).
REFERENCE_LOG_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL,
                               history=HistoryPolicy.KEEP_LAST)
REFERENCE_TYPES = ("joint_state", "float64")
MAX_REFERENCE_DRAIN = 1000  # reference messages taken per drain (bounded work per turn)
# As robot_state_publisher offers it: the last description is kept for late joiners.
DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             history=HistoryPolicy.KEEP_LAST)
BATCH_SLEEP = 0.01  # s between drains of joint_states (see _spin_batched)
EXECUTOR_TURN = 0.05  # s of wall time between executor turns while samples flow
LEVEL_CHECK_EVERY = 10  # samples between checks for a change of level (O(1) per joint)
WARN_THROTTLE = 2.0
PLOTS = ("measured/amplitude", "measured/period", "measured/omega", "predicted/amplitude",
         "predicted/period", "predicted/omega", "cycle_detected")
# diagnostic_msgs/DiagnosticStatus level bytes, by JointMonitors level
LEVEL_BYTES = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
               DiagnosticStatus.STALE)



def _worker_init() -> None:
    # The launcher stops us with SIGINT to the group; the worker is stopped by us, quietly. It
    # starts with SIGINT blocked (see MonitorNode._schedule), so a SIGINT that arrives while it
    # is still importing cannot print a KeyboardInterrupt traceback into our log.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # The spawned worker re-imports this module, whose import-time SIGTERM handler raises
    # SystemExit: the pool would catch that inside a running prediction and keep the worker
    # alive. A SIGTERM from outside (a launcher) must end it.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # Die with the node: a node killed with SIGKILL (a launcher's last resort) cannot stop its
    # worker, which would otherwise run on as an orphan. Linux only (prctl PR_SET_PDEATHSIG).
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass  # no prctl here: an orphaned worker then ends when its call queue closes
    parent = multiprocessing.parent_process()
    if parent is not None and os.getppid() != parent.pid:  # died before the request took effect
        os._exit(0)
    try:
        os.nice(10)  # predictions must not starve the lock-step loop on a small machine
    except OSError:
        pass


def _predict(sections: dict[str, Any], name: str, revision: int) -> Prediction:
    return predict_sections(sections, name, revision)


class MonitorNode(Node):
    """Monitor node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("monitor", **kwargs)
        try:
            self._declare()
        except InvalidParameterTypeException as err:  # e.g. stale_timeout:=3 (an integer)
            raise ValueError(str(err)) from None  # one line and exit 2, not a traceback
        det = {k: self.get_parameter(f"detector.{k}").value for k in NODE_DETECTOR_DEFAULTS}
        hunt = hunting_settings({f"hunting.{k}": self.get_parameter(f"hunting.{k}").value
                                 for k in NODE_HUNTING_DEFAULTS})
        self._warned = WarningThrottle(WARN_THROTTLE)
        # Bad start-up values stop the node with the reason (a ValueError, one line).
        self._check_reference(self._params_now())
        self._book = ModelBook(
            model_file=self._read_model_file(self.get_parameter("model_file").value),
            controllers=self._controller_names(self.get_parameter("controllers").value),
            plant_node=self._own_node("plant_node"), pid_node=self._own_node("controller_node"))
        self._mon = JointMonitors(
            self._watch_list(), detector=det, hunting=hunt, book=self._book,
            log_references=True, auto_predict=False,
            stale_timeout=self.get_parameter("stale_timeout").value,
            joint_types=parse_joint_types(self.get_parameter("joint_types").value),
            max_joints=int(self.get_parameter("max_joints").value), warn=self._warn)
        self._fq = self.get_fully_qualified_name()
        self._lock = threading.Lock()   # guards _done (set from the pool's callback thread)
        self._done: list[tuple[str, Prediction]] = []
        self._inflight: Future[Prediction] | None = None
        self._pool: ProcessPoolExecutor | None = None
        self._since_check = 0
        self._decode = JointStateDecoder()
        self._ref_decode = JointStateDecoder()  # its own learnt layout
        self._flags: list[tuple[bool, str]] = []
        self._levels: dict[str, int] = {}
        self._types_logged: dict[str, tuple[str | None, str]] = {}
        self._models_logged: dict[str, str] = {}
        self._unmatched_logged = False
        self._new_file: ModelFile | None = None  # validated by _on_set, installed by _post_set
        self._tokens: dict[str, str] = {}
        self._plots: dict[str, dict[str, Any]] = {}

        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", OUT_QOS)
        self._pub_refs = self.create_publisher(JointState, "~/applied_reference",
                                               REFERENCE_LOG_QOS)
        self._sub_state = self.create_subscription(JointState, "joint_states",
                                                   self._on_state_raw, STATE_QOS, raw=True)
        self._sub_ref: Any = None
        self._subscribe_reference()
        self.create_subscription(String, "robot_description", self._on_description,
                                 DESCRIPTION_QOS)
        self._feed = ModelFeed(self, self._book)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        rate = float(self.get_parameter("publish_rate").value)
        self._pub_timer = self.create_timer(1.0 / rate, self.publish_status, clock=steady)
        self._work_timer = self.create_timer(0.05, self._on_work, clock=steady)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        self._joints_changed()
        self._log_models()

    def _declare(self) -> None:
        d = self.declare_parameter
        self._declare_string_array("joints", "joints to watch, in this order (empty: "
                                   "joint_name if set, else every joint of joint_states)")
        d("joint_name", "", ParameterDescriptor(
            description="one joint to watch when joints is empty (empty: every joint)"))
        self._declare_string_array("joint_types", "JOINT=TYPE entries (prismatic, revolute, "
                                   "continuous): units of those joints, over the URDF's")
        d("hardware_id", "{joint}", ParameterDescriptor(
            description="hardware_id of each joint's DiagnosticStatus ({joint}: its name)"))
        d("stale_timeout", DEFAULT_STALE_TIMEOUT, ParameterDescriptor(
            description="s of receipt (wall) time without a sample before a joint is STALE"))
        d("max_joints", MAX_JOINTS, ParameterDescriptor(
            description="most joints followed when watching every joint", read_only=True))
        d("plant_node", "plant", ParameterDescriptor(
            description="our plant node, whose parameters give joints' mechanics (\"\": none; "
                        "fixed after start-up)"))
        d("controller_node", "pid", ParameterDescriptor(
            description="our PID node, whose parameters give joints' gains (\"\": none; fixed "
                        "after start-up)"))
        d("model_file", "", ParameterDescriptor(
            description="model file (scenario format, one section per joint): mechanics and "
                        "optional gains of joints we do not simulate (\"\": none)"))
        self._declare_string_array("controllers", "ros2_control controllers whose gains to read "
                                   "(relative to this namespace or absolute), first wins; fixed "
                                   "after start-up")
        d("reference_topic", "", ParameterDescriptor(
            description="topic of the joints' references (\"\": none): constant reference = "
                        "hunting, moving reference = commanded motion"))
        d("reference_type", "joint_state", ParameterDescriptor(
            description="joint_state (sensor_msgs/JointState, position by name) or float64 "
                        "(std_msgs/Float64 of reference_joint)"))
        d("reference_joint", "", ParameterDescriptor(
            description="the joint a float64 reference belongs to (\"\": the one watched joint)"))
        d("publish_rate", 4.0, ParameterDescriptor(
            description="status publications per second of wall time (plus on every change)",
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=100.0, step=0.0)]))
        d("predict", True, ParameterDescriptor(
            description="predict the cycle from the loop model (false: measure only)"))
        for key, val in NODE_DETECTOR_DEFAULTS.items():
            d(f"detector.{key}", val, ParameterDescriptor(
                description=f"LimitCycleDetector {key} (fixed after start-up)", read_only=True))
        for key, val in NODE_HUNTING_DEFAULTS.items():
            d(f"hunting.{key}", val, ParameterDescriptor(
                description=f"HuntingClassifier {key} (fixed after start-up)", read_only=True))

    def _joints_changed(self) -> None:
        watched = self._mon.joints
        for joint in watched:  # listed joints' topics exist from the start (a recorder finds
            self._plot_publishers(joint)  # them at once); others' when they appear
        self.get_logger().info(f"watching joints {', '.join(watched)}" if watched else
                               "watching every joint of joint_states")

    def _declare_string_array(self, name: str, description: str) -> None:
        # A parameters file's empty list ([]) leaves a typed parameter unset: make it [].
        self.declare_parameter(name, Parameter.Type.STRING_ARRAY,
                               ParameterDescriptor(description=description))
        try:
            self.get_parameter(name)
        except ParameterUninitializedException:
            self.set_parameters([Parameter(name, Parameter.Type.STRING_ARRAY, [])])

    def _watch_list(self, changes: dict[str, Any] | None = None) -> tuple[str, ...]:
        cur = {n: self.get_parameter(n).value for n in ("joints", "joint_name")}
        cur.update(changes or {})
        return watched_joints(list(cur["joints"]), str(cur["joint_name"]))

    def _params_now(self, changes: list[Parameter] = ()) -> dict[str, Any]:
        """The reference and joint parameters as they are, with ``changes`` applied."""
        cur = {n: self.get_parameter(n).value for n in (
            "joints", "joint_name", "reference_topic", "reference_type", "reference_joint")}
        cur.update({p.name: p.value for p in changes if p.name in cur})
        return cur

    # ---------------------------------------------------------------- model sources
    @staticmethod
    def _read_model_file(path: Any) -> ModelFile | None:
        if not isinstance(path, str):
            raise ValueError(f"model_file must be a path (string), got model_file={path!r}")
        return read_model_file(path) if path else None

    def _controller_names(self, names: Any) -> list[str]:
        # a parameters file writes an empty list as [""]: empty entries are skipped
        return [resolve_node_name(n, self.get_namespace()) for n in list(names) if n]

    def _own_node(self, param: str) -> str | None:
        name = self.get_parameter(param).value
        try:
            return resolve_node_name(name, self.get_namespace()) if name else None
        except ValueError as err:
            raise ValueError(f"{param}: {err}") from None

    # ---------------------------------------------------------------- the reference
    def _check_reference(self, cur: dict[str, Any]) -> None:
        """ValueError naming the bad reference parameter (topic name, type)."""
        kind = cur["reference_type"]
        if kind not in REFERENCE_TYPES:
            raise ValueError(f"reference_type must be one of {', '.join(REFERENCE_TYPES)}, got "
                             f"reference_type={kind!r}")
        topic = cur["reference_topic"]
        if topic:
            try:
                self.resolve_topic_name(str(topic))
            except Exception as err:  # rclpy raises several kinds for a bad name
                why = str(err).split(", at /", 1)[0]
                raise ValueError(f"reference_topic is not a valid topic name, got "
                                 f"reference_topic={topic!r} ({why})") from None
        if not isinstance(cur["reference_joint"], str):
            raise ValueError(f"reference_joint must be a string, got {cur['reference_joint']!r}")

    def _subscribe_reference(self) -> None:
        if self._sub_ref is not None:
            self.destroy_subscription(self._sub_ref)
            self._sub_ref = None
        cur = self._params_now()
        topic = str(cur["reference_topic"])
        self._ref_float = cur["reference_type"] == "float64"
        self._ref_joint = str(cur["reference_joint"])
        if not topic:
            return
        kind = Float64 if self._ref_float else JointState
        self._sub_ref = self.create_subscription(kind, topic, self._on_reference_raw,
                                                 REFERENCE_QOS, raw=True)
        which = f" of joint {self._float_joint() or '(none: set reference_joint)'}" \
            if self._ref_float else ""
        self.get_logger().info(f"reference: {self._sub_ref.topic_name} "
                               f"({kind.__module__.split('.')[0]}/{kind.__name__}){which}")

    def _float_joint(self) -> str:
        """The joint a float64 reference belongs to ("" when it cannot be told)."""
        if self._ref_joint:
            return self._ref_joint
        listed = () if self._mon.watch_all else self._mon.joints
        return listed[0] if len(listed) == 1 else ""

    def _on_reference_raw(self, data: bytes) -> None:
        if self._ref_float:
            joint = self._float_joint()
            if not joint:
                self._warn(f"reference on {self._sub_ref.topic_name} ignored: a float64 "
                           "reference needs reference_joint (several joints watched)")
                return
            try:
                value = float(deserialize_message(data, Float64).data)
            except Exception as err:  # rclpy raises several kinds for a malformed message
                self._warn(f"reference ignored: cannot decode a Float64 ({err})")
                return
            self._mon.on_reference((joint,), (value,))
        else:
            try:
                _, _, names, position, _, _ = self._ref_decode(data)
            except ValueError as err:
                self._warn(f"reference ignored: {err}")
                return
            if len(position) != len(names):
                self._warn(f"reference with {len(names)} names and {len(position)} positions "
                           "ignored")
                return
            self._mon.on_reference(names, position)
        self._publish_reference_log()

    def drain_references(self) -> int:
        """Handle the reference messages queued now (at most :data:`MAX_REFERENCE_DRAIN`), so a
        fast reference keeps pace with the samples between executor turns; return how many."""
        sub = self._sub_ref
        n = 0
        while sub is not None and n < MAX_REFERENCE_DRAIN:
            got = take_raw(sub)
            if got is None:
                break
            self._on_reference_raw(got[0])
            n += 1
        return n

    def _publish_reference_log(self) -> None:
        # one message per stamp; a joint applied twice between two samples: two messages
        msg: JointState | None = None
        msg_ns = -1
        for joint, after_ns, value in self._mon.take_reference_log():
            if msg is not None and (msg_ns != after_ns or joint in msg.name):
                self._pub_refs.publish(msg)
                msg = None
            if msg is None:
                msg_ns = after_ns
                msg = JointState()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(after_ns, 1_000_000_000)
            msg.name.append(joint)
            msg.position.append(value)
            # every array filled (some CDR readers refuse empty float64[] arrays)
            msg.velocity.append(math.nan)
            msg.effort.append(math.nan)
        if msg is not None:
            self._pub_refs.publish(msg)

    # ---------------------------------------------------------------- parameters of this node
    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        # Build what the set configures (the detector config, the publish period, the joint
        # types, the timeout, the model file) before accepting it: nothing may fail after
        # acceptance.
        try:
            new_file = self._new_file
            for p in changes:
                if p.name in ("plant_node", "controller_node", "controllers") \
                        and p.value != self.get_parameter(p.name).value:
                    if p.name == "controllers":
                        self._controller_names(p.value)  # a bad name is said first
                    raise ValueError(f"{p.name} cannot change while running (restart the "
                                     f"monitor), got {p.name}={p.value!r}")
                if p.name == "publish_rate":
                    rate = float(p.value)
                    if not (math.isfinite(rate) and 0.0 < rate):
                        raise ValueError(f"publish_rate must be finite and > 0, "
                                         f"got publish_rate={p.value!r}")
                    int(1e9 / rate)
                if p.name == "stale_timeout":
                    JointMonitors.check_timeout(p.value)
                if p.name == "joint_types":
                    parse_joint_types(p.value)
                if p.name == "hardware_id" and not isinstance(p.value, str):
                    raise ValueError(f"hardware_id must be a string, got {p.value!r}")
                if p.name == "model_file":
                    new_file = self._read_model_file(p.value)
            self._check_reference(self._params_now(changes))
            det = {k: self.get_parameter(f"detector.{k}").value for k in NODE_DETECTOR_DEFAULTS}
            det.update({p.name.split(".", 1)[1]: p.value for p in changes
                        if p.name.startswith("detector.")})
            LimitCycleDetector(**det)
        except Exception as err:  # any failure to build is a rejection, never a dead node
            names = ", ".join(f"{p.name}={p.value!r}" for p in changes)
            return SetParametersResult(successful=False, reason=f"{err} (rejected set: {names})")
        self._new_file = new_file
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        names = {p.name for p in changes}
        if names & {"joints", "joint_name"}:
            self._mon.set_joints(self._watch_list())
            self._flags = []
            self._joints_changed()
        if names & {"reference_topic", "reference_type", "reference_joint"}:
            self._subscribe_reference()
        for p in changes:
            if p.name == "publish_rate":
                self._pub_timer.timer_period_ns = int(1e9 / float(p.value))
            if p.name == "stale_timeout":
                self._mon.stale_timeout = JointMonitors.check_timeout(p.value)
            if p.name == "joint_types":
                self._mon.set_joint_types(parse_joint_types(p.value))
            if p.name == "model_file":
                label = self._new_file.path if self._new_file is not None else "none"
                self.get_logger().info(f"model file: {label}")
                self._mon.models_changed(self._book.set_model_file(self._new_file))

    def _on_description(self, msg: String) -> None:
        try:
            types = self._mon.set_urdf(msg.data)
        except ValueError as err:
            self.get_logger().warning(f"robot_description ignored: {err}")
            return
        self.get_logger().info(f"robot_description: {len(types)} joints")

    # ---------------------------------------------------------------- the loop's models
    def _log_models(self) -> None:
        """Log the model of each joint the book or the monitor knows, when it is new or changed."""
        book = self._book
        for joint in dict.fromkeys([*book.joints, *self._mon.joints]):
            line = book.model(joint).line
            if self._models_logged.get(joint) != line:
                self._models_logged[joint] = line
                self.get_logger().info(line)

    def _log_unmatched(self) -> None:
        if self._unmatched_logged or not self._mon.received:
            return
        self._unmatched_logged = True
        for line in self._book.unmatched(self._mon.present(time.monotonic())):
            self.get_logger().warning(line)

    # ---------------------------------------------------------------- predictions
    def _schedule(self) -> None:
        if not bool(self.get_parameter("predict").value) or self._inflight is not None:
            return
        for joint in self._mon.joints:
            core = self._mon.core(joint)
            req = core.prediction_request()
            if req is not None:
                break
        else:
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                initializer=_worker_init)
        revision, sections = req
        # The worker process is spawned by submit(): it inherits this thread's signal mask, so
        # it starts with SIGINT blocked until _worker_init ignores it. Ours is restored at once
        # (a SIGINT that came meanwhile is delivered then).
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            fut = self._pool.submit(_predict, sections, "online", revision)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        self._inflight = fut
        cur = core.prediction
        if cur.state == "pending":  # say what we wait for; a real old prediction stays shown
            core.set_prediction(Prediction(
                state="pending", revision=cur.revision,
                reason="computing (a new friction model's DF table can take minutes)"))

        def done(f: Future) -> None:
            try:
                pred = f.result()
            except Exception as err:  # a worker crash must not kill the node
                pred = Prediction(state="error", reason=f"prediction failed: {err}",
                                  revision=revision)
            with self._lock:
                self._done.append((joint, pred))

        fut.add_done_callback(done)

    def _on_work(self) -> None:
        publish = bool(self._mon.models_changed(self._feed.poll()))
        self._log_models()
        self._log_unmatched()
        with self._lock:
            done, self._done = self._done, []
        if done:
            self._inflight = None
            for joint, pred in done:
                if joint in self._mon.joints:  # not dropped from the list meanwhile
                    publish |= self._mon.core(joint).set_prediction(pred)
        if publish:
            self.publish_status()
        self._schedule()

    # ---------------------------------------------------------------- samples and output
    def _on_state_raw(self, data: bytes) -> None:
        # Raw CDR and a learnt fixed-layout decoder: no message object per sample (the loop's
        # CPU budget: this process shares two cores with the plant and the controller).
        try:
            sec, nsec, names, position, velocity, _ = self._decode(data)
        except ValueError as err:
            self._warn(f"sample ignored: {err}")
            return
        self._mon.on_message(sec * 1_000_000_000 + nsec, names, position, time.monotonic(),
                             velocity)
        self._since_check += 1
        if self._since_check >= LEVEL_CHECK_EVERY:
            self._since_check = 0
            if self._mon.level_keys() != self._flags:
                self.publish_status()

    def _warn(self, text: str) -> None:
        if self._warned.due(text, now=time.monotonic()):
            self.get_logger().warning(text)

    def _plot_publishers(self, joint: str) -> dict[str, Any]:
        pubs = self._plots.get(joint)
        if pubs is None:
            self._tokens = topic_tokens([*self._tokens, joint])
            tok = self._tokens[joint]
            if tok != joint:
                self.get_logger().info(f"joint {joint!r} is not a topic name token: its values "
                                       f"are published on ~/{tok}/...")
            pubs = self._plots[joint] = {
                name: self.create_publisher(Float64, f"~/{tok}/{name}", OUT_QOS)
                for name in PLOTS}
        return pubs

    def _log_changes(self, joint: str, level: int, message: str) -> None:
        old = self._levels.get(joint)
        self._levels[joint] = level
        if level != old and level in (ERROR, STALE):
            self.get_logger().warning(f"{joint or 'joint_states'}: {LEVEL_NAMES[level]} "
                                      f"{message}")
        elif joint and old in (ERROR, STALE) and level in (OK, WARN):
            self.get_logger().info(f"{joint}: samples arrive")
        if joint:
            kind = self._mon.joint_type(joint)
            if self._types_logged.get(joint) != kind:
                self._types_logged[joint] = kind
                self.get_logger().info(f"joint {joint}: {kind[0] or 'units unknown'}"
                                       f"{f' (from {kind[1]})' if kind[0] else ''}")

    def publish_status(self) -> list[JointStatus]:
        """Publish every joint's status on /diagnostics and the plot topics; return them."""
        now = time.monotonic()
        publishers = None if self._mon.received else self._sub_state.get_publisher_count()
        statuses = self._mon.statuses(now, publishers=publishers,
                                      topic=self._sub_state.topic_name)
        self._flags = self._mon.level_keys()
        arr = DiagnosticArray()
        stamps = [s.status.last_stamp_ns for s in statuses if s.status.last_stamp_ns is not None]
        if stamps:
            arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(max(stamps), 1_000_000_000)
        hw = str(self.get_parameter("hardware_id").value)
        for js in statuses:
            self._log_changes(js.joint, js.level, js.message)
            name = f"{self._fq}: {js.joint or '(all joints)'}"
            ds = DiagnosticStatus(level=LEVEL_BYTES[js.level], name=name, message=js.message,
                                  hardware_id=hw.replace("{joint}", js.joint))
            ds.values = [KeyValue(key=k, value=v) for k, v in js.key_values().items()]
            arr.status.append(ds)
            if not js.joint:
                continue
            m, p = js.status.measured, js.status.predicted
            pubs = self._plot_publishers(js.joint)
            for key, val in (("measured/amplitude", m.amplitude), ("measured/period", m.period),
                             ("measured/omega", m.omega), ("predicted/amplitude", p.amplitude),
                             ("predicted/period", p.period), ("predicted/omega", p.omega),
                             ("cycle_detected", 1.0 if js.status.detected else 0.0)):
                pubs[key].publish(Float64(data=float(val)))
        self._pub_diag.publish(arr)
        return statuses

    def shutdown_worker(self) -> None:
        """Stop the prediction worker (a running prediction is abandoned)."""
        if self._pool is None:
            return
        # concurrent.futures has no public handle on its worker processes, and waiting for a
        # running prediction (minutes for a new DF table) is what must not happen here.
        # SIGKILL, not SIGTERM: a worker still importing would run the node module's quiet-stop
        # handler and print its SystemExit into our log; the prediction is abandoned anyway.
        procs = list(self._pool._processes.values())
        for proc in procs:
            if proc.is_alive():
                proc.kill()
        for proc in procs:
            proc.join()
        # With the worker gone the pool's manager thread ends at once; waiting for it here
        # leaves nothing for concurrent.futures' exit hook (which would otherwise write to the
        # closed wake-up pipe and print a traceback at interpreter exit).
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None


def executor_turn(executor: Any, *, budget: float = 0.001, limit: int = 8) -> int:
    """Run callbacks that are ready now (at most ``limit``, for about ``budget`` s); return how
    many ran.

    ``spin_once`` runs one callback per call, so a chain such as parameter event -> work timer ->
    publication takes one (paced) turn per link. The bounds matter under sim time: a ``/clock``
    message is ready again at every wait, and each further wait rebuilds the wait set (~0.4 ms).
    """
    from rclpy.executors import ShutdownException, TimeoutException

    end = time.monotonic() + budget
    done = 0
    while done < limit:
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(0.0)
        except (TimeoutException, ShutdownException):
            break
        handler()
        if handler.exception() is not None:
            raise handler.exception()
        handler.result()
        done += 1
        if time.monotonic() >= end:
            break
    return done


def _spin_batched(node: Node, fast: FastPath, *, every: int = 100, idle: float = 0.002,
                  batch: float = BATCH_SLEEP, turn: float = EXECUTOR_TURN,
                  drain: Callable[[], int] | None = None) -> None:
    """Spin like :func:`friction_plant.transport.spin_fast`, but drain samples in batches.

    The monitor is off the loop's critical path: after draining what has arrived it sleeps
    ``batch`` s (the writer's deep history keeps every sample), so it wakes a hundred times a
    second instead of once per sample, and leaves the CPU to the plant and the controller. The
    executor (parameter services, timers, parameter events) gets a turn every ``turn`` s: one
    turn rebuilds a wait set over all of the node's entities in Python (~0.4 ms here), and runs
    a few callbacks, too few for a reference topic at a controller's rate: ``drain`` (the
    references) is called before each batch of samples.
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    next_turn = 0.0
    try:
        while node.context.ok():
            if drain is not None:
                drain()
            n = 0
            while n < every and fast.poll(idle if n == 0 else 0.0):
                n += 1
            now = time.monotonic()
            if not n or now >= next_turn:
                executor_turn(executor)
                next_turn = now + turn
            if n:
                time.sleep(batch)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def main(args: list[str] | None = None) -> None:
    """Console entry point ``monitor``."""
    run_node("monitor", args, MonitorNode,
             lambda node: _spin_batched(node, FastPath(node, node._sub_state, node._on_state_raw),
                                        drain=node.drain_references),
             cleanup=MonitorNode.shutdown_worker)



if __name__ == "__main__":
    main()
