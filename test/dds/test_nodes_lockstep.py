"""DDS: the lock-step plant + PID nodes reproduce the in-process simulation sample for sample."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from lc_monitor.app.launcher import STATE_QOS_DEPTH, node_sections
from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import simulate

pytestmark = pytest.mark.dds


def _collect(dds, n_expected: int):
    obs = dds.node("observer")
    got: list[tuple[int, float, float, float]] = []

    def on_state(msg: JointState) -> None:
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        got.append((ns, msg.position[0], msg.velocity[0], msg.effort[0]))

    obs.create_subscription(JointState, "joint_states", on_state, STATE_QOS_DEPTH)
    return got


def _collect_friction(dds):
    obs = dds.node("friction_observer")
    got: list[tuple[int, float]] = []

    def on_friction(msg: WrenchStamped) -> None:
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        got.append((ns, msg.wrench.force.x))

    sub = obs.create_subscription(WrenchStamped, "friction_force", on_friction,
                                  STATE_QOS_DEPTH)
    return got, sub


def test_lockstep_paper_lugre_equals_in_process_simulation(dds):
    scenario = load_scenario("paper-lugre")
    duration = 2.0
    ref = simulate(scenario, duration)
    n = len(ref.x)
    # Plant waits for both the PID and our observer before t = 0: nothing is missed.
    sections = node_sections(scenario.sections, duration=duration, subscribers=2)
    params = dds.params(sections)
    got = _collect(dds, n)
    # The plant skips friction_force while nobody reads it; a reader matched before t = 0
    # must still get every sample.
    fric, fric_sub = _collect_friction(dds)
    plant = dds.start("plant", "friction_plant", "plant", params)
    # t = 0 comes once the PID subscribes too: start it only after friction_force is matched,
    # or on a loaded machine the first samples can go out before this reader is known
    assert dds.spin_until(lambda: fric_sub.get_publisher_count() >= 1, 120.0), dds.logs()
    dds.start("pid", "lc_pid", "pid", params)
    # The plant logs end_time once it has published its last sample and stopped stepping.
    ok = dds.spin_until(lambda: len(got) >= n and "end_time" in dds.log_of(plant), 120.0)
    assert ok, f"received {len(got)} of {n} samples\n{dds.logs()}"
    dds.spin_for(0.5)  # anything published before that log line has arrived by now
    assert len(got) == n, "the plant went past end_time"
    stamps = np.array([g[0] for g in got], dtype=np.int64)
    x = np.array([g[1] for g in got])
    v = np.array([g[2] for g in got])
    effort = np.array([g[3] for g in got])
    np.testing.assert_array_equal(stamps, ref.stamp_ns)
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, ref.v, rtol=0, atol=1e-9)
    # effort of sample k is the command held over [t_{k-1}, t_k): u_{k-1} of the reference.
    np.testing.assert_allclose(effort[1:], ref.u[:-1], rtol=0, atol=1e-9)
    assert effort[0] == 0.0
    assert len(fric) == n, f"friction_force: {len(fric)} of {n} samples"
    np.testing.assert_array_equal([f[0] for f in fric], ref.stamp_ns)
    np.testing.assert_allclose([f[1] for f in fric], ref.friction, rtol=0, atol=1e-9)
    # the loop actually moved (not a trivially equal resting plant)
    assert math.isclose(ref.x.max(), x.max()) and x.max() > 0.1
