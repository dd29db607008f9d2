"""A stand-in for a 6-joint robot: ``joint_states`` at 200 Hz with wall-clock stamps, and its URDF.

Run by ``test_monitor_joints.py`` as ``python arm_source.py TRAJECTORY.npz [--ros-args ...]``.
No ``/clock``, no plant or controller node of ours. The joints (``JOINTS``):

- one hunting joint: the recorded steady-state stick-slip cycle of our simulator (the ``.npz``:
  ``tau`` [s], ``x``, ``v`` over one period ``period``), repeated;
- two still joints (constant positions);
- three joints moving along smooth commanded sinusoids.

``robot_description`` (std_msgs/String, transient local, as robot_state_publisher publishes it)
declares every joint revolute. SIGINT ends it quietly.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint", "wrist_3_joint")
HUNTING = "elbow_joint"
STILL = {"shoulder_pan_joint": 0.25, "wrist_2_joint": -1.2}
#: joint -> (mean, amplitude [rad], period [s]) of its commanded sinusoid
SMOOTH = {"shoulder_lift_joint": (-0.8, 0.3, 1.3), "wrist_1_joint": (0.4, 0.2, 1.7),
          "wrist_3_joint": (0.0, 0.5, 2.1)}
RATE = 200.0  # Hz


def urdf() -> str:
    """A URDF of a 6-joint arm whose joints are all revolute (links elided to the chain)."""
    links = "".join(f'<link name="l{i}"/>' for i in range(len(JOINTS) + 1))
    joints = "".join(
        f'<joint name="{j}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<limit lower="-6.28" upper="6.28" effort="100" velocity="3"/></joint>'
        for i, j in enumerate(JOINTS))
    return f'<?xml version="1.0"?><robot name="arm">{links}{joints}</robot>'


class ArmSource(Node):
    """Publishes the arm's joint states on a wall-clock timer."""

    def __init__(self, trajectory: str) -> None:
        super().__init__("arm_source")
        data = np.load(trajectory)
        self._tau = data["tau"]
        self._x = data["x"]
        self._v = data["v"]
        self._period = float(data["period"])
        self._pub = self.create_publisher(JointState, "joint_states", 100)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._desc = self.create_publisher(String, "robot_description", latched)
        self._desc.publish(String(data=urdf()))
        self._t0 = self.get_clock().now().nanoseconds
        self.create_timer(1.0 / RATE, self._tick)

    def _tick(self) -> None:
        now = self.get_clock().now()
        t = (now.nanoseconds - self._t0) * 1e-9
        msg = JointState(name=list(JOINTS))
        msg.header.stamp = now.to_msg()
        pos, vel = [], []
        for j in JOINTS:
            if j == HUNTING:
                ph = t % self._period
                pos.append(float(np.interp(ph, self._tau, self._x)))
                vel.append(float(np.interp(ph, self._tau, self._v)))
            elif j in STILL:
                pos.append(STILL[j])
                vel.append(0.0)
            else:
                mean, amp, per = SMOOTH[j]
                w = 2 * math.pi / per
                pos.append(mean + amp * math.sin(w * t))
                vel.append(amp * w * math.cos(w * t))
        msg.position, msg.velocity, msg.effort = pos, vel, [0.0] * len(JOINTS)
        self._pub.publish(msg)


def main() -> None:
    rclpy.init(args=sys.argv)
    node = ArmSource(rclpy.utilities.remove_ros_args(sys.argv)[1])
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
