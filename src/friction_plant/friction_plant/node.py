"""The ``plant`` node: a mass with friction over DDS (ROS plumbing only; physics in plant.py).

Topics (relative names)
    ``joint_states`` (sensor_msgs/JointState, published): one joint, ``position`` [m],
    ``velocity`` [m/s], ``effort`` [N] = the command applied over the interval that ends at this
    sample (0 at the first); every array filled. Stamp ``t0 + k * control_period`` in integer ns.
    ``friction_force`` (geometry_msgs/WrenchStamped, published if ``publish_friction``):
    ``wrench.force.x`` = the friction force ``F_f`` [N] at the same stamp (``m x'' = u - F_f``),
    ``header.frame_id`` = the joint name.
    ``joint_commands`` (sensor_msgs/JointState, subscribed): ``effort`` of our joint [N], as
    topic-based ros2_control hardware sends it; matched by joint name (or the only entry).
    ``/clock`` (rosgraph_msgs/Clock, published in lock-step mode).

Clock modes (``clock_mode``)
    ``lockstep`` (default): the plant owns time. It publishes ``/clock`` and the state of sample
    ``k``, waits for the command stamped with that sample's stamp, then advances one
    ``control_period``. With no such command within ``lockstep_timeout`` seconds of wall time it
    holds the last command (throttled warning) and advances anyway, so it never deadlocks. Before
    ``t = 0`` it waits until ``wait_for_subscribers`` readers of ``joint_states`` and a writer of
    ``joint_commands`` are matched, so a run is deterministic.
    ``realtime``: a wall-clock timer at ``control_period``; stamps from the node's clock.

Watchdog: no fresh finite command for ``command_timeout`` seconds of plant time -> effort 0 and
a warning. Bad commands (non-finite or huge efforts, mismatched arrays, wrong names, stale or
backwards stamps, undecodable payloads) are ignored with a throttled warning and never
integrated; a step that overflows holds the last finite state (see
:mod:`friction_plant.lockstep`). The state
machine of both modes and the watchdog is :class:`friction_plant.lockstep.Stepper`; the wire
format is :mod:`friction_plant.cdr`, the hot-path spinning :mod:`friction_plant.transport`.
Parameters are validated in the on-set callback by building the whole plant (node config, plant
parameters, friction model and the Plant with its contact-stability check) exactly as the
post-set callback will; an invalid set is rejected with the core's reason plus the names and
values of the set, and the node keeps running. ``end_time`` > 0 stops stepping after
the sample at ``end_time`` (what ``lcsim run`` uses to end a run of known length).
"""

from __future__ import annotations

from friction_plant.lifecycle import WarningThrottle, run_node, stop_quietly_while_importing

# before the heavy imports below (rclpy, numba): a stop while they run ends the process quietly
stop_quietly_while_importing()

import math
import time
from collections.abc import Iterable, Mapping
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

from friction_plant.cdr import CdrTemplate, JointStateDecoder
from friction_plant.lockstep import JOINT_TYPES, NodeConfig, Notice, Stepper
from friction_plant.models import MODEL_NAMES, FrictionModel, make_model
from friction_plant.plant import (
    DEFAULT_SUBSTEP,
    PLANT_KEYS,
    Plant,
    PlantParams,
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



def _model_keys(model: str) -> set[str]:
    try:
        return set(make_model(model).params)
    except ValueError:
        return set()


class PlantNode(Node):
    """Plant node; see the module docstring for topics, modes and parameters."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant", **kwargs)
        d = self.declare_parameter
        d("mass", 1.0, _desc("moving mass [kg], > 0", 0.0))
        d("control_period", 0.005, _desc("one control period [s]", 1e-6, 10.0))
        d("substep", DEFAULT_SUBSTEP, _desc("internal physics step [s], <= control_period",
                                            1e-9, 10.0))
        d("external_force", 0.0, _desc("constant external force f_ext [N]"))
        d("x0", 0.0, _desc("initial position [m]"))
        d("v0", 0.0, _desc("initial velocity [m/s]"))
        d("joint_name", "joint1", _desc("joint name in joint_states and joint_commands"))
        d("joint_type", "prismatic", _desc(
            f"one of {', '.join(JOINT_TYPES)}: the units of position, velocity and effort "
            "(m, m/s, N or rad, rad/s, N m; mass is then an inertia in kg m^2)"))
        d("clock_mode", "lockstep", _desc("lockstep (owns /clock) or realtime (wall timer)"))
        d("command_timeout", 0.05,
          _desc("watchdog: no fresh command for this long [s, plant time] -> effort 0", 0.0))
        d("lockstep_timeout", 0.5,
          _desc("lock-step: wait this long [s, wall] for a command, then hold the last", 0.0))
        d("publish_friction", True, _desc("publish friction_force (WrenchStamped)"))
        wait_desc = ParameterDescriptor(
            description="lock-step: joint_states readers to wait for before t = 0",
            integer_range=[IntegerRange(from_value=0, to_value=1000, step=1)])
        d("wait_for_subscribers", 1, wait_desc)
        d("end_time", 0.0, _desc("stop stepping after the sample at this time [s]; 0 = never", 0.0))
        # Friction: the union of all models' parameters, plus any extra ones in the params file
        # (e.g. GMS with more elements), so one file configures any model.
        self._file_friction = {
            n.split(".", 1)[1]
            for n in parameter_overrides(self)
            if n.startswith("friction.") and n != "friction.model"
        }
        d("friction.model", "paper",
          _desc(f"friction model, one of {', '.join(MODEL_NAMES)}"))
        defaults = _friction_defaults()
        for key in sorted(set(defaults) | self._file_friction):
            d(f"friction.{key}", defaults.get(key, 0.0),
              _desc(f"friction parameter {key} (used by the models that have it)"))
        self._file_model = str(self.get_parameter("friction.model").value)

        # Build everything once: a bad params file stops the node with the core's reason.
        cfg, params, friction = self._build(self._values())
        self._stepper = Stepper(cfg, Plant(params, friction, x0=cfg.x0, v0=cfg.v0))
        self._friction_sig = (friction.name, dict(friction.params))

        name = cfg.joint_name
        self._state_cdr = CdrTemplate(
            JointState(name=[name], position=[0.0], velocity=[0.0], effort=[0.0]),
            [("i", "header.stamp.sec"), ("I", "header.stamp.nanosec"), ("d", "position[0]"),
             ("d", "velocity[0]"), ("d", "effort[0]")])
        self._clock_cdr = CdrTemplate(ClockMsg(), [("i", "clock.sec"), ("I", "clock.nanosec")])
        friction_msg = WrenchStamped()
        friction_msg.header.frame_id = name
        self._friction_cdr = CdrTemplate(friction_msg, [
            ("i", "header.stamp.sec"), ("I", "header.stamp.nanosec"), ("d", "wrench.force.x")])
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
            # Steady-clock timer: start-up matching and the lock-step timeout (never sim time).
            tick = max(0.005, min(0.05, cfg.lockstep_timeout / 4 if cfg.lockstep_timeout else 0.05))
            self._timer = self.create_timer(tick, self._on_lockstep_timer, clock=self._steady)
        else:
            self._timer = self.create_timer(cfg.control_period, self._on_realtime_tick,
                                            clock=self._steady)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        self.get_logger().info(
            f"plant: {friction.name} friction, mass {params.mass} kg, period "
            f"{cfg.control_period} s, {cfg.clock_mode} mode, {cfg.joint_type} joint")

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

    def _build(self, v: Mapping[str, Any]) -> tuple[NodeConfig, PlantParams, FrictionModel]:
        cfg = NodeConfig(
            control_period=v["control_period"], x0=v["x0"], v0=v["v0"],
            joint_name=str(v["joint_name"]), clock_mode=str(v["clock_mode"]),
            command_timeout=v["command_timeout"], lockstep_timeout=v["lockstep_timeout"],
            publish_friction=bool(v["publish_friction"]),
            wait_for_subscribers=int(v["wait_for_subscribers"]), end_time=v["end_time"],
            joint_type=str(v["joint_type"]))
        model = v["friction.model"]
        keys = _model_keys(model) if model in MODEL_NAMES else set()
        if model == self._file_model:
            keys |= self._file_friction
        # the one validation path for plant parameters: the whole Plant is built and checked
        plant = plant_from_parameters({
            **{k: v[k] for k in PLANT_KEYS}, "control_period": cfg.control_period,
            "friction": {"model": model, **{k: v[f"friction.{k}"] for k in sorted(keys)}}})
        params, friction = plant.params, plant.friction
        if cfg.control_period > MAX_SUBSTEPS * params.substep:
            raise ValueError(f"substep must be >= control_period / {MAX_SUBSTEPS:g} (a step of "
                             "the loop must stay cheap), got substep="
                             f"{params.substep}, control_period={cfg.control_period}")
        return cfg, params, friction

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        # Accept only a set from which the whole plant can be built (_build builds it, with the
        # contact-stability check): nothing that _post_set does may fail after acceptance.
        try:
            cfg, _, _ = self._build(self._values(changes))
            fixed = ("clock_mode", "control_period", "joint_name", "joint_type",
                     "wait_for_subscribers")
            for name in fixed:
                if getattr(cfg, name) != getattr(self.config, name):
                    raise ValueError(f"{name} cannot change while running, "
                                     f"got {name}={getattr(cfg, name)!r}")
        except Exception as err:  # any failure to build is a rejection, never a dead node
            names = ", ".join(f"{p.name}={p.value!r}" for p in changes)
            return SetParametersResult(successful=False,
                                       reason=f"{err} (rejected set: {names})")
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        # Runs between two steps (single-threaded executor): swap the whole plant at once.
        cfg, params, friction = self._build(self._values())
        self._stepper.cfg = cfg
        old = self._stepper.plant
        sig = (friction.name, dict(friction.params))
        if sig == self._friction_sig:
            new = Plant(params, old.friction)
            try:
                new.set_state_vector(old.get_state_vector())
            except ValueError:  # a non-finite friction state: restart the element virgin
                new = Plant(params, old.friction, x0=old.state.x, v0=old.state.v)
        else:
            # A new friction law starts virgin at the current position and velocity.
            new = Plant(params, friction, x0=old.state.x, v0=old.state.v)
            self._friction_sig = sig
        self._stepper.plant = new

    # ---------------------------------------------------------------- publishing
    def _publish(self) -> None:
        st = self._stepper
        sec, nsec = divmod(st.stamp_ns(), 1_000_000_000)
        x = st.plant.state
        # The state first: it is the critical path to the controller; the rest overlaps its work.
        c = self._state_cdr.chunks
        self._send(self._pub_state, self._state_cdr.struct.pack(
            c[0], sec, c[1], nsec, c[2], x.x, c[3], x.v, c[4], st.u_applied, c[5]))
        if self._pub_clock is not None:
            c = self._clock_cdr.chunks
            self._send(self._pub_clock, self._clock_cdr.struct.pack(c[0], sec, c[1], nsec, c[2]))
        if self._stepper.cfg.publish_friction and self._friction_listened():
            c = self._friction_cdr.chunks
            self._send(self._pub_friction, self._friction_cdr.struct.pack(
                c[0], sec, c[1], nsec, c[2], x.friction_force, c[3]))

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

    def _on_lockstep_timer(self) -> None:
        st = self._stepper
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
