"""A PID position controller with ros2_control ``control_toolbox`` semantics.

:mod:`~lc_pid.pid` is the math (no rclpy); :mod:`~lc_pid.node` the ROS node.
"""

from __future__ import annotations

from lc_pid.pid import ANTIWINDUP_STRATEGIES, DERIVATIVE_MODES, Pid, PidGains

__all__ = ["ANTIWINDUP_STRATEGIES", "DERIVATIVE_MODES", "Pid", "PidGains"]
