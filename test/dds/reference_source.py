"""A stand-in robot with references: ``joint_states`` and its joints' references at 200 Hz.

Run by ``test_monitor_joints.py`` and ``test_record_dds.py`` as ``python reference_source.py
[--duration S] [--subscribers N] [--ros-args ...]``. Wall-clock stamps, no ``/clock``. Four
joints (``JOINTS``), each a periodic motion of period ``PERIOD`` whose verdict only the
reference can give right:

- ``lift``: a smooth sinusoid that follows its moving reference (commanded);
- ``elbow``: a stick-slip wave around a constant reference (hunting);
- ``wrist``: the same stick-slip shape, but commanded: its reference moves with it (a pick and
  place that dwells at each end; without the reference it would read as hunting);
- ``roll``: a smooth sinusoid around a constant reference (a smooth limit cycle, e.g. from
  backlash; without the reference it would read as commanded).

References go out just before each state: ``reference_states`` (sensor_msgs/JointState, the
four joints' positions, stamped like the state) and, for ``roll`` only, ``setpoint``
(std_msgs/Float64, the constant, published once a second). With ``--subscribers N`` nothing is
published before ``joint_states`` and ``reference_states`` have N subscribers each (a recorder
then misses nothing); with ``--duration S`` it stops after S s of publishing, prints ``done K``
(K states published) and exits 0. SIGINT ends it quietly.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

JOINTS = ("lift", "elbow", "wrist", "roll")
PERIOD = 1.5  # s
RATE = 200.0  # Hz
ROLL_REF = 0.2  # the roll joint's constant reference
_KNOTS = [0.0, 0.1, 0.5, 0.6, 1.0]
_LEVELS = [-1.0, 1.0, 1.0, -1.0, -1.0]


def stick_slip(t: float) -> tuple[float, float]:
    """Unit stick-slip wave and its velocity at time t: flat at -1 and +1 for 40 % of the
    period each, a slip of 10 % between."""
    ph = (t / PERIOD) % 1.0
    x = float(np.interp(ph, _KNOTS, _LEVELS))
    v = 2.0 / (0.1 * PERIOD) if ph < 0.1 else (-2.0 / (0.1 * PERIOD) if 0.5 <= ph < 0.6 else 0.0)
    return x, v


def motion(t: float) -> tuple[list[float], list[float], list[float]]:
    """Positions, velocities and references of the four joints at time t."""
    w = 2 * math.pi / PERIOD
    s, c = math.sin(w * t), math.cos(w * t)
    lift = (-0.5 + 0.3 * s, 0.3 * w * c)
    ss, vss = stick_slip(t)
    elbow = (1.0 + 0.02 * ss, 0.02 * vss)
    wrist = (0.4 + 0.25 * ss, 0.25 * vss)
    roll = (ROLL_REF + 0.01 * s, 0.01 * w * c)
    pos = [lift[0], elbow[0], wrist[0], roll[0]]
    vel = [lift[1], elbow[1], wrist[1], roll[1]]
    ref = [lift[0], 1.0, wrist[0], ROLL_REF]
    return pos, vel, ref


class ReferenceSource(Node):
    """Publishes the joints' states and references on a wall-clock timer."""

    def __init__(self, duration: float, subscribers: int) -> None:
        super().__init__("reference_source")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self._pub = self.create_publisher(JointState, "joint_states", qos)
        self._ref = self.create_publisher(JointState, "reference_states", qos)
        self._sp = self.create_publisher(Float64, "setpoint", qos)
        self._duration = duration
        self._subscribers = subscribers
        self._t0: float | None = None
        self._sent = 0
        self.finished = False
        self.create_timer(1.0 / RATE, self._tick)

    def _tick(self) -> None:
        if self.finished:
            return
        now = self.get_clock().now().nanoseconds
        if self._t0 is None:
            if min(self._pub.get_subscription_count(),
                   self._ref.get_subscription_count()) < self._subscribers:
                return
            self._t0 = now * 1e-9
        t = now * 1e-9 - self._t0
        if self._duration and t > self._duration:
            self.finished = True
            print(f"done {self._sent}", flush=True)
            return
        pos, vel, ref = motion(t)
        sec, nsec = divmod(now, 1_000_000_000)
        r = JointState(name=list(JOINTS), position=ref, velocity=[math.nan] * 4,
                       effort=[math.nan] * 4)
        r.header.stamp.sec, r.header.stamp.nanosec = sec, nsec
        self._ref.publish(r)
        if self._sent % int(RATE) == 0:
            self._sp.publish(Float64(data=ROLL_REF))
        m = JointState(name=list(JOINTS), position=pos, velocity=vel, effort=[0.0] * 4)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        self._pub.publish(m)
        self._sent += 1


def main() -> None:
    args = rclpy.utilities.remove_ros_args(sys.argv)[1:]
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=0.0)
    parser.add_argument("--subscribers", type=int, default=0)
    opts = parser.parse_args(args)
    rclpy.init()
    node = ReferenceSource(opts.duration, opts.subscribers)
    try:
        while rclpy.ok() and not node.finished:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
