"""The ``pid`` node: position PID over DDS (ROS plumbing only; the law lives in pid.py).

One node controls one joint or several (``joints``), each its own loop with its own gains and
setpoint, all from one ``joint_states`` message and answered by one ``joint_commands`` message.

Topics (relative names)
    ``joint_states`` (sensor_msgs/JointState, subscribed): each joint's ``position`` and
    ``velocity``, chosen by name (``joint_name``, or every joint of ``joints``).
    ``joint_commands`` (sensor_msgs/JointState, published): ``effort`` = the command of every
    joint [N or N m], in ``joints`` order, stamped with the stamp of the state it answers (what
    the lock-step plant waits for); ``position`` and ``velocity`` are NaN (ros2_control's "no
    command on this interface").
    ``reference`` (std_msgs/Float64, subscribed; one joint): a new setpoint [m or rad].
    ``reference/<joint>`` (std_msgs/Float64, subscribed; several joints): a new setpoint of that
    joint (e.g. ``reference/elbow``; a relative name, so it follows the node's namespace and can
    be remapped). Non-finite or huge values are ignored with a throttled warning.

Parameters
    One joint (no ``joints`` in the params file): ``p``, ``i``, ``d``, ``u_clamp_min``,
    ``u_clamp_max``, ``antiwindup_strategy``, ``tracking_time_constant``, ``derivative_on``,
    ``derivative_filter_time_constant``, ``integrator_dead_band``, ``friction_feedforward``,
    ``feedforward_velocity_dead_zone``, ``setpoint``, ``joint_name``. Several joints: ``joints``
    (string array, read-only) and each of those per joint ``J`` as ``J.p``, ``J.i``, ...,
    ``J.setpoint``, starting from the joint's own value in the params file, else the shared one
    (``d: 6.0`` beside ``elbow: {p: 3.0}`` gives ``elbow.d = 6.0``). Required: ``p``, ``i``,
    ``d`` and ``setpoint`` (per joint, own or shared): a node started without them refuses to start
    with one line naming what is missing (exit 2), never with silent zero gains.

One update per ``joint_states`` message, exactly as the in-process loop of
``lc_monitor.simulate``: ``dt = (ns_k - ns_{k-1}) * 1e-9`` from the integer-ns stamps, ``dt_0 = 0``,
``measurement_rate`` = the message's velocity (:class:`lc_pid.pid.JointPid`,
:class:`lc_pid.pid.JointsPid`). Gains are parameters (control_toolbox names); the on-set callback
accepts a set only if every controller it configures builds (:class:`PidGains`, :class:`Pid`, a
finite setpoint, a joint name) and rejects it otherwise with the reason (naming the joint:
``elbow.p must be ...``) and the set's names and values; it is swapped in whole between two
updates. Bad samples are ignored or answered with the held command, with a throttled warning.
Wire format: :mod:`lc_pid.cdr`; hot-path spinning: :mod:`lc_pid.transport`.
"""

from __future__ import annotations

from lc_pid.lifecycle import (
    WarningThrottle,
    required_joints,
    run_node,
    stop_quietly_while_importing,
)

# before the heavy imports below (rclpy, numba): a stop while they run ends the process quietly
stop_quietly_while_importing()

import math
import time
from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from lc_pid.cdr import JointStateDecoder, joint_state_template
from lc_pid.pid import (
    MAX_ABS_INPUT,
    REQUIRED_PARAMETERS,
    JointPid,
    JointsPid,
    Pid,
    PidGains,
)
from lc_pid.transport import FastPath, parameter_overrides, spin_fast

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
WARN_THROTTLE = 2.0
GAIN_NAMES = ("p", "i", "d", "u_clamp_min", "u_clamp_max", "antiwindup_strategy",
              "tracking_time_constant", "derivative_on", "derivative_filter_time_constant",
              "integrator_dead_band", "friction_feedforward", "feedforward_velocity_dead_zone")



def _desc(text: str, lo: float | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=math.inf, step=0.0)]
    return d


# Each loop's parameters: (name, default, description, lower bound).
_LOOP: tuple[tuple[str, Any, str, float | None], ...] = (
    ("p", 0.0, "proportional gain [N/m or N m/rad], >= 0", 0.0),
    ("i", 0.0, "integral gain [N/(m s) or N m/(rad s)], >= 0", 0.0),
    ("d", 0.0, "derivative gain [N s/m or N m s/rad], >= 0", 0.0),
    ("u_clamp_min", -math.inf, "lower command limit [N or N m]", None),
    ("u_clamp_max", math.inf, "upper command limit [N or N m]", None),
    ("antiwindup_strategy", "none", "none, back_calculation or conditional_integration", None),
    ("tracking_time_constant", 0.0,
     "back-calculation tracking time constant [s]; 0 = control_toolbox default", 0.0),
    ("derivative_on", "measurement", "measurement (u = ... - d v) or error", None),
    ("derivative_filter_time_constant", 0.0, "first-order derivative filter [s]; 0 = none", 0.0),
    ("integrator_dead_band", 0.0,
     "integral held while |error| < this [m or rad]; 0 = integrate every error", 0.0),
    ("friction_feedforward", 0.0,
     "Coulomb friction estimate fed forward as F sign(velocity) [N or N m]; 0 = off", 0.0),
    ("feedforward_velocity_dead_zone", 0.0,
     "feed-forward off while |velocity| <= this [m/s or rad/s]", 0.0),
    ("setpoint", 0.0, "position setpoint [m or rad] (the reference topic overrides it)", None),
)


def _like(default: Any, value: Any) -> Any:
    """``value`` (a shared value from the params file) typed as the parameter's ``default``."""
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class PidNode(Node):
    """PID node; see the module docstring.

    Raises
    ------
    ValueError
        (At construction.) A required parameter not given (``p``, ``i``, ``d``, ``setpoint``,
        per joint), or gains or a setpoint from which a controller cannot be built.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("pid", **kwargs)
        given = parameter_overrides(self)
        joints = required_joints(self.get_fully_qualified_name(), given, REQUIRED_PARAMETERS)
        self._multi = bool(joints)
        d = self.declare_parameter
        if joints:
            d("joints", Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                description="the joints to control (each has its own J.* parameters)",
                read_only=True))
            self._prefixes = [f"{j}." for j in joints]
        else:
            self._prefixes = [""]
        for prefix in self._prefixes:
            for key, default, text, lo in _LOOP:
                par = given.get(key)
                shared = default if par is None or not prefix else _like(default, par.value)
                d(prefix + key, shared, _desc(text, lo))
        if not joints:
            d("joint_name", "joint1", _desc("joint to control in joint_states"))
        names = list(joints) or [str(self.get_parameter("joint_name").value)]
        self._loop = JointsPid(self._build(self._values()))
        self._cmd = joint_state_template(names, ("effort",))
        self._warned = WarningThrottle(WARN_THROTTLE)
        self._state_decode = JointStateDecoder()
        self._pub = self.create_publisher(JointState, "joint_commands", QOS)
        self._sub_state = self.create_subscription(JointState, "joint_states",
                                                   self._on_state_raw, QOS, raw=True)
        if joints:
            for j, loop in zip(joints, self._loop.loops, strict=True):
                self.create_subscription(Float64, f"reference/{j}",
                                         lambda msg, loop=loop: self._on_reference(loop, msg),
                                         QOS)
        else:
            (loop,) = self._loop.loops
            self.create_subscription(Float64, "reference",
                                     lambda msg: self._on_reference(loop, msg), QOS)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)

    # ---------------------------------------------------------------- parameters
    def _values(self, changes: Iterable[Parameter] = ()) -> dict[str, Any]:
        vals = {name: p.value for name, p in self.get_parameters_by_prefix("").items()}
        for p in changes:
            vals[p.name] = p.value
        return vals

    def _joint_names(self, v: dict[str, Any]) -> list[str]:
        return [p[:-1] for p in self._prefixes] if self._multi else [str(v["joint_name"])]

    def _gains(self, v: dict[str, Any], prefix: str) -> PidGains:
        return PidGains(**{n: v[prefix + n] for n in GAIN_NAMES})

    def _build(self, v: dict[str, Any]) -> list[JointPid]:
        """Every joint's controller from the values ``v`` (ValueError naming the joint)."""
        loops = []
        for name, prefix in zip(self._joint_names(v), self._prefixes, strict=True):
            try:
                setpoint = self._check_setpoint(v[prefix + "setpoint"])
                if not name:
                    raise ValueError(f"joint_name must be non-empty, got joint_name={name!r}")
                loops.append(JointPid(Pid(self._gains(v, prefix)), name, setpoint))
            except ValueError as err:
                if not prefix:
                    raise
                raise ValueError(f"{prefix}{err}") from None
        return loops

    @staticmethod
    def _check_setpoint(value: float) -> float:
        v = float(value)
        if not (math.isfinite(v) and abs(v) <= MAX_ABS_INPUT):
            raise ValueError(f"setpoint must be finite with |setpoint| <= {MAX_ABS_INPUT:g}, "
                             f"got setpoint={value!r}")
        return v

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        # Build what _post_set will install, so nothing can fail after acceptance.
        try:
            self._build(self._values(changes))
        except Exception as err:  # any failure to build is a rejection, never a dead node
            names = ", ".join(f"{p.name}={p.value!r}" for p in changes)
            return SetParametersResult(successful=False, reason=f"{err} (rejected set: {names})")
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        v = self._values()
        names = {p.name for p in changes}
        for loop, name, prefix in zip(self._loop.loops, self._joint_names(v), self._prefixes,
                                      strict=True):
            if names & {prefix + g for g in GAIN_NAMES}:
                # whole swap; the executor runs it between steps
                loop.pid.set_gains(self._gains(v, prefix))
            if prefix + "setpoint" in names:
                loop.setpoint = float(v[prefix + "setpoint"])
            if loop.joint != name:
                loop.joint = name
                self._loop = JointsPid(self._loop.loops)  # forget the cached name check
                self._cmd = joint_state_template([name], ("effort",))

    # ---------------------------------------------------------------- callbacks
    def _on_reference(self, loop: JointPid, msg: Float64) -> None:
        if not loop.set_setpoint(msg.data):
            self._warn(loop.notices)

    def _on_state_raw(self, data: bytes) -> None:
        try:
            sec, nsec, names, position, velocity, _ = self._state_decode(data)
        except ValueError as err:
            self.get_logger().warning(f"joint_states ignored: {err}",
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        loop = self._loop
        us = loop.update(sec * 1_000_000_000 + nsec, names, position, velocity)
        if us is not None:
            self._pub.publish(self._cmd.pack(sec, nsec, *us))
        if loop.notices:
            self._warn(loop.notices)

    def _warn(self, notices: list[str]) -> None:
        now = time.monotonic()
        for text in notices:
            if self._warned.due(text, now=now):
                self.get_logger().warning(text)
        notices.clear()


def main(args: list[str] | None = None) -> None:
    """Console entry point ``pid``."""
    run_node("pid", args, PidNode,
             lambda node: spin_fast(node, FastPath(node, node._sub_state, node._on_state_raw)))



if __name__ == "__main__":
    main()
