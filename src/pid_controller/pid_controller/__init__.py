"""A PID position controller with ros2_control ``control_toolbox`` semantics.

:mod:`~pid_controller.pid` is the math (no rclpy); :mod:`~pid_controller.node` the ROS node.
"""

from __future__ import annotations

from pid_controller.pid import ANTIWINDUP_STRATEGIES, DERIVATIVE_MODES, Pid, PidGains

__all__ = ["ANTIWINDUP_STRATEGIES", "DERIVATIVE_MODES", "Pid", "PidGains"]
