"""The ``pid`` node: position PID over DDS (ROS plumbing only; the law lives in pid.py).

Topics (relative names)
    ``joint_states`` (sensor_msgs/JointState, subscribed): our joint's ``position`` and
    ``velocity``; the joint is chosen by name (``joint_name``).
    ``joint_commands`` (sensor_msgs/JointState, published): ``effort`` = the command [N], stamped
    with the stamp of the state it answers (what the lock-step plant waits for); ``position`` and
    ``velocity`` are NaN (ros2_control's "no command on this interface").
    ``reference`` (std_msgs/Float64, subscribed): a new setpoint [m]; non-finite or huge values
    are ignored with a throttled warning.

One update per ``joint_states`` message, exactly as the in-process loop of
``lc_monitor.simulate``: ``dt = (ns_k - ns_{k-1}) * 1e-9`` from the integer-ns stamps, ``dt_0 = 0``,
``measurement_rate`` = the message's velocity (:class:`lc_pid.pid.JointPid`). Gains are
parameters (control_toolbox names); the on-set callback accepts a set only if the whole
controller it configures builds (:class:`PidGains`, :class:`Pid`, a finite setpoint, a joint
name) and rejects it otherwise with the reason and the set's names and values; it is swapped in
whole between two updates. Bad samples are ignored or answered with the held command, with a
throttled warning (:class:`lc_pid.pid.JointPid`). Wire format:
:mod:`lc_pid.cdr`; hot-path spinning: :mod:`lc_pid.transport`.
"""

from __future__ import annotations

from lc_pid.lifecycle import WarningThrottle, run_node, stop_quietly_while_importing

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

from lc_pid.cdr import CdrTemplate, JointStateDecoder
from lc_pid.pid import MAX_ABS_INPUT, JointPid, Pid, PidGains
from lc_pid.transport import FastPath, spin_fast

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


def _command_template(joint: str) -> CdrTemplate:
    msg = JointState(name=[joint], position=[math.nan], velocity=[math.nan], effort=[0.0])
    return CdrTemplate(msg, [("i", "header.stamp.sec"), ("I", "header.stamp.nanosec"),
                             ("d", "effort[0]")])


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

        setpoint = float(self.get_parameter("setpoint").value)
        self._check_setpoint(setpoint)
        joint = str(self.get_parameter("joint_name").value)
        self._loop = JointPid(Pid(self._gains()), joint, setpoint)
        self._cmd = _command_template(joint)
        self._warned = WarningThrottle(WARN_THROTTLE)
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
        v = float(value)
        if not (math.isfinite(v) and abs(v) <= MAX_ABS_INPUT):
            raise ValueError(f"setpoint must be finite with |setpoint| <= {MAX_ABS_INPUT:g}, "
                             f"got setpoint={value!r}")

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        # Build what _post_set will install, so nothing can fail after acceptance.
        try:
            pid = Pid(self._gains(changes))
            for p in changes:
                if p.name == "setpoint":
                    self._check_setpoint(p.value)
                if p.name == "joint_name" and not p.value:
                    raise ValueError(f"joint_name must be non-empty, got joint_name={p.value!r}")
            JointPid(pid, str(self._loop.joint))
        except Exception as err:  # any failure to build is a rejection, never a dead node
            names = ", ".join(f"{p.name}={p.value!r}" for p in changes)
            return SetParametersResult(successful=False, reason=f"{err} (rejected set: {names})")
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        names = {p.name for p in changes}
        if names & set(GAIN_NAMES):
            # whole swap; the executor runs it between steps
            self._loop.pid.set_gains(self._gains())
        if "setpoint" in names:
            self._loop.setpoint = float(self.get_parameter("setpoint").value)
        if "joint_name" in names:
            self._loop.joint = str(self.get_parameter("joint_name").value)
            self._cmd = _command_template(self._loop.joint)

    # ---------------------------------------------------------------- callbacks
    def _on_reference(self, msg: Float64) -> None:
        loop = self._loop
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
        u = loop.update(sec * 1_000_000_000 + nsec, names, position, velocity)
        if u is not None:
            c = self._cmd.chunks
            self._pub.publish(self._cmd.struct.pack(c[0], sec, c[1], nsec, c[2], u, c[3]))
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
