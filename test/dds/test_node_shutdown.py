"""DDS: every node stops cleanly on SIGINT, on SIGTERM and on two quick SIGINTs.

A terminal's Ctrl-C under a launcher reaches each node twice (from the terminal and from the
launcher): the second one arrives during cleanup and must not raise. Each round starts plant,
pid, monitor and recorder in one domain, waits until every one answers its parameter service
(it spins, so its signal handling is installed), signals every process group, and asserts exit
code 0 and no traceback in any log.
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from lc_monitor.app.launcher import STATE_QOS_DEPTH, node_sections
from lc_monitor.scenario import load_scenario

pytestmark = pytest.mark.dds

NODES = (("plant", "friction_plant"), ("pid", "lc_pid"), ("monitor", "lc_monitor"),
         ("recorder", "lc_monitor"))


@pytest.mark.parametrize("signals", [(signal.SIGINT,), (signal.SIGTERM,),
                                     (signal.SIGINT, signal.SIGINT)],
                         ids=["sigint", "sigterm", "sigint-twice"])
def test_nodes_exit_0_without_traceback(dds, signals):
    sc = load_scenario("coulomb-pid")
    sections = node_sections(sc.sections, duration=None, subscribers=0, extra={
        "recorder": {"output": str(dds.tmp / "bag"), "topics": [""], "use_sim_time": True}})
    sections["plant"]["lockstep_timeout"] = 0.01
    sections["monitor"]["predict"] = False
    params = dds.params(sections)
    obs = dds.node("observer")
    states: list[JointState] = []
    obs.create_subscription(JointState, "joint_states", states.append, STATE_QOS_DEPTH)
    procs = {name: dds.start(name, pkg, name, params)
             for name, pkg in NODES}
    clients = [AsyncParameterClient(obs, name) for name in procs]
    assert dds.spin_until(lambda: all(c.services_are_ready() for c in clients)
                          and len(states) > 10, 120.0), dds.logs()
    for sig in signals:  # every group, as a terminal's Ctrl-C does
        for p in procs.values():
            os.killpg(p.pid, sig)
        time.sleep(0.05)
    deadline = time.monotonic() + 60.0
    for name, p in procs.items():
        left = max(0.1, deadline - time.monotonic())
        p.popen.wait(timeout=left)
        assert p.returncode() == 0, f"{name}: rc={p.returncode()}\n{dds.logs()}"
    for name, p in procs.items():
        text = dds.log_of(p)
        assert "Traceback" not in text, f"{name}:\n{text[-3000:]}"
    # The recorder's bag is finished and its metadata counts what the file holds: a signal
    # never lands between a message's write and its count.
    import yaml
    from mcap.reader import make_reader

    meta = yaml.safe_load((dds.tmp / "bag" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    counted: dict[str, int] = {}
    for f in info["relative_file_paths"]:
        with open(dds.tmp / "bag" / f, "rb") as fh:
            for _schema, channel, _msg in make_reader(fh).iter_messages():
                counted[channel.topic] = counted.get(channel.topic, 0) + 1
    assert sum(counted.values()) == info["message_count"] > 0
    for entry in info["topics_with_message_count"]:
        name = entry["topic_metadata"]["name"]
        assert counted.get(name, 0) == entry["message_count"], name


def test_monitor_exits_0_while_its_prediction_is_still_running(dds):
    # The prediction runs in a worker process (an orbit and DF tables: seconds to minutes);
    # a stop must not wait for it, or launch escalates to SIGTERM and SIGKILL.
    sc = load_scenario("paper")
    sections = node_sections(sc.sections, duration=None, subscribers=0)
    sections["plant"]["lockstep_timeout"] = 0.01
    params = dds.params(sections)
    obs = dds.node("observer")
    computing: list[bool] = []

    def on_diag(msg: DiagnosticArray) -> None:
        computing.extend(any("computing" in kv.value for kv in st.values) for st in msg.status)

    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    procs = {name: dds.start(name, pkg, name, params) for name, pkg in NODES[:3]}
    assert dds.spin_until(lambda: any(computing), 120.0), dds.logs()
    os.killpg(procs["monitor"].pid, signal.SIGINT)
    procs["monitor"].popen.wait(timeout=30.0)
    assert procs["monitor"].returncode() == 0, dds.logs()
    assert "Traceback" not in dds.log_of(procs["monitor"])
