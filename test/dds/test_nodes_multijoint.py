"""DDS: one plant and one PID node for every joint of the shipped arm.

The independent truth is the in-process loop of each joint (``lc_monitor.simulate`` of
``joint_sections``): the joints are independent loops, so the DDS run's joint J must be
``lcsim simulate --scenario arm --joint J`` sample for sample.
"""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from lc_monitor.app.launcher import STATE_QOS_DEPTH, node_sections
from lc_monitor.scenario import load_scenario_file
from lc_monitor.simulate import simulate

pytestmark = pytest.mark.dds


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_the_arm_over_dds_is_every_joints_in_process_loop(dds):
    arm = load_scenario_file("arm")
    joints = list(arm.joints)
    duration = 3.0  # > one elbow hunting period: every joint has moved
    refs = {j: simulate(loop, duration) for j, loop in arm.joints.items()}
    n = len(refs[joints[0]].t)
    sections = node_sections(arm.sections, duration=duration, subscribers=2)
    sections["plant"]["lockstep_timeout"] = 0.0  # wait for every command: no held step
    params = dds.params(sections)
    obs = dds.node("observer")
    states: list[JointState] = []
    friction: list[WrenchStamped] = []
    obs.create_subscription(JointState, "joint_states", states.append, STATE_QOS_DEPTH)
    fric_sub = obs.create_subscription(WrenchStamped, "friction_force", friction.append,
                                       STATE_QOS_DEPTH)
    plant = dds.start("plant", "friction_plant", "plant", params)
    # t = 0 comes once the PID subscribes too: start it after friction_force is matched
    assert dds.spin_until(lambda: fric_sub.get_publisher_count() >= 1, 120.0), dds.logs()
    dds.start("pid", "lc_pid", "pid", params)
    ok = dds.spin_until(lambda: len(states) >= n and "end_time" in dds.log_of(plant), 120.0)
    assert ok, f"received {len(states)} of {n} samples\n{dds.logs()}"
    # one friction_force per joint and sample: the observer takes them one callback at a time
    assert dds.spin_until(lambda: len(friction) >= n * len(joints), 60.0), \
        f"friction_force: {len(friction)} of {n * len(joints)}\n{dds.logs()}"
    dds.spin_for(0.5)  # anything published before that log line has arrived by now
    assert len(states) == n, "the plant went past end_time"
    assert all(list(m.name) == joints for m in states)  # one JointState, every joint
    np.testing.assert_array_equal([_stamp(m) for m in states], refs[joints[0]].stamp_ns)
    for k, joint in enumerate(joints):
        ref = refs[joint]
        np.testing.assert_array_equal([m.position[k] for m in states], ref.x, err_msg=joint)
        np.testing.assert_array_equal([m.velocity[k] for m in states], ref.v, err_msg=joint)
        # effort of sample k is the command held over [t_{k-1}, t_k): u_{k-1}
        np.testing.assert_array_equal([m.effort[k] for m in states[1:]], ref.u[:-1],
                                      err_msg=joint)
        fr = sorted((_stamp(m), m.wrench.force.x) for m in friction
                    if m.header.frame_id == joint)
        assert len(fr) == n, f"friction_force of {joint}: {len(fr)} of {n}"
        np.testing.assert_array_equal([f[1] for f in fr], ref.friction, err_msg=joint)
    # (the efforts above are what the plant took from the controller's one command per sample,
    # matched by name; the command's own shape is tested with a fake plant below: an observer of
    # joint_commands may be matched only after the short run is over)
    # the loops did something: the elbow hunts, the others moved to their setpoints
    assert all(np.ptp(refs[j].x) > 1e-3 for j in joints)


def test_per_joint_parameters_are_set_live_only_when_every_joint_still_builds(dds):
    arm = load_scenario_file("arm")
    sections = node_sections(arm.sections, duration=None, subscribers=0)
    sections["plant"]["lockstep_timeout"] = 0.01  # no controller needed: it advances
    params = dds.params(sections)
    dds.start("plant", "friction_plant", "plant", params)
    dds.start("pid", "lc_pid", "pid", params, extra=("-r", "joint_states:=unused"))
    obs = dds.node("observer")
    plant = AsyncParameterClient(obs, "plant")
    pid = AsyncParameterClient(obs, "pid")
    assert dds.spin_until(lambda: plant.services_are_ready() and pid.services_are_ready(),
                          60.0), dds.logs()

    def set_(client, changes):
        fut = client.set_parameters_atomically(changes)
        assert dds.spin_until(fut.done, 30.0), "set_parameters timed out"
        return fut.result().result

    def get(client, names):
        fut = client.get_parameters(names)
        assert dds.spin_until(fut.done, 30.0), "get_parameters timed out"
        from rclpy.parameter import parameter_value_to_python

        return [parameter_value_to_python(v) for v in fut.result().values]

    elbow = arm.joints["elbow"]
    # every joint's values are its own parameters, as the file gave them (own over shared)
    assert get(plant, ["elbow.mass", "elbow.friction.model", "elbow.friction.F_s",
                       "wrist.joint_type"]) == [elbow.mass, "lugre",
                                                elbow.friction_params["F_s"], "revolute"]
    assert get(pid, ["elbow.p", "elbow.i", "base.i"]) == [elbow.gains.p, elbow.gains.i, 0.0]
    for client, change, word in (
            (plant, [Parameter("elbow.mass", value=0.0)], "plant.elbow.mass"),
            (plant, [Parameter("elbow.friction.F_c", value=9.0)], "plant.elbow.friction"),
            (plant, [Parameter("wrist.joint_type", value="prismatic")],
             "wrist.joint_type cannot change"),
            (pid, [Parameter("elbow.u_clamp_min", value=5.0),
                   Parameter("elbow.u_clamp_max", value=1.0)], "elbow.u_clamp_min")):
        res = set_(client, change)
        assert not res.successful and word in res.reason, res.reason
    assert get(plant, ["elbow.mass"]) == [elbow.mass]
    assert set_(plant, [Parameter("elbow.mass", value=0.3)]).successful
    assert set_(pid, [Parameter("elbow.p", value=70.0)]).successful
    assert get(plant, ["elbow.mass", "base.mass"]) == [0.3, arm.joints["base"].mass]
    assert get(pid, ["elbow.p"]) == [70.0]
    assert all(p.alive() for p in dds.group), dds.logs()


def test_the_pid_answers_every_joint_in_one_message_and_takes_per_joint_references(dds):
    """The test plays the plant; with i = d = 0 every joint's command is exactly p (r - x)."""
    import math
    import time

    from std_msgs.msg import Float64

    sets = [f"pid.{j}.{k}=0.0" for j in ("base", "shoulder", "elbow", "wrist") for k in "id"]
    arm = load_scenario_file("arm", sets)
    joints = list(arm.joints)
    params = dds.params(node_sections(arm.sections, duration=None))
    obs = dds.node("fake_plant")
    pub_state = obs.create_publisher(JointState, "joint_states", 100)
    pub_ref = obs.create_publisher(Float64, "reference/elbow", 10)
    cmds: list[JointState] = []
    sub_cmds = obs.create_subscription(JointState, "joint_commands", cmds.append, 100)
    pid = dds.start("pid", "lc_pid", "pid", params)
    assert dds.spin_until(lambda: pub_state.get_subscription_count() >= 1
                          and pub_ref.get_subscription_count() >= 1
                          and sub_cmds.get_publisher_count() >= 1, 60.0), dds.logs()
    x = {"base": 0.1, "shoulder": -0.2, "elbow": 0.3, "wrist": 0.05}
    order = ["wrist", "other", "elbow", "base", "shoulder"]  # any order, extra names allowed

    def send(k: int) -> JointState:
        msg = JointState(name=order, position=[x.get(j, 9.0) for j in order],
                         velocity=[0.0] * len(order), effort=[0.0] * len(order))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 5_000_000, 1_000_000_000)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:  # repeat until answered: a first one may be lost
            pub_state.publish(msg)
            if dds.spin_until(lambda: any(_stamp(c) == _stamp(msg) for c in cmds), 1.0):
                return next(c for c in cmds if _stamp(c) == _stamp(msg))
        raise AssertionError(f"no answer to sample {k}\n{dds.logs()}")

    send(0)
    c = send(1)
    assert list(c.name) == joints and all(math.isnan(v) for v in [*c.position, *c.velocity])
    for k, j in enumerate(joints):
        loop = arm.joints[j]
        assert c.effort[k] == pytest.approx(loop.gains.p * (loop.setpoint - x[j]), abs=1e-12)
    pub_ref.publish(Float64(data=-0.5))
    pub_ref.publish(Float64(data=math.nan))  # ignored, with a warning
    assert dds.spin_until(lambda: "non-finite reference" in dds.log_of(pid), 60.0), dds.logs()
    c = send(2)
    e = joints.index("elbow")
    assert c.effort[e] == pytest.approx(arm.joints["elbow"].gains.p * (-0.5 - x["elbow"]),
                                        abs=1e-12)
    base = joints.index("base")
    assert c.effort[base] == pytest.approx(
        arm.joints["base"].gains.p * (arm.joints["base"].setpoint - x["base"]), abs=1e-12)
