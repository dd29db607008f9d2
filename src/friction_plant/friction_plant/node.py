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
a warning. Non-finite commands are ignored (throttled warning) and never integrated.
Parameters are validated in the on-set callback by building the core objects; an invalid set is
rejected with the core's reason and the node keeps running. ``end_time`` > 0 stops stepping after
the sample at ``end_time`` (what ``lcsim run`` uses to end a run of known length).
"""

from __future__ import annotations

import math
import operator
import struct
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
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from friction_plant.cdr import U32, parse_joint_state
from friction_plant.models import MODEL_NAMES, FrictionModel, make_model
from friction_plant.plant import DEFAULT_SUBSTEP, Plant, PlantParams

# Reliable queues. A reader that lags (monitor, recorder on a loaded machine) loses samples once
# the writer's keep-last history overflows: 100 lost ~1 % of a 200 s run under load, 1000 still
# 2.5 % of a 75 s run with two runs at once on a loaded machine; 10000 = 50 s of sim time at
# 200 Hz, bounded (a few MB).
STATE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
COMMAND_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
CLOCK_MODES = ("lockstep", "realtime")
WARN_THROTTLE = 2.0  # s between repeated warnings of one kind
STARTUP_SETTLE = 0.3  # s of wall time after matching: both ends of each match have completed


def _f(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]


def _desc(text: str, lo: float | None = None, hi: float | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text)
    if lo is not None:
        d.floating_point_range = _f(lo, math.inf if hi is None else hi)
    return d


@dataclass(frozen=True)
class NodeConfig:
    """Node-level settings (the physics lives in :class:`PlantParams` and the friction model)."""

    control_period: float
    x0: float
    v0: float
    joint_name: str
    clock_mode: str
    command_timeout: float
    lockstep_timeout: float
    publish_friction: bool
    wait_for_subscribers: int
    end_time: float

    def __post_init__(self) -> None:
        for name in ("control_period", "x0", "v0", "command_timeout", "lockstep_timeout",
                     "end_time"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {name}={v!r}")
            object.__setattr__(self, name, v)
        if self.control_period <= 0.0:
            raise ValueError(
                f"control_period must be > 0, got control_period={self.control_period}")
        for name in ("command_timeout", "lockstep_timeout", "end_time"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {name}={getattr(self, name)}")
        if self.clock_mode not in CLOCK_MODES:
            raise ValueError(f"clock_mode must be one of {CLOCK_MODES}, "
                             f"got clock_mode={self.clock_mode!r}")
        if not self.joint_name:
            raise ValueError(f"joint_name must be non-empty, got joint_name={self.joint_name!r}")
        if self.wait_for_subscribers < 0:
            raise ValueError("wait_for_subscribers must be >= 0, "
                             f"got wait_for_subscribers={self.wait_for_subscribers}")

    @property
    def period_ns(self) -> int:
        """One control period in integer ns (stamps are ``k * period_ns``, as in simulate.py)."""
        return round(self.control_period * 1e9)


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


# ---------------------------------------------------------------- pre-serialised CDR
# rclpy converts a message object to C and back on every publish and take (~10-20 us each in
# Python); the hot path instead publishes bytes packed with struct into a template serialised
# by rclpy itself, and decodes the few JointState fields it needs with struct. What goes on the
# wire is the same standard little-endian CDR any subscriber reads.

_SENTINELS = {"i": 0x5A3C1E2D, "I": 0x2B4D6F01}


class JointStateDecoder:
    """:func:`decode_joint_state` with a fast path for a repeated layout.

    A lock-step peer sends the same names and array lengths every time; after one full decode
    the layout becomes one ``struct`` that unpacks everything at once, and the fixed fields
    (lengths, counts, frame_id and name bytes) are compared with the learnt ones. Any other
    message takes the full decoder (and is learnt in turn).
    """

    def __init__(self) -> None:
        self._fast: tuple[Any, ...] | None = None

    def __call__(self, data: bytes) -> tuple[int, int, tuple[str, ...], tuple[float, ...],
                                             tuple[float, ...], tuple[float, ...]]:
        f = self._fast
        if f is not None and len(data) == f[0]:
            v = f[1].unpack(data)
            if f[2](v) == f[3]:
                s = f[4]
                return v[0], v[1], f[5], v[s[0]], v[s[1]], v[s[2]]
        out = decode_joint_state(data)
        self._learn(data, out)
        return out

    def _learn(self, data: bytes, out: tuple[Any, ...]) -> None:
        self._fast = None
        if len(data) < 16 or data[1] != 0x01:
            return
        fmt = ["<4xiI"]
        fixed_idx: list[int] = []
        fixed: list[Any] = []
        pos, vi = 12, 2

        def field(code: str, value: Any, size: int) -> None:
            nonlocal pos, vi
            fmt.append(code)
            fixed_idx.append(vi)
            fixed.append(value)
            vi += 1
            pos += size

        def align(a: int) -> None:
            nonlocal pos
            pad = (-(pos - 4)) % a
            if pad:
                fmt.append(f"{pad}x")
                pos += pad

        (n,) = U32.unpack_from(data, pos)
        field("I", n, 4)
        field(f"{n}s", data[pos:pos + n], n)
        align(4)
        field("I", len(out[2]), 4)
        for _ in out[2]:
            align(4)
            (n,) = U32.unpack_from(data, pos)
            field("I", n, 4)
            field(f"{n}s", data[pos:pos + n], n)
        slices = []
        for arr in out[3:6]:
            align(4)
            field("I", len(arr), 4)
            if arr:
                align(8)
                fmt.append(f"{len(arr)}d")
                pos += 8 * len(arr)
            slices.append(slice(vi, vi + len(arr)))
            vi += len(arr)
        if pos != len(data):
            return
        st = struct.Struct("".join(fmt))
        if st.size != len(data):
            return
        self._fast = (len(data), st, operator.itemgetter(*fixed_idx), tuple(fixed), slices,
                      out[2])


def _set_sec(m: Any, v: int) -> None:
    m.header.stamp.sec = v


def _set_nsec(m: Any, v: int) -> None:
    m.header.stamp.nanosec = v


def _set_pos0(m: Any, v: float) -> None:
    m.position[0] = v


def _set_vel0(m: Any, v: float) -> None:
    m.velocity[0] = v


def _set_eff0(m: Any, v: float) -> None:
    m.effort[0] = v


class CdrTemplate:
    """Packer for a message whose layout is fixed except for a few scalar fields.

    ``fields`` is a list of ``(struct code, setter(msg, value))`` in wire order. The offsets
    are found by serialising ``msg`` with distinct sentinel values; :meth:`pack` returns the
    serialised message with the given values (``len(fields)`` of them, in order).
    """

    def __init__(self, msg: Any, fields: list[tuple[str, Any]]) -> None:
        from rclpy.serialization import deserialize_message, serialize_message

        sentinels = []
        for n, (code, setter) in enumerate(fields):
            s = _SENTINELS[code] + n if code in _SENTINELS else 1.2345678912345e-300 * (n + 3)
            setter(msg, s)
            sentinels.append(s)
        data = serialize_message(msg)
        if len(data) < 4 or data[1] != 0x01:
            raise RuntimeError("not little-endian CDR")
        fmt, pos, chunks = "<", 0, []
        for (code, _), s in zip(fields, sentinels, strict=True):
            pat = struct.pack("<" + code, s)
            off = data.find(pat, pos)
            if off < 0 or data.find(pat, off + 1) >= 0:
                raise RuntimeError(f"field {code} not found once in the serialised template")
            chunks.append(data[pos:off])
            fmt += f"{off - pos}s{code}"
            pos = off + len(pat)
        chunks.append(data[pos:])
        fmt += f"{len(data) - pos}s"
        self._struct = struct.Struct(fmt)
        self._chunks = chunks
        # Check: what we pack is read back by rclpy as the message with those values.
        probe = [(-3 if c == "i" else 7) if c in "iI" else 0.125 * (n + 1)
                 for n, (c, _) in enumerate(fields)]
        for (_, setter), v in zip(fields, probe, strict=True):
            setter(msg, v)
        back = deserialize_message(self.pack(*probe), type(msg))
        if repr(back) != repr(msg):  # repr: NaN fields compare equal
            raise RuntimeError("pre-serialised template does not round-trip")

    def pack(self, *values: Any) -> bytes:
        """The serialised message with ``values`` in the fields' places."""
        args: list[Any] = []
        for c, v in zip(self._chunks, values, strict=False):
            args.append(c)
            args.append(v)
        args.append(self._chunks[-1])
        return self._struct.pack(*args)

    @property
    def chunks(self) -> list[bytes]:
        """The fixed byte runs around the fields (for an unrolled ``struct`` call)."""
        return self._chunks

    @property
    def struct(self) -> struct.Struct:
        """The ``struct`` of chunks and fields, alternating (chunk first and last)."""
        return self._struct


def decode_joint_state(data: bytes) -> tuple[int, int, tuple[str, ...], tuple[float, ...],
                                             tuple[float, ...], tuple[float, ...]]:
    """``(sec, nanosec, names, position, velocity, effort)`` of a serialised JointState.

    Little-endian CDR with struct; anything else through rclpy's own deserialisation.
    Raises ValueError for a malformed payload.
    """
    out = parse_joint_state(data)
    if out is None:
        from rclpy.serialization import deserialize_message

        m = deserialize_message(data, JointState)
        return (m.header.stamp.sec, m.header.stamp.nanosec, tuple(m.name), tuple(m.position),
                tuple(m.velocity), tuple(m.effort))
    return out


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
            for n in self._parameter_overrides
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
        self._cfg = cfg
        self._plant = Plant(params, friction, x0=cfg.x0, v0=cfg.v0)
        self._friction_sig = (friction.name, dict(friction.params))

        self._k = 0                      # index of the sample published last
        self._t0_ns = 0                  # stamp of sample 0
        self._pending_ns: int | None = None  # stamp whose command we wait for (lock-step)
        self._wait_start = 0.0
        self._u_applied = 0.0            # effort applied over the interval ending at sample k
        self._u_last = 0.0               # last fresh finite command
        self._last_fresh_t = 0.0         # plant time of the last fresh command
        self._fresh_for_k = False
        self._watchdog_tripped = False
        self._started = False
        self._finished = False
        self.rejected_commands = 0
        self.timeouts = 0
        self._ready_since: float | None = None
        self._wall_start = 0.0

        name = self._cfg.joint_name
        self._state_msg = JointState(name=[name], position=[0.0], velocity=[0.0], effort=[0.0])
        self._friction_msg = WrenchStamped()
        self._friction_msg.header.frame_id = name
        self._clock_msg = ClockMsg()
        self._state_cdr = CdrTemplate(self._state_msg, [
            ("i", _set_sec), ("I", _set_nsec), ("d", _set_pos0), ("d", _set_vel0),
            ("d", _set_eff0)])
        self._clock_cdr = CdrTemplate(self._clock_msg, [
            ("i", lambda m, v: setattr(m.clock, "sec", v)),
            ("I", lambda m, v: setattr(m.clock, "nanosec", v))])
        self._friction_cdr = CdrTemplate(self._friction_msg, [
            ("i", _set_sec), ("I", _set_nsec),
            ("d", lambda m, v: setattr(m.wrench.force, "x", v))])
        self._cmd_names: tuple[str, ...] | None = None
        self._cmd_decode = JointStateDecoder()
        self._cmd_idx = 0
        self._pub_state = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self._pub_friction = self.create_publisher(WrenchStamped, "friction_force", STATE_QOS)
        self._friction_readers = 0
        self._pub_clock = (self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
                           if cfg.clock_mode == "lockstep" else None)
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
            f"{cfg.control_period} s, {cfg.clock_mode} mode")

    # ---------------------------------------------------------------- parameters
    def _values(self, changes: Iterable[Parameter] = ()) -> dict[str, Any]:
        vals = {name: p.value for name, p in self._parameters.items()}
        for p in changes:
            vals[p.name] = p.value
        return vals

    def _build(self, v: Mapping[str, Any]) -> tuple[NodeConfig, PlantParams, FrictionModel]:
        cfg = NodeConfig(
            control_period=v["control_period"], x0=v["x0"], v0=v["v0"],
            joint_name=str(v["joint_name"]), clock_mode=str(v["clock_mode"]),
            command_timeout=v["command_timeout"], lockstep_timeout=v["lockstep_timeout"],
            publish_friction=bool(v["publish_friction"]),
            wait_for_subscribers=int(v["wait_for_subscribers"]), end_time=v["end_time"])
        params = PlantParams(mass=v["mass"], substep=v["substep"],
                             external_force=v["external_force"])
        if params.substep > cfg.control_period:
            raise ValueError(f"substep must be <= control_period, got substep={params.substep}, "
                             f"control_period={cfg.control_period}")
        model = str(v["friction.model"])
        if model not in MODEL_NAMES:
            raise ValueError(f"friction.model must be one of {', '.join(MODEL_NAMES)}, "
                             f"got friction.model={model!r}")
        keys = _model_keys(model)
        if model == self._file_model:
            keys |= self._file_friction
        friction = make_model(model, **{k: float(v[f"friction.{k}"]) for k in sorted(keys)})
        return cfg, params, friction

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        try:
            cfg, _, _ = self._build(self._values(changes))
            fixed = ("clock_mode", "control_period", "joint_name", "wait_for_subscribers")
            for name in fixed:
                if getattr(cfg, name) != getattr(self._cfg, name):
                    raise ValueError(f"{name} cannot change while running, "
                                     f"got {name}={getattr(cfg, name)!r}")
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        # Runs between two steps (single-threaded executor): swap the whole plant at once.
        cfg, params, friction = self._build(self._values())
        self._cfg = cfg
        sig = (friction.name, dict(friction.params))
        if sig == self._friction_sig:
            s = self._plant.get_state_vector()
            self._plant = Plant(params, self._plant.friction)
            self._plant.set_state_vector(s)
        else:
            # A new friction law starts virgin at the current position and velocity.
            st = self._plant.state
            self._plant = Plant(params, friction, x0=st.x, v0=st.v)
            self._friction_sig = sig

    # ---------------------------------------------------------------- time and publishing
    def _stamp_ns(self, k: int) -> int:
        return self._t0_ns + k * self._cfg.period_ns

    def _plant_time(self) -> float:
        return self._k * self._cfg.control_period

    def _publish(self) -> None:
        sec, nsec = divmod(self._stamp_ns(self._k), 1_000_000_000)
        st = self._plant.state
        # The state first: it is the critical path to the controller; the rest overlaps its work.
        c = self._state_cdr.chunks
        self._pub_state.publish(self._state_cdr.struct.pack(
            c[0], sec, c[1], nsec, c[2], st.x, c[3], st.v, c[4], self._u_applied, c[5]))
        if self._pub_clock is not None:
            c = self._clock_cdr.chunks
            self._pub_clock.publish(self._clock_cdr.struct.pack(c[0], sec, c[1], nsec, c[2]))
        if self._cfg.publish_friction and self._friction_listened():
            c = self._friction_cdr.chunks
            self._pub_friction.publish(self._friction_cdr.struct.pack(
                c[0], sec, c[1], nsec, c[2], st.friction_force, c[3]))

    def _friction_listened(self) -> bool:
        # A publish that nobody reads still costs ~10 us of the loop's critical path. Without
        # readers the count is asked every sample (~2 us), so a new reader misses nothing after
        # its match; with readers, every 64th.
        if self._friction_readers == 0 or self._k % 64 == 0:
            self._friction_readers = self._pub_friction.get_subscription_count()
        return self._friction_readers > 0

    def _last_sample(self) -> bool:
        end = self._cfg.end_time
        return end > 0.0 and self._plant_time() >= end - 1e-9 * self._cfg.control_period

    def _command(self) -> float:
        """The effort for the next step: last fresh command, or 0 when the watchdog trips."""
        stale_for = self._plant_time() - self._last_fresh_t
        timeout = self._cfg.command_timeout
        if timeout > 0.0 and not self._fresh_for_k and stale_for >= timeout - 1e-12:
            if not self._watchdog_tripped:
                self.get_logger().warning(
                    f"no command for {stale_for:.3f} s (command_timeout {timeout} s): effort 0")
                self._watchdog_tripped = True
            return 0.0
        return self._u_last

    def _advance(self) -> None:
        """Apply the effort over one period, then publish the next sample."""
        u = self._command()
        self._plant.step(u, self._cfg.control_period)
        self._u_applied = u
        self._k += 1
        self._fresh_for_k = False
        self._publish()

    # ---------------------------------------------------------------- commands
    def _on_command_raw(self, data: bytes) -> None:
        try:
            sec, nsec, names, _, _, effort = self._cmd_decode(data)
        except ValueError as err:
            self.get_logger().warning(f"joint_commands ignored: {err}",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        self._command_in(sec * 1_000_000_000 + nsec, names, effort)

    def _on_command(self, msg: JointState) -> None:
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._command_in(ns, tuple(msg.name), msg.effort)

    def _command_in(self, ns: int, names: tuple[str, ...], effort: Any) -> None:
        if names != self._cmd_names:  # cache the index: the name list rarely changes
            name = self._cfg.joint_name
            self._cmd_names = names
            self._cmd_idx = names.index(name) if name in names else (-1 if names else 0)
        idx = self._cmd_idx
        if idx < 0:
            self.get_logger().warning(f"joint_commands without joint {self._cfg.joint_name!r}: "
                                      "ignored", throttle_duration_sec=WARN_THROTTLE)
            return
        if idx >= len(effort):
            self.get_logger().warning("joint_commands without effort: ignored",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        u = float(effort[idx])
        if not math.isfinite(u):
            self.rejected_commands += 1
            self.get_logger().warning(f"non-finite command {u!r} ignored",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        if self._cfg.clock_mode == "lockstep":
            if self._pending_ns is None or ns != self._pending_ns:
                return  # a late answer to a sample we already gave up on
            self._accept(u)
            self._step_lockstep()
        else:
            self._accept(u)

    def _accept(self, u: float) -> None:
        self._u_last = u
        self._last_fresh_t = self._plant_time()
        self._fresh_for_k = True
        if self._watchdog_tripped:
            self.get_logger().info("commands resumed")
            self._watchdog_tripped = False

    # ---------------------------------------------------------------- lock-step
    def _ready(self) -> bool:
        need = self._cfg.wait_for_subscribers
        if need == 0:
            return True
        return (self._pub_state.get_subscription_count() >= need
                and self._sub_cmd.get_publisher_count() >= 1)

    def _step_lockstep(self) -> None:
        if self._last_sample():
            self._pending_ns = None
            if not self._finished:
                self._finished = True
                wall = time.monotonic() - self._wall_start
                self.get_logger().info(
                    f"end_time {self._cfg.end_time} s reached: {self._k} steps in {wall:.3f} s "
                    f"wall ({self._k / max(wall, 1e-9):.1f} steps/s), {self.timeouts} timeouts")
            return
        self._advance()
        self._pending_ns = self._stamp_ns(self._k)
        self._wait_start = time.monotonic()

    def _start(self) -> None:
        self._started = True
        self._wall_start = time.monotonic()
        self._publish()
        self._pending_ns = self._stamp_ns(0)
        self._wait_start = time.monotonic()

    def _on_lockstep_timer(self) -> None:
        now = time.monotonic()
        if not self._started:
            if not self._ready():
                self._ready_since = None
                return
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since >= STARTUP_SETTLE:
                self.get_logger().info("subscribers matched: t = 0")
                self._start()
            return
        if self._pending_ns is None or self._cfg.lockstep_timeout <= 0.0:
            return
        if now - self._wait_start >= self._cfg.lockstep_timeout:
            self.timeouts += 1
            self.get_logger().warning(
                f"no command for sample t = {self._plant_time():.4f} s within "
                f"{self._cfg.lockstep_timeout} s: holding the last command",
                throttle_duration_sec=WARN_THROTTLE)
            self._step_lockstep()

    # ---------------------------------------------------------------- real time
    def _on_realtime_tick(self) -> None:
        if not self._started:
            self._started = True
            self._t0_ns = self.get_clock().now().nanoseconds
            self._publish()
            return
        if self._last_sample():
            if not self._finished:
                self._finished = True
                self.get_logger().info(f"end_time {self._cfg.end_time} s reached")
            return
        self._advance()


class FastPath:
    """Take messages of one hot subscription without the executor's per-wait overhead.

    rclpy's executor rebuilds its wait set over every entity (6 parameter services, timers, ...)
    in Python on each wait: ~0.1-0.3 ms, as long as a whole DDS round trip. A lock-step loop waits
    once per step, so the hot subscription gets a wait set of its own; the executor still runs
    everything else (parameter services, timers) between hot messages.
    """

    def __init__(self, node: Node, subscription: Any, callback: Any) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._ctx = node.context
        handle = self._ctx.handle
        assert handle is not None  # a node's context is initialised (and keeps its handle)
        self._ctx_handle = handle
        self._sub = subscription
        self._cb = callback
        self._ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, handle)

    def poll(self, timeout: float) -> bool:
        """Handle one message if one arrives within ``timeout`` s; return whether one did."""
        sub = self._sub
        with sub.handle:
            info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is None:
                with self._ctx_handle:
                    ws = self._ws
                    ws.clear_entities()
                    ws.add_subscription(sub.handle)
                    ws.wait(int(timeout * 1e9))
                info = sub.handle.take_message(sub.msg_type, sub.raw)
        if info is None:
            return False
        self._cb(info[0])
        return True


def spin_fast(node: Node, fast: FastPath, *, turn: float = 0.02, idle: float = 0.002) -> None:
    """Spin ``node``: the hot subscription via ``fast``, the rest via a normal executor.

    The executor gets a turn every ``turn`` s of wall time while hot messages flow, and after
    ``idle`` s without one, so parameter calls and timers are served within tens of ms. A turn
    costs ~0.2-0.4 ms (the wait set over all of the node's entities is rebuilt in Python): in a
    lock-step loop it sits on the critical path, so it is paced by time, not by message count.
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    poll = fast.poll
    clock = time.monotonic
    try:
        while node.context.ok():
            end = clock() + turn
            while poll(idle) and clock() < end:
                pass
            executor.spin_once(timeout_sec=0.0)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def main(args: list[str] | None = None) -> None:
    """Console entry point ``plant``."""
    rclpy.init(args=args)
    node: PlantNode | None = None
    try:
        node = PlantNode()
        if node._cfg.clock_mode == "lockstep":
            spin_fast(node, FastPath(node, node._sub_cmd, node._on_command_raw))
        else:
            rclpy.spin(node)  # real time: the wall timer paces the loop, not the commands
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as err:
        # A bad parameters file: one line with the core's reason, non-zero exit.
        print(f"plant: error: {err}", flush=True)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
