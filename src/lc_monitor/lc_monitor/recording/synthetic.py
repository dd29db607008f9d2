"""Synthetic bags: what the recorder would store for ``lcsim run``, from an in-process run.

Used by the recorder benchmark and the tests; it needs rclpy's serialisation (no ROS graph).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["synthetic_bag"]

JOINT_STATE = "sensor_msgs/msg/JointState"


def synthetic_bag(
    folder: str | Path,
    *,
    scenario: str = "paper",
    duration: float = 200.0,
    topic: str = "/joint_states",
) -> Path:
    """Write a bag of an in-process simulated run (JointState per control period + scenario).

    What the recorder would store for ``lcsim run`` minus the live nodes: the samples of
    :func:`lc_monitor.simulate.simulate` stamped ``k * control_period_ns``, log time = stamp.

    Returns
    -------
    Path
        The bag folder.
    """
    from rclpy.serialization import serialize_message  # no ROS graph: serialisation only
    from sensor_msgs.msg import JointState

    from lc_monitor.recording.writer import BagRecorder
    from lc_monitor.scenario import load_scenario
    from lc_monitor.simulate import simulate

    scen = load_scenario(scenario)
    res = simulate(scen, duration=duration)
    joint = scen.sections.get("plant", {}).get("ros__parameters", {}).get("joint_name", "joint1")
    with BagRecorder(folder, scenario_yaml=scen.to_yaml()) as rec:
        cid = rec.add_topic(topic, JOINT_STATE)
        msg = JointState()
        msg.name = [joint]
        for k in range(len(res.t)):
            ns = int(res.stamp_ns[k])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            msg.position = [float(res.x[k])]
            msg.velocity = [float(res.v[k])]
            msg.effort = [float(res.u[k])]
            rec.write(cid, serialize_message(msg), ns)
    return Path(folder)
