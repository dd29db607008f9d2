"""The ``plant`` node: masses with friction over DDS (ROS plumbing only; physics in plant.py).

One node integrates one joint or several (``joints``), each its own mass (inertia), friction
model, ``joint_type``, ``x0``, ``v0`` and ``external_force``; the joints share ``control_period``,
``substep`` and the clock and watchdog settings, and are stepped together, one sample for all.

Topics (relative names)
    ``joint_states`` (sensor_msgs/JointState, published): every joint in ``joints`` order,
    ``position`` [m or rad], ``velocity`` [m/s or rad/s], ``effort`` [N or N m] = the command
    applied over the interval that ends at this sample (0 at the first); every array filled.
    Stamp ``t0 + k * control_period`` in integer ns.
    ``friction_force`` (geometry_msgs/WrenchStamped, published if ``publish_friction``): one
    message per joint and sample, ``wrench.force.x`` = that joint's friction force ``F_f`` [N or
    N m] at the same stamp (``m x'' = u - F_f``), ``header.frame_id`` = the joint name.
    ``joint_commands`` (sensor_msgs/JointState, subscribed): ``effort`` of every joint [N or
    N m], as topic-based ros2_control hardware sends it; matched by joint name (an unnamed
    command carries one effort per joint, in our order).
    ``/clock`` (rosgraph_msgs/Clock, published in lock-step mode).

Parameters
    One joint (no ``joints`` in the params file): ``mass``, ``external_force``, ``x0``, ``v0``,
    ``joint_name``, ``joint_type``, ``friction.model`` and ``friction.<key>``, plus the shared
    ones below. Several joints: ``joints`` (string array, read-only) and for each joint ``J``
    ``J.mass``, ``J.external_force``, ``J.x0``, ``J.v0``, ``J.joint_type``, ``J.friction.model``,
    ``J.friction.<key>``; each starts from the joint's own value in the params file, else the
    shared one (``mass``, ``friction.*``, ...: a joint's own ``friction.model`` replaces the shared
    friction whole), as :func:`lc_monitor.scenario.joint_sections` reads the file. Shared by all
    joints: ``control_period``, ``substep``, ``clock_mode``, ``command_timeout``,
    ``lockstep_timeout``, ``publish_friction``, ``wait_for_subscribers``, ``end_time``.
    Required: ``mass`` and ``friction.model`` (per joint, own or shared); a node started without
    them refuses to start with one line naming what is missing (exit 2), rather than integrate a
    default mass and friction law.

Clock modes (``clock_mode``)
    ``lockstep`` (default): the plant owns time. It publishes ``/clock`` and the state of sample
    ``k``, waits for the command stamped with that sample's stamp, then advances one
    ``control_period``. With no such command within ``lockstep_timeout`` seconds of wall time it
    holds the last command (throttled warning) and advances anyway, so it never deadlocks. Before
    ``t = 0`` it waits until ``wait_for_subscribers`` readers of ``joint_states`` and a writer of
    ``joint_commands`` are matched, so a run is deterministic.
    ``realtime``: a wall-clock timer at ``control_period``; stamps from the node's clock.

One ``/clock`` per ROS domain: a lock-step plant must be the only ``/clock`` publisher of its
domain (a second one, e.g. the plant of a second loop under ``/arm2``, or a bag replay, would make
every sim-time node there see a jumping clock). The plant checks the graph on every timer tick
(every 5-50 ms of wall time, from start-up on): when another node publishes ``/clock`` it refuses
to start, or stops stepping, with one line naming that node, and exits 2. Two plants started
together may both see each other and both stop; the rule is: one loop per domain. ``lcsim run``
leases a ``ROS_DOMAIN_ID`` of its own per run; under ``ros2 launch`` give each loop its own
``ROS_DOMAIN_ID`` (or run the second plant with ``clock_mode:=realtime``).

Watchdog: no fresh finite command for ``command_timeout`` seconds of plant time -> effort 0 and
a warning. Bad commands (non-finite or huge efforts, mismatched arrays, missing joints, stale or
backwards stamps, undecodable payloads) are ignored with a throttled warning and never
integrated; a step that overflows holds the joint's last finite state (see
:mod:`friction_plant.lockstep`). The state machine of both modes and the watchdog is
:class:`friction_plant.lockstep.Stepper`; the wire format is :mod:`friction_plant.cdr`, the
hot-path spinning :mod:`friction_plant.transport`. Parameters are validated in the on-set callback
by building every joint's plant (node config, plant parameters, friction model and the Plant with
its contact-stability check) exactly as the post-set callback will; an invalid set is rejected
with the core's reason (naming the joint: ``plant.elbow.mass must be > 0``) plus the names and
values of the set, and the node keeps running. ``end_time`` > 0 stops stepping after the sample
at ``end_time`` (what ``lcsim run`` uses to end a run of known length).
"""

from __future__ import annotations

from friction_plant.lifecycle import (
    WarningThrottle,
    required_joints,
    run_node,
    stop_quietly_while_importing,
)

# before the heavy imports below (rclpy, numba): a stop while they run ends the process quietly
stop_quietly_while_importing()

import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from friction_plant.cdr import CdrTemplate, JointStateDecoder, joint_state_template
from friction_plant.lockstep import (
    JOINT_TYPES,
    ClockWriterCheck,
    NodeConfig,
    Notice,
    Stepper,
)
from friction_plant.models import MODEL_NAMES, make_model
from friction_plant.plant import (
    DEFAULT_SUBSTEP,
    PLANT_KEYS,
    REQUIRED_PARAMETERS,
    Plant,
    plant_from_parameters,
)
from friction_plant.transport import (
    FastPath,
    RCLError,
    parameter_overrides,
    spin_fast,
)

# Reliable queues. Real time: keep-last, a reader that lags loses the oldest samples (the recorder
# counts them, metadata.yaml ``lcsim_recording``); 10000 = 50 s at 200 Hz, bounded (a few MB).
# Lock-step: keep-all, nothing is ever overwritten. Fast DDS bounds a keep-all writer's history
# (max_samples 5000, measured); when it is full because a keep-all reader (the recorder) has not
# taken its samples, publish blocks for max_blocking_time (100 ms) and then fails, the sample not
# written: _send retries, so a reader that cannot keep up slows the loop (back-pressure).
STATE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
LOCKSTEP_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_ALL)
COMMAND_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
WARN_THROTTLE = 2.0  # s between repeated warnings of one kind
MAX_SUBSTEPS = 1e5  # physics substeps per control period (~ms of CPU per step at most)


def _f(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]


def _desc(text: str, lo: float | None = None, hi: float | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text)
    if lo is not None:
        d.floating_point_range = _f(lo, math.inf if hi is None else hi)
    return d


def _friction_defaults() -> dict[str, float]:
    """Every friction parameter of every model with a default (first model that has it)."""
    out: dict[str, float] = {}
    for name in MODEL_NAMES:
        for key, val in make_model(name).params.items():
            out.setdefault(key, float(val))
    return out


def _model_defaults(model: Any) -> dict[str, float]:
    """The defaults of model ``model`` (none for an unknown name: the build reports it)."""
    if not isinstance(model, str) or model not in MODEL_NAMES:
        return {}
    return {k: float(v) for k, v in make_model(model).params.items()}


def _model_keys(model: str) -> set[str]:
    try:
        return set(make_model(model).params)
    except ValueError:
        return set()


def _like(default: Any, value: Any) -> Any:
    """``value`` (a shared value from the params file) typed as the parameter's ``default``."""
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


@dataclass(frozen=True)
class _Joint:
    """What one joint's parameters build (:meth:`PlantNode._build`)."""

    name: str
    joint_type: str
    plant: Plant


# Node settings every joint shares: (name, default, description).
_SHARED: tuple[tuple[str, Any, ParameterDescriptor], ...] = (
    ("control_period", 0.005, _desc("one control period [s]", 1e-6, 10.0)),
    ("substep", DEFAULT_SUBSTEP, _desc("internal physics step [s], <= control_period",
                                       1e-9, 10.0)),
    ("clock_mode", "lockstep", _desc("lockstep (owns /clock) or realtime (wall timer)")),
    ("command_timeout", 0.05,
     _desc("watchdog: no fresh command for this long [s, plant time] -> effort 0", 0.0)),
    ("lockstep_timeout", 0.5,
     _desc("lock-step: wait this long [s, wall] for a command, then hold the last", 0.0)),
    ("publish_friction", True, _desc("publish friction_force (WrenchStamped)")),
    ("wait_for_subscribers", 1, ParameterDescriptor(
        description="lock-step: joint_states readers to wait for before t = 0",
        integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)])),
    ("end_time", 0.0, _desc("stop stepping after the sample at this time [s]; 0 = never", 0.0)),
)
# A joint's own settings (besides friction.*): (key, default, description).
_PER_JOINT: tuple[tuple[str, Any, str, float | None], ...] = (
    ("mass", 1.0, "moving mass [kg] (inertia [kg m^2] of a revolute joint), > 0", 0.0),
    ("external_force", 0.0, "constant external force f_ext [N or N m]", None),
    ("x0", 0.0, "initial position [m or rad]", None),
    ("v0", 0.0, "initial velocity [m/s or rad/s]", None),
    ("joint_type", "prismatic",
     f"one of {', '.join(JOINT_TYPES)}: the units of position, velocity and effort "
     "(m, m/s, N or rad, rad/s, N m; mass is then an inertia in kg m^2)", None),
)


class PlantNode(Node):
    """Plant node; see the module docstring for topics, modes and parameters.

    Raises
    ------
    ValueError
        (At construction.) A required parameter not given (``mass``, ``friction.model``, per
        joint), or parameters from which a joint's plant cannot be built.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant", **kwargs)
        given = parameter_overrides(self)
        joints = required_joints(self.get_fully_qualified_name(), given, REQUIRED_PARAMETERS)
        self._multi = bool(joints)
        d = self.declare_parameter
        for name, default, desc in _SHARED:
            d(name, default, desc)
        if joints:
            d("joints", Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                description="the joints, in joint_states order (each has its own J.* parameters)",
                read_only=True))
        else:
            d("joint_name", "joint1", _desc("joint name in joint_states and joint_commands"))
        self._names = joints or (str(self.get_parameter("joint_name").value),)
        self._prefixes = [f"{j}." for j in joints] if joints else [""]
        # Friction: the union of all models' parameters, plus any extra ones in the params file
        # (e.g. GMS with more elements), so one file configures any model.
        self._file_model: list[Any] = []
        self._file_friction: list[set[str]] = []
        for prefix in self._prefixes:
            self._declare_joint(prefix, given)

        # Build everything once: a bad params file stops the node with the core's reason.
        cfg, built = self._build(self._values())
        self._stepper = Stepper(cfg, [j.plant for j in built])
        self._clock_check = ClockWriterCheck()
        self._friction_sig = [(j.plant.friction.name, dict(j.plant.friction.params))
                              for j in built]
        self._joint_types = [j.joint_type for j in built]

        self._state_cdr = joint_state_template(self._names)
        self._clock_cdr = CdrTemplate(ClockMsg(), [("i", "clock.sec"), ("I", "clock.nanosec")])
        self._friction_cdr = []
        for name in self._names:
            friction_msg = WrenchStamped()
            friction_msg.header.frame_id = name
            self._friction_cdr.append(CdrTemplate(friction_msg, [
                ("i", "header.stamp.sec"), ("I", "header.stamp.nanosec"),
                ("d", "wrench.force.x")]))
        self._cmd_decode = JointStateDecoder()
        self._warned = WarningThrottle(WARN_THROTTLE)  # throttled notices, per kind
        lockstep = cfg.clock_mode == "lockstep"
        state_qos = LOCKSTEP_QOS if lockstep else STATE_QOS
        self._pub_state = self.create_publisher(JointState, "joint_states", state_qos)
        self._pub_friction = self.create_publisher(WrenchStamped, "friction_force", state_qos)
        self._friction_readers = 0
        self._pub_clock = (self.create_publisher(ClockMsg, "/clock", LOCKSTEP_QOS)
                           if lockstep else None)
        self._sub_cmd = self.create_subscription(JointState, "joint_commands",
                                                 self._on_command_raw, COMMAND_QOS, raw=True)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg.clock_mode == "lockstep":
            # Steady-clock timer: start-up matching, the lock-step timeout and the one-/clock
            # check (never sim time).
            tick = max(0.005, min(0.05, cfg.lockstep_timeout / 4 if cfg.lockstep_timeout else 0.05))
            self._timer = self.create_timer(tick, self._on_lockstep_timer, clock=self._steady)
        else:
            self._timer = self.create_timer(cfg.control_period, self._on_realtime_tick,
                                            clock=self._steady)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        if not self._multi:
            (j,) = built
            self.get_logger().info(
                f"plant: {j.plant.friction.name} friction, mass {j.plant.params.mass} kg, period "
                f"{cfg.control_period} s, {cfg.clock_mode} mode, {cfg.joint_type} joint")
        else:
            each = "; ".join(
                f"{j.name}: {j.joint_type}, {j.plant.friction.name} friction, "
                f"{'inertia' if j.joint_type == 'revolute' else 'mass'} {j.plant.params.mass} "
                f"{'kg m^2' if j.joint_type == 'revolute' else 'kg'}" for j in built)
            self.get_logger().info(
                f"plant: {len(built)} joints, period {cfg.control_period} s, {cfg.clock_mode} "
                f"mode: {each}")

    def _declare_joint(self, prefix: str, given: Mapping[str, Parameter]) -> None:
        """Declare one joint's parameters (``prefix`` = ``J.``, or ``""`` for a single joint).

        A joint's parameter starts from its own value in the params file, else the shared one
        (the override of ``J.key`` wins in ``declare_parameter``; the default is the shared
        value), as :func:`lc_monitor.scenario.joint_sections` reads the file.
        """
        d = self.declare_parameter

        def shared(key: str, default: Any) -> Any:
            par = given.get(key)
            return default if par is None or not prefix else _like(default, par.value)

        for key, default, text, lo in _PER_JOINT:
            d(prefix + key, shared(key, default), _desc(text, lo))
        own_model = bool(prefix) and f"{prefix}friction.model" in given
        # a joint's own friction.model replaces the shared friction whole; without one its
        # friction.* keys are merged over the shared ones
        sources = [f"{prefix}friction."] if own_model or not prefix else \
            ["friction.", f"{prefix}friction."]
        file_friction: dict[str, Any] = {}
        for src in sources:
            for name, par in given.items():
                if name.startswith(src) and name != src + "model" and "." not in name[len(src):]:
                    file_friction[name[len(src):]] = par.value
        model_par = given.get(f"{prefix}friction.model") if own_model or not prefix else \
            given.get("friction.model")
        model = model_par.value if model_par is not None else "paper"
        d(f"{prefix}friction.model", model,
          _desc(f"friction model, one of {', '.join(MODEL_NAMES)}"))
        # defaults: the file's values, then the file model's own defaults (what the scenario
        # loader and simulate use), then the first model's that has the key
        fallback = {**_friction_defaults(), **_model_defaults(model)}
        for key in sorted(set(fallback) | set(file_friction)):
            value = _like(fallback.get(key, 0.0), file_friction.get(key, fallback.get(key, 0.0)))
            d(f"{prefix}friction.{key}", value,
              _desc(f"friction parameter {key} (used by the models that have it)"))
        self._file_model.append(self.get_parameter(f"{prefix}friction.model").value)
        self._file_friction.append(set(file_friction))

    @property
    def config(self) -> NodeConfig:
        """The node-level settings in force (replaced whole by a parameter set)."""
        return self._stepper.cfg

    # ---------------------------------------------------------------- parameters
    def _values(self, changes: Iterable[Parameter] = ()) -> dict[str, Any]:
        vals = {name: p.value for name, p in self.get_parameters_by_prefix("").items()}
        for p in changes:
            vals[p.name] = p.value
        return vals

    def _build(self, v: Mapping[str, Any]) -> tuple[NodeConfig, list[_Joint]]:
        first = self._prefixes[0]
        cfg = NodeConfig(
            control_period=v["control_period"], x0=v[first + "x0"], v0=v[first + "v0"],
            joint_name=self._names[0] if self._multi else str(v["joint_name"]),
            clock_mode=str(v["clock_mode"]),
            command_timeout=v["command_timeout"], lockstep_timeout=v["lockstep_timeout"],
            publish_friction=bool(v["publish_friction"]),
            wait_for_subscribers=int(v["wait_for_subscribers"]), end_time=v["end_time"],
            joint_type=str(v[first + "joint_type"]),
            joints=self._names if self._multi else ())
        built = []
        for name, prefix, file_model, file_keys in zip(
                self._names, self._prefixes, self._file_model, self._file_friction, strict=True):
            where = f"plant.{name}" if self._multi else "plant"
            joint_type = v[prefix + "joint_type"]
            if joint_type not in JOINT_TYPES:
                raise ValueError(f"{where}.joint_type must be one of {JOINT_TYPES}, got "
                                 f"{where}.joint_type={joint_type!r}")
            model = v[f"{prefix}friction.model"]
            keys = _model_keys(model) if model in MODEL_NAMES else set()
            if model == file_model:
                keys |= file_keys
            # the one validation path for plant parameters: the whole Plant is built and checked
            plant = plant_from_parameters({
                **{k: v[prefix + k] for k in PLANT_KEYS if k != "substep"},
                "substep": v["substep"], "control_period": cfg.control_period,
                "friction": {"model": model,
                             **{k: v[f"{prefix}friction.{k}"] for k in sorted(keys)}}},
                where=where)
            built.append(_Joint(name, str(joint_type), plant))
        substep = built[0].plant.params.substep
        if cfg.control_period > MAX_SUBSTEPS * substep:
            raise ValueError(f"substep must be >= control_period / {MAX_SUBSTEPS:g} (a step of "
                             "the loop must stay cheap), got substep="
                             f"{substep}, control_period={cfg.control_period}")
        return cfg, built

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        # Accept only a set from which every joint's plant can be built (_build builds them, with
        # the contact-stability check): nothing that _post_set does may fail after acceptance.
        try:
            cfg, built = self._build(self._values(changes))
            fixed = ("clock_mode", "control_period", "joint_name", "joint_type",
                     "wait_for_subscribers") if not self._multi else \
                ("clock_mode", "control_period", "wait_for_subscribers")
            for name in fixed:
                if getattr(cfg, name) != getattr(self.config, name):
                    raise ValueError(f"{name} cannot change while running, "
                                     f"got {name}={getattr(cfg, name)!r}")
            if self._multi:
                for j, old in zip(built, self._joint_types, strict=True):
                    if j.joint_type != old:
                        raise ValueError(f"{j.name}.joint_type cannot change while running, "
                                         f"got {j.name}.joint_type={j.joint_type!r}")
        except Exception as err:  # any failure to build is a rejection, never a dead node
            names = ", ".join(f"{p.name}={p.value!r}" for p in changes)
            return SetParametersResult(successful=False,
                                       reason=f"{err} (rejected set: {names})")
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        # Runs between two steps (single-threaded executor): swap every joint's plant at once.
        cfg, built = self._build(self._values())
        self._stepper.cfg = cfg
        plants = self._stepper.plants
        for j, joint in enumerate(built):
            old = plants[j]
            params, friction = joint.plant.params, joint.plant.friction
            sig = (friction.name, dict(friction.params))
            if sig == self._friction_sig[j]:
                new = Plant(params, old.friction)
                try:
                    new.set_state_vector(old.get_state_vector())
                except ValueError:  # a non-finite friction state: restart the element virgin
                    new = Plant(params, old.friction, x0=old.state.x, v0=old.state.v)
            else:
                # A new friction law starts virgin at the current position and velocity.
                new = Plant(params, friction, x0=old.state.x, v0=old.state.v)
                self._friction_sig[j] = sig
            plants[j] = new

    # ---------------------------------------------------------------- publishing
    def _publish(self) -> None:
        st = self._stepper
        sec, nsec = divmod(st.stamp_ns(), 1_000_000_000)
        states = [p.state for p in st.plants]
        # The state first: it is the critical path to the controller; the rest overlaps its work.
        self._send(self._pub_state, self._state_cdr.pack(
            sec, nsec, *[s.x for s in states], *[s.v for s in states], *st.applied))
        if self._pub_clock is not None:
            self._send(self._pub_clock, self._clock_cdr.pack(sec, nsec))
        if self._stepper.cfg.publish_friction and self._friction_listened():
            for cdr, s in zip(self._friction_cdr, states, strict=True):
                self._send(self._pub_friction, cdr.pack(sec, nsec, s.friction_force))

    def _send(self, pub: Any, data: bytes) -> None:
        # Back-pressure (see LOCKSTEP_QOS): a full keep-all history fails the publish after
        # 100 ms; try again until a reader took its samples (or the reader is gone and
        # unmatched). A failure with the context shut down is the stop request: re-raise.
        while True:
            try:
                pub.publish(data)
                return
            except RCLError:
                if not self.context.ok():
                    raise
                self.get_logger().warning(
                    f"{pub.topic_name}: a reader is behind (keep-all history full), waiting",
                    throttle_duration_sec=WARN_THROTTLE)

    def _friction_listened(self) -> bool:
        # A publish that nobody reads still costs ~10 us of the loop's critical path. Without
        # readers the count is asked every sample (~2 us), so a new reader misses nothing after
        # its match; with readers, every 64th.
        if self._friction_readers == 0 or self._stepper.k % 64 == 0:
            self._friction_readers = self._pub_friction.get_subscription_count()
        return self._friction_readers > 0

    def _log(self, notices: list[Notice]) -> None:
        log = self.get_logger()
        now = time.monotonic()
        for level, text, throttled in notices:
            if throttled and not self._warned.due(text, now=now):
                continue
            # Two call sites: rclpy refuses one call site logging at two severities.
            if level == "warning":
                log.warning(text)
            else:
                log.info(text)
        notices.clear()

    # ---------------------------------------------------------------- callbacks
    def _on_command_raw(self, data: bytes) -> None:
        try:
            sec, nsec, names, _, _, effort = self._cmd_decode(data)
        except ValueError as err:
            self.get_logger().warning(f"joint_commands ignored: {err}",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        st = self._stepper
        if st.command(sec * 1_000_000_000 + nsec, names, effort):
            self._publish()
        if st.notices:
            self._log(st.notices)

    def _ready(self) -> bool:
        need = self._stepper.cfg.wait_for_subscribers
        if need == 0:
            return True
        return (self._pub_state.get_subscription_count() >= need
                and self._sub_cmd.get_publisher_count() >= 1)

    def _check_clock(self) -> None:
        """The one-/clock-per-domain rule (:func:`friction_plant.lockstep.check_clock_writers`).

        Raises ClockConflict (a ValueError: run_node prints its one line and exits 2).
        """
        if self.count_publishers("/clock") <= 1:  # ours is one of them: nothing to look at
            return
        infos = self.get_publishers_info_by_topic("/clock")
        writers = [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]
        self._clock_check(writers, self.get_fully_qualified_name(), now=time.monotonic())

    def _on_lockstep_timer(self) -> None:
        st = self._stepper
        if not st.finished:
            self._check_clock()
        if st.tick(self._ready):
            self._publish()
        if st.notices:
            self._log(st.notices)

    def _on_realtime_tick(self) -> None:
        st = self._stepper
        if st.realtime_tick(self.get_clock().now().nanoseconds):
            self._publish()
        if st.notices:
            self._log(st.notices)


def _spin(node: PlantNode) -> None:
    if node.config.clock_mode == "lockstep":
        spin_fast(node, FastPath(node, node._sub_cmd, node._on_command_raw))
    else:
        rclpy.spin(node)  # real time: the wall timer paces the loop, not the commands


def main(args: list[str] | None = None) -> None:
    """Console entry point ``plant``."""
    run_node("plant", args, PlantNode, _spin)



if __name__ == "__main__":
    main()
