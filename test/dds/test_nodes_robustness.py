"""DDS: parameter validation, NaN commands, the command watchdog, PID restart."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from friction_plant.models import make_model
from friction_plant.plant import Plant, PlantParams
from lc_monitor.app.launcher import STATE_QOS_DEPTH, node_sections
from lc_monitor.scenario import load_scenario

pytestmark = pytest.mark.dds


def _stamp(msg: JointState) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _set(dds, client: AsyncParameterClient, params: list[Parameter]):
    fut = client.set_parameters(params)
    assert dds.spin_until(fut.done, 30.0), "set_parameters timed out"
    return fut.result().results


def _get(dds, client: AsyncParameterClient, names: list[str]) -> list:
    fut = client.get_parameters(names)
    assert dds.spin_until(fut.done, 30.0), "get_parameters timed out"
    from rclpy.parameter import parameter_value_to_python

    return [parameter_value_to_python(v) for v in fut.result().values]


def test_invalid_parameter_sets_rejected_with_reason_node_keeps_running(dds):
    sc = load_scenario("paper-lugre")
    sections = node_sections(sc.sections, duration=None, subscribers=0)
    sections["plant"]["lockstep_timeout"] = 0.01  # no controller: advance every 10 ms
    params = dds.params(sections)
    states: list[JointState] = []
    obs = dds.node("observer")
    obs.create_subscription(JointState, "joint_states", states.append, STATE_QOS_DEPTH)
    dds.start("plant", "friction_plant", "plant", params)
    dds.start("pid", "lc_pid", "pid", params, extra=("-r", "joint_states:=unused"))
    plant = AsyncParameterClient(obs, "plant")
    pid = AsyncParameterClient(obs, "pid")
    assert dds.spin_until(lambda: plant.services_are_ready() and pid.services_are_ready()
                          and len(states) > 5, 60.0), dds.logs()

    bad_plant = [
        ([Parameter("mass", value=0.0)], "mass"),
        ([Parameter("mass", value=-1.0)], "mass"),
        ([Parameter("friction.F_c", value=2.0)], "F_c"),           # F_s = 1 in this scenario
        ([Parameter("friction.model", value="no-such-model")], "friction.model"),
        ([Parameter("joint_type", value="spherical")], "joint_type must be one of"),
        ([Parameter("joint_type", value="revolute")], "joint_type cannot change"),
        ([Parameter("joint_name", value="elbow")], "joint_name cannot change"),
    ]
    for change, word in bad_plant:
        (res,) = _set(dds, plant, change)
        assert not res.successful, change
        assert word in res.reason, res.reason
    # the values did not change, and a valid set still works
    assert _get(dds, plant, ["mass", "friction.F_c", "friction.model", "joint_type"]) == [
        1.0, 0.6, "lugre", "prismatic"]
    (ok,) = _set(dds, plant, [Parameter("mass", value=2.0)])
    assert ok.successful, ok.reason
    assert _get(dds, plant, ["mass"]) == [2.0]

    fut = pid.set_parameters_atomically([Parameter("u_clamp_min", value=5.0),
                                         Parameter("u_clamp_max", value=1.0)])
    assert dds.spin_until(fut.done, 30.0)
    res = fut.result().result
    assert not res.successful and "u_clamp" in res.reason, res.reason
    (res,) = _set(dds, pid, [Parameter("antiwindup_strategy", value="bogus")])
    assert not res.successful and "antiwindup_strategy" in res.reason, res.reason
    for name in ("integrator_dead_band", "friction_feedforward", "feedforward_velocity_dead_zone"):
        (res,) = _set(dds, pid, [Parameter(name, value=-0.1)])
        assert not res.successful and name in res.reason, res.reason
    oks = _set(dds, pid, [Parameter("friction_feedforward", value=0.5),
                          Parameter("feedforward_velocity_dead_zone", value=1e-3)])
    assert all(r.successful for r in oks), [r.reason for r in oks]
    assert _get(dds, pid, ["friction_feedforward", "integrator_dead_band"]) == [0.5, 0.0]

    # still alive and still publishing after all of it
    n = len(states)
    assert dds.spin_until(lambda: len(states) > n + 5, 60.0), dds.logs()
    assert all(p.alive() for p in dds.group), dds.logs()


def test_nan_commands_never_reach_the_integrator(dds):
    """A test node plays the controller: valid u for 20 samples, NaN for 20, valid again.

    The effort each sample reports is what was integrated over the interval before it; stepping
    an in-process plant with those efforts must give the published positions (to 1e-9), and the
    NaN phase must show the last good command held (watchdog off).
    """
    sc = load_scenario("paper-lugre")
    sections = node_sections(sc.sections, duration=0.5, subscribers=1)
    # Each NaN sample costs one lock-step wait (the plant waits for a valid command, then
    # holds); a valid command later than the wait is held too, so the wait must outlast the
    # test node's worst latency: 20 ms once held 3 samples under two busy cores
    sections["plant"].update(command_timeout=0.0, lockstep_timeout=0.5)
    params = dds.params(sections)
    obs = dds.node("controller")
    pub = obs.create_publisher(JointState, "joint_commands", 100)
    states: list[JointState] = []

    def on_state(msg: JointState) -> None:
        states.append(msg)
        k = len(states) - 1
        u = math.nan if 20 <= k < 40 else 1.5 + 0.01 * k
        pub.publish(JointState(header=msg.header, name=["joint1"], position=[math.nan],
                               velocity=[math.nan], effort=[u]))

    obs.create_subscription(JointState, "joint_states", on_state, STATE_QOS_DEPTH)
    dds.start("plant", "friction_plant", "plant", params)
    n = 101
    assert dds.spin_until(lambda: len(states) >= n, 120.0), f"{len(states)}\n{dds.logs()}"
    effort = np.array([s.effort[0] for s in states[:n]])
    x = np.array([s.position[0] for s in states[:n]])
    assert np.all(np.isfinite(effort)) and np.all(np.isfinite(x))
    # during the NaN phase the last good command (sample 19's) is held
    np.testing.assert_array_equal(effort[21:41], 1.5 + 0.01 * 19)
    np.testing.assert_allclose(effort[41:], 1.5 + 0.01 * np.arange(40, n - 1), atol=1e-12)
    # replay the efforts on an in-process plant: same positions
    plant = Plant(PlantParams(mass=sc.mass), make_model(sc.friction_model, **sc.friction_params))
    ref = [plant.state.x]
    for u in effort[1:]:
        ref.append(plant.step(float(u), sc.control_period).x)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-9)
    assert "non-finite command" in dds.logs()


def test_watchdog_zeroes_effort_when_pid_dies_and_restart_resumes(dds):
    """Every wait is for the event under test, with a deadline generous for a loaded machine
    (a restarted node may take seconds to be discovered): the PID's commands arriving, the
    watchdog's zero effort, and after the restart the plant's "commands resumed" and a
    non-zero effort again."""
    sc = load_scenario("coulomb-pid")
    sections = node_sections(sc.sections, duration=None, subscribers=2)
    sections["plant"].update(command_timeout=0.05, lockstep_timeout=0.02)
    params = dds.params(sections)
    states: list[JointState] = []
    obs = dds.node("observer")
    obs.create_subscription(JointState, "joint_states", states.append, STATE_QOS_DEPTH)
    plant = dds.start("plant", "friction_plant", "plant", params)
    pid = dds.start("pid", "lc_pid", "pid", params)

    def pushing(since: int = 0) -> bool:
        return any(s.effort[0] != 0.0 for s in states[since:])

    assert dds.spin_until(pushing, 120.0), dds.logs()  # the PID pushes towards the setpoint
    dds.group.stop_one(pid)  # SIGINT to its group, reaped

    def zeroed(run: int = 5) -> bool:
        return len(states) > run and all(s.effort[0] == 0.0 for s in states[-run:])

    assert dds.spin_until(zeroed, 60.0), dds.logs()
    effort = [s.effort[0] for s in states]
    z = next(k for k in range(len(effort) - 1, 0, -1) if effort[k - 1] != 0.0)
    # the last fresh command is held for command_timeout / control_period = 10 samples, then 0
    held = effort[z - 10:z]
    assert held == [effort[z - 1]] * 10 and effort[z - 11] != effort[z - 1], effort[z - 12:z + 1]
    assert "effort 0" in dds.log_of(plant)
    k_restart = len(states)
    dds.start("pid2", "lc_pid", "pid", params)
    assert dds.spin_until(lambda: "commands resumed" in dds.log_of(plant), 120.0), dds.logs()
    assert dds.spin_until(lambda: pushing(k_restart), 60.0), (
        f"effort did not resume after the PID restarted\n{dds.logs()}")


def test_pid_setpoint_from_parameter_then_reference_topic(dds):
    """The test plays the plant; with i = d = 0 the command is exactly p (r - x)."""
    from std_msgs.msg import Float64

    sc = load_scenario("coulomb-pid", ["pid.i=0", "pid.d=0", "pid.p=2.5", "pid.setpoint=1.0"])
    params = dds.params(node_sections(sc.sections, duration=None))
    obs = dds.node("fake_plant")
    pub_state = obs.create_publisher(JointState, "joint_states", 100)
    pub_ref = obs.create_publisher(Float64, "reference", 10)
    cmds: list[JointState] = []
    sub_cmds = obs.create_subscription(JointState, "joint_commands", cmds.append, 100)
    pid = dds.start("pid", "lc_pid", "pid", params)
    assert dds.spin_until(lambda: pub_state.get_subscription_count() >= 1
                          and pub_ref.get_subscription_count() >= 1
                          and sub_cmds.get_publisher_count() >= 1, 60.0), dds.logs()

    def send(k: int, x: float) -> JointState:
        """Publish the state of sample k until the answer stamped with it arrives.

        Each end sees a match at its own moment, so a first state may reach no reader; a
        repeated stamp is harmless (dt = 0: the PID returns its last command unchanged).
        """
        msg = JointState(name=["other", "joint1"], position=[9.0, x], velocity=[9.0, 0.0],
                         effort=[0.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 5_000_000, 1_000_000_000)
        stamp = _stamp(msg)
        answers = [c for c in cmds if _stamp(c) == stamp]
        deadline = time.monotonic() + 60.0
        while not answers and time.monotonic() < deadline:
            pub_state.publish(msg)
            dds.spin_until(lambda: any(_stamp(c) == stamp for c in cmds), 1.0)
            answers = [c for c in cmds if _stamp(c) == stamp]
        assert answers, f"no answer to sample {k}\n{dds.logs()}"
        return answers[0]

    assert send(0, 0.2).effort[0] == 0.0          # dt_0 = 0: the initial command
    c = send(1, 0.2)
    assert c.effort[0] == pytest.approx(2.5 * (1.0 - 0.2), abs=1e-12)
    assert _stamp(c) == 5_000_000 and list(c.name) == ["joint1"]
    pub_ref.publish(Float64(data=-0.5))
    pub_ref.publish(Float64(data=math.nan))       # ignored, with a warning
    # in order on one reliable topic: once the NaN is logged, -0.5 has been taken
    assert dds.spin_until(lambda: "non-finite reference" in dds.log_of(pid), 60.0), dds.logs()
    assert send(2, 0.2).effort[0] == pytest.approx(2.5 * (-0.5 - 0.2), abs=1e-12)
