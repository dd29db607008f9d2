"""The ``pid`` node: position PID over DDS (ROS plumbing only; the law lives in pid.py).

Topics (relative names)
    ``joint_states`` (sensor_msgs/JointState, subscribed): our joint's ``position`` and
    ``velocity``; the joint is chosen by name (``joint_name``).
    ``joint_commands`` (sensor_msgs/JointState, published): ``effort`` = the command [N], stamped
    with the stamp of the state it answers (what the lock-step plant waits for); ``position`` and
    ``velocity`` are NaN (ros2_control's "no command on this interface").
    ``reference`` (std_msgs/Float64, subscribed): a new setpoint [m]; non-finite values ignored.

One update per ``joint_states`` message, exactly as the in-process loop of
``lc_monitor.simulate``: ``dt = (ns_k - ns_{k-1}) * 1e-9`` from the integer-ns stamps, ``dt_0 = 0``,
``measurement_rate`` = the message's velocity. Gains are parameters (control_toolbox names);
a set is validated by building :class:`PidGains` and swapped in whole between two updates.
"""

from __future__ import annotations

import math
import operator
import struct
import time
from collections.abc import Iterable
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pid_controller.pid import Pid, PidGains

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
WARN_THROTTLE = 2.0
GAIN_NAMES = ("p", "i", "d", "u_clamp_min", "u_clamp_max", "antiwindup_strategy",
              "tracking_time_constant", "derivative_on", "derivative_filter_time_constant")


def _desc(text: str, lo: float | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=math.inf, step=0.0)]
    return d


# ---------------------------------------------------------------- pre-serialised CDR
# (Same helpers as in friction_plant.node; pid_controller does not depend on friction_plant.)
# rclpy converts a message object to C and back on every publish and take (~10-20 us each in
# Python); the hot path instead publishes bytes packed with struct into a template serialised
# by rclpy itself, and decodes the few JointState fields it needs with struct. What goes on the
# wire is the same standard little-endian CDR any subscriber reads.
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_SENTINELS = {"i": 0x5A3C1E2D, "I": 0x2B4D6F01}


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
    if len(data) < 4 or data[1] != 0x01:
        from rclpy.serialization import deserialize_message

        m = deserialize_message(data, JointState)
        return (m.header.stamp.sec, m.header.stamp.nanosec, tuple(m.name), tuple(m.position),
                tuple(m.velocity), tuple(m.effort))
    try:
        sec, nsec = _STAMP.unpack_from(data, 4)
        pos = 12  # 4 encapsulation + 8 stamp; alignment is relative to byte 4
        (n,) = _U32.unpack_from(data, pos)
        pos += 4 + n  # frame_id
        pos += (-(pos - 4)) % 4
        (count,) = _U32.unpack_from(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos += (-(pos - 4)) % 4
            (n,) = _U32.unpack_from(data, pos)
            if n < 1 or pos + 4 + n > len(data):
                raise ValueError("bad string length")
            names.append(data[pos + 4: pos + 3 + n].decode())
            pos += 4 + n
        arrays: list[tuple[float, ...]] = []
        for _ in range(3):
            pos += (-(pos - 4)) % 4
            (count,) = _U32.unpack_from(data, pos)
            pos += 4
            if count:
                pos += (-(pos - 4)) % 8
                arrays.append(struct.unpack_from(f"<{count}d", data, pos))
                pos += 8 * count
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError) as err:
        raise ValueError(f"malformed JointState payload: {err}") from None
    return sec, nsec, tuple(names), arrays[0], arrays[1], arrays[2]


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

        (n,) = _U32.unpack_from(data, pos)
        field("I", n, 4)
        field(f"{n}s", data[pos:pos + n], n)
        align(4)
        field("I", len(out[2]), 4)
        for _ in out[2]:
            align(4)
            (n,) = _U32.unpack_from(data, pos)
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


def _set_eff0(m: Any, v: float) -> None:
    m.effort[0] = v


def _command_template(joint: str) -> CdrTemplate:
    msg = JointState(name=[joint], position=[math.nan], velocity=[math.nan], effort=[0.0])
    return CdrTemplate(msg, [("i", _set_sec), ("I", _set_nsec), ("d", _set_eff0)])


class PidNode(Node):
    """PID node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("pid", **kwargs)
        d = self.declare_parameter
        d("p", 0.0, _desc("proportional gain [N/m], >= 0", 0.0))
        d("i", 0.0, _desc("integral gain [N/(m s)], >= 0", 0.0))
        d("d", 0.0, _desc("derivative gain [N s/m], >= 0", 0.0))
        d("u_clamp_min", -math.inf, _desc("lower command limit [N]"))
        d("u_clamp_max", math.inf, _desc("upper command limit [N]"))
        d("antiwindup_strategy", "none",
          _desc("none, back_calculation or conditional_integration"))
        d("tracking_time_constant", 0.0,
          _desc("back-calculation tracking time constant [s]; 0 = control_toolbox default", 0.0))
        d("derivative_on", "measurement", _desc("measurement (u = ... - d v) or error"))
        d("derivative_filter_time_constant", 0.0,
          _desc("first-order derivative filter [s]; 0 = none", 0.0))
        d("setpoint", 0.0, _desc("position setpoint [m] (the reference topic overrides it)"))
        d("joint_name", "joint1", _desc("joint to control in joint_states"))

        self._pid = Pid(self._gains())
        self._setpoint = float(self.get_parameter("setpoint").value)
        self._check_setpoint(self._setpoint)
        self._joint = str(self.get_parameter("joint_name").value)
        self._names: tuple[str, ...] | None = None
        self._idx = -1
        self._prev_ns: int | None = None

        self._cmd = _command_template(self._joint)
        self._state_decode = JointStateDecoder()
        self._pub = self.create_publisher(JointState, "joint_commands", QOS)
        self._sub_state = self.create_subscription(JointState, "joint_states",
                                                   self._on_state_raw, QOS, raw=True)
        self.create_subscription(Float64, "reference", self._on_reference, QOS)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)

    # ---------------------------------------------------------------- parameters
    def _gains(self, changes: Iterable[Parameter] = ()) -> PidGains:
        vals = {n: self.get_parameter(n).value for n in GAIN_NAMES}
        for p in changes:
            if p.name in vals:
                vals[p.name] = p.value
        return PidGains(**vals)

    @staticmethod
    def _check_setpoint(value: float) -> None:
        if not math.isfinite(float(value)):
            raise ValueError(f"setpoint must be finite, got setpoint={value!r}")

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        try:
            self._gains(changes)
            for p in changes:
                if p.name == "setpoint":
                    self._check_setpoint(p.value)
                if p.name == "joint_name" and not p.value:
                    raise ValueError(f"joint_name must be non-empty, got joint_name={p.value!r}")
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        names = {p.name for p in changes}
        if names & set(GAIN_NAMES):
            self._pid.set_gains(self._gains())  # whole swap; the executor runs it between steps
        if "setpoint" in names:
            self._setpoint = float(self.get_parameter("setpoint").value)
        if "joint_name" in names:
            self._joint = str(self.get_parameter("joint_name").value)
            self._cmd = _command_template(self._joint)
            self._names, self._idx = None, -1

    # ---------------------------------------------------------------- callbacks
    def _on_reference(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.get_logger().warning(f"non-finite reference {msg.data!r} ignored",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        self._setpoint = float(msg.data)

    def _on_state_raw(self, data: bytes) -> None:
        try:
            sec, nsec, names, position, velocity, _ = self._state_decode(data)
        except ValueError as err:
            self.get_logger().warning(f"joint_states ignored: {err}",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        self._state_in(sec, nsec, names, position, velocity)

    def _on_state(self, msg: JointState) -> None:
        st = msg.header.stamp
        self._state_in(st.sec, st.nanosec, tuple(msg.name), msg.position, msg.velocity)

    def _state_in(self, sec: int, nsec: int, names: tuple[str, ...], position: Any,
                  velocity: Any) -> None:
        if names != self._names:  # cache the index: the name list rarely changes
            self._names = names
            self._idx = names.index(self._joint) if self._joint in names else -1
        i = self._idx
        if i < 0 or i >= len(position) or i >= len(velocity):
            self.get_logger().warning(f"joint_states without joint {self._joint!r}: ignored",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        ns = sec * 1_000_000_000 + nsec
        prev = self._prev_ns
        dt = 0.0 if prev is None else (ns - prev) * 1e-9
        if dt < 0.0:
            self.get_logger().warning("joint_states stamp went backwards: controller reset",
                                      throttle_duration_sec=WARN_THROTTLE)
            self._pid.reset()
            dt = 0.0
        self._prev_ns = ns
        u = self._pid.update(self._setpoint, position[i], dt, measurement_rate=velocity[i])
        c = self._cmd.chunks
        self._pub.publish(self._cmd.struct.pack(c[0], sec, c[1], nsec, c[2], u, c[3]))


class FastPath:
    """Take messages of one hot subscription without the executor's per-wait overhead.

    (Same helper as in friction_plant.node; pid_controller does not depend on friction_plant.)
    rclpy's executor rebuilds its wait set over every entity in Python on each wait, about as
    long as a whole DDS round trip; the hot subscription gets a wait set of its own.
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
    """Console entry point ``pid``."""
    rclpy.init(args=args)
    node: PidNode | None = None
    try:
        node = PidNode()
        spin_fast(node, FastPath(node, node._sub_state, node._on_state_raw))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as err:
        print(f"pid: error: {err}", flush=True)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
