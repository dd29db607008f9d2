"""The launch file under the real ``launch``/``launch_ros`` (jazzy), where they are installed.

PyPI has no launch or launch_ros, so CI skips this; ``test/test_launch_spec.py`` checks there what
the launch file starts. To run it, build the tools from their jazzy sources into a throwaway venv
beside the project's ROS wheels (README, "The real ROS 2 command-line tools") and point
``LCSIM_ROS_TOOLS_PYTHON`` at that venv's python.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory

from lc_monitor.app.launcher import DomainLease
from lc_monitor.monitor.offline import analyze_bag, analyze_joints

TOOLS = os.environ.get("LCSIM_ROS_TOOLS_PYTHON", "")

# LaunchService over the installed launch file with name:=value arguments, as `ros2 launch` does.
RUNNER = """
import sys
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
args = [a.split(":=", 1) for a in sys.argv[2:]]
service = LaunchService()
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]), launch_arguments=args)]))
sys.exit(service.run())
"""


def _tools_ok() -> bool:
    if not TOOLS:
        return False
    probe = subprocess.run([TOOLS, "-c", "import launch, launch_ros"], capture_output=True,
                           timeout=120)
    return probe.returncode == 0


pytestmark = [pytest.mark.dds, pytest.mark.skipif(
    not _tools_ok(), reason="real launch/launch_ros not installed (set LCSIM_ROS_TOOLS_PYTHON)")]

LAUNCH_FILE = Path(get_package_share_directory("lc_monitor")) / "launch" / "limit_cycle.launch.py"


def _launch(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    with DomainLease() as lease:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id),
                   ROS_LOG_DIR=str(tmp / "roslog"))
        p = subprocess.Popen([TOOLS, "-c", RUNNER, str(LAUNCH_FILE), *args], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
        try:
            out, err = p.communicate(timeout=300)
        finally:
            # A launch that fails part way leaves the nodes it had started running (seen: an
            # orphaned node kept a leased domain busy after the lease ended): end the group.
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def test_a_namespaced_recorded_run_ends_with_its_duration_and_analyses_offline_equal_online(
        tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    p = _launch(tmp_path, "scenario:=paper", "duration:=5", "record:=true", f"bag:={bag}",
                "namespace:=/arm1")
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    result = analyze_bag(bag, topic="/arm1/joint_states")
    assert result.samples == 1001  # t = 0 .. 5 s every 5 ms: the namespace kept the parameters
    assert result.scenario_name == "paper"
    assert result.compared > 0 and result.equal, result.mismatches[:5]


def test_the_arm_scenario_under_a_namespace_warns_for_its_hunting_joint_only(
        tmp_path: Path) -> None:
    # one plant, pid and monitor for four joints; 20 s holds ~7 of the elbow's 2.7 s cycles
    bag = tmp_path / "bag"
    p = _launch(tmp_path, "scenario:=arm", "duration:=20", "record:=true", f"bag:={bag}",
                "namespace:=/robot")
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    res = analyze_joints(bag, predict=False)
    assert res.topic == "/robot/joint_states"
    assert set(res.joints) == {"base", "shoulder", "elbow", "wrist"}
    for joint, r in res.joints.items():
        assert r.samples == 4001, joint
        assert r.compared > 0 and r.equal, (joint, r.mismatches[:5])
        assert r.online["level"] == (1 if joint == "elbow" else 0), (joint, r.online)  # WARN/OK


def test_a_textbook_scenario_is_refused(tmp_path: Path) -> None:
    p = _launch(tmp_path, "scenario:=textbook-saturation", "duration:=1")
    assert p.returncode != 0
    assert "textbook describing-function case" in p.stderr + p.stdout


def test_ctrl_c_twice_on_the_launch_ends_every_node_cleanly_and_the_bag_is_complete(
        tmp_path: Path) -> None:
    # A terminal's Ctrl-C reaches the whole group and launch forwards it: each node gets SIGINT
    # twice. Wait until the recorder has written samples, then do the same.
    bag = tmp_path / "bag"
    with DomainLease() as lease:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id),
                   ROS_LOG_DIR=str(tmp_path / "roslog"))
        p = subprocess.Popen([TOOLS, "-c", RUNNER, str(LAUNCH_FILE), "scenario:=paper",
                              "record:=true", f"bag:={bag}"], env=env, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True)
        try:
            deadline = time.monotonic() + 120
            while sum(f.stat().st_size for f in bag.glob("*.mcap")) < 200_000:
                assert time.monotonic() < deadline and p.poll() is None, "no recording"
                time.sleep(0.2)
            os.killpg(p.pid, signal.SIGINT)
            time.sleep(0.05)
            os.killpg(p.pid, signal.SIGINT)
            out, _ = p.communicate(timeout=120)
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    assert p.returncode == 0, out[-3000:]
    assert "Traceback" not in out and "process has died" not in out, out[-3000:]
    result = analyze_bag(bag, topic="/joint_states", predict=False)
    assert result.samples > 0 and result.equal, result.mismatches[:5]
