"""DDS: ``lcsim param`` and ``lcsim echo`` against running nodes, ``lcsim replay``'s summary against
what a subscriber received. The CLI runs as a subprocess on the test's domain (``--domain-id``),
as a user would run it in a second terminal."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from lc_monitor.app.launcher import node_sections
from lc_monitor.scenario import load_scenario

pytestmark = pytest.mark.dds

DEADLINE = 60.0
"""Wall seconds any one event (a node appearing, a message, an answer) may take."""


def lcsim(dds, *argv: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "ROS_LOG_DIR": str(dds.tmp / "roslog")}
    return subprocess.run([sys.executable, "-m", "lc_monitor", *argv], capture_output=True,
                          text=True, timeout=timeout, env=env, check=False)


def _ros(dds) -> tuple[str, ...]:
    return ("--domain-id", str(dds.domain_id), "--timeout", str(DEADLINE))


def _pid(dds):
    sections = node_sections(load_scenario("coulomb-pid").sections, duration=None, subscribers=1)
    return dds.start("pid", "lc_pid", "pid", dds.params(sections))


def test_param_set_changes_the_running_pid_and_get_reads_it_back(dds) -> None:
    _pid(dds)
    r = lcsim(dds, "param", "set", "/pid", "p", "5.0", *_ros(dds))
    assert r.returncode == 0, r.stderr + dds.logs()
    # the truth: the node's own parameter service, asked by the test's rclpy client
    obs = dds.node("observer")
    client = AsyncParameterClient(obs, "pid")
    assert dds.spin_until(client.services_are_ready, DEADLINE)
    fut = client.get_parameters(["p"])
    assert dds.spin_until(fut.done, DEADLINE)
    assert Parameter.from_parameter_msg(
        _msg("p", fut.result().values[0])).value == 5.0
    r = lcsim(dds, "param", "get", "/pid", "p", *_ros(dds))
    assert r.returncode == 0 and float(r.stdout) == 5.0, r.stderr
    # an integer for a declared double is sent as the double
    r = lcsim(dds, "param", "set", "/pid", "p", "4", *_ros(dds))
    assert r.returncode == 0, r.stderr
    assert float(lcsim(dds, "param", "get", "/pid", "p", *_ros(dds)).stdout) == 4.0
    r = lcsim(dds, "param", "list", "/pid", *_ros(dds))
    listed = {ln.strip() for ln in r.stdout.splitlines()}
    assert r.returncode == 0 and {"p", "i", "d", "setpoint"} <= listed, r.stdout


def _msg(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg

    return ParameterMsg(name=name, value=value)


def test_param_set_bad_value_prints_the_nodes_reason_and_exits_1(dds) -> None:
    _pid(dds)
    r = lcsim(dds, "param", "set", "/pid", "p", "-1.0", *_ros(dds))
    assert r.returncode == 1, r.stdout + r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("lcsim param: /pid rejected p=-1.0: "), line
    assert len(line) > len("lcsim param: /pid rejected p=-1.0: ") + 5  # the reason itself
    # still running, value unchanged (the node's truth)
    r = lcsim(dds, "param", "get", "/pid", "p", *_ros(dds))
    assert r.returncode == 0 and float(r.stdout) == 3.0, r.stderr


def test_param_on_a_missing_node_is_one_line_exit_2_naming_the_nodes_seen(dds) -> None:
    _pid(dds)
    assert lcsim(dds, "param", "get", "/pid", "p", *_ros(dds)).returncode == 0  # /pid is up
    r = lcsim(dds, "param", "get", "/pd", "p", "--domain-id", str(dds.domain_id),
              "--timeout", "3")
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("lcsim param: error: node /pd not found within 3 s"), line
    assert "did you mean /pid?" in line


def test_echo_diagnostics_once_prints_the_monitors_status(dds) -> None:
    sc = load_scenario("coulomb-pid")
    sections = node_sections(sc.sections, duration=None, subscribers=2)
    dds.start("monitor", "lc_monitor", "monitor", dds.params(sections))
    r = lcsim(dds, "echo", "/diagnostics", "--once", *_ros(dds))
    assert r.returncode == 0, r.stderr + dds.logs()
    docs = [d for d in yaml.safe_load_all(r.stdout) if d is not None]
    assert len(docs) == 1, r.stdout
    names = [st["name"] for st in docs[0]["status"]]
    assert any(n.startswith("/monitor") for n in names), names
    st = docs[0]["status"][0]
    assert {"level", "name", "message", "hardware_id", "values"} <= set(st)
    assert all(set(kv) == {"key", "value"} for kv in st["values"])


def test_replay_summary_counts_what_a_subscriber_received(dds, tmp_path: Path) -> None:
    from lc_monitor.recording.reader import open_bag
    from lc_monitor.recording.synthetic import synthetic_bag

    bag = synthetic_bag(tmp_path / "bag", scenario="coulomb-pid", duration=2.0)
    recorded = open_bag(str(bag)).topics["/joint_states"].message_count
    got: list[JointState] = []
    obs = dds.node("observer")
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    obs.create_subscription(JointState, "/joint_states", got.append,
                            QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                                       reliability=ReliabilityPolicy.RELIABLE))
    # --wait-for-subscribers waits until every topic it publishes has one, /clock included:
    # subscribed to both, the replay starts once they match (not after the whole wait)
    from rosgraph_msgs.msg import Clock

    obs.create_subscription(Clock, "/clock", lambda _m: None, 10)
    env = {**os.environ, "ROS_DOMAIN_ID": str(dds.domain_id),
           "ROS_LOG_DIR": str(dds.tmp / "roslog")}
    proc = subprocess.Popen([sys.executable, "-m", "lc_monitor", "replay", str(bag),
                             "--rate", "4", "--topics", "/joint_states",
                             "--wait-for-subscribers", str(DEADLINE)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert dds.spin_until(lambda: proc.poll() is not None and len(got) >= recorded,
                              DEADLINE * 2)
        out, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert len(got) == recorded
    assert f"{recorded} messages on 1 topics" in out, out
    assert f"/joint_states  {recorded}" in out, out
    assert "rate " in out and "x recorded time" in out
    assert "lcsim replay: " in err  # the non-TTY progress line
