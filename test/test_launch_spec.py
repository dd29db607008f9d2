"""What the launch file starts (lc_monitor.app.launch_spec), checked without a ROS install.

The launch file turns these specs into launch_ros actions one to one; it is executed with the real
``launch``/``launch_ros`` by test/dds/test_launch_real.py where they are installed.
"""

from __future__ import annotations

import pytest
import yaml

from lc_monitor.app.launch_spec import loop_node_specs
from lc_monitor.scenario import available_scenarios, config_dir, load_scenario, load_scenario_file

LOOPS = [n for n in available_scenarios()
         if load_scenario_file(n).first.linear_plant is None]


def test_there_are_loops_and_textbook_cases() -> None:
    assert {"paper", "paper-lugre", "canudas1995", "coulomb-pid", "arm"} <= set(LOOPS)
    assert "textbook-saturation" not in LOOPS


@pytest.mark.parametrize("name", LOOPS)
@pytest.mark.parametrize("record", [False, True])
def test_every_loop_scenario_starts_its_nodes_with_its_own_parameters(name: str,
                                                                       record: bool) -> None:
    path = config_dir() / f"{name}.yaml"
    specs = {s.name: s for s in loop_node_specs(path, duration=20.0, record=record, bag="b")}
    assert set(specs) == {"plant", "pid", "monitor"} | ({"recorder"} if record else set())
    raw = yaml.safe_load(path.read_text())
    for node in ("plant", "pid", "monitor"):
        for key, value in raw[f"/**/{node}"]["ros__parameters"].items():
            if value == []:  # left out: launch_ros cannot type it; the node's default is []
                assert key not in specs[node].parameters, (node, key)
                continue
            assert specs[node].parameters[key] == value, (node, key)
    plant = specs["plant"].parameters
    # the plant starts once every other node subscribes to joint_states
    assert plant["wait_for_subscribers"] == len(specs) - 1
    assert plant["end_time"] == 20.0 and plant["clock_mode"] == "lockstep"
    assert not plant["use_sim_time"]
    assert all(specs[n].parameters["use_sim_time"] for n in specs if n != "plant")


def test_the_recorder_stores_the_scenario_it_was_started_with() -> None:
    path = config_dir() / "paper-lugre.yaml"
    rec = {s.name: s for s in loop_node_specs(path, record=True, bag="bags/x")}["recorder"]
    assert rec.parameters["output"] == "bags/x"
    stored = load_scenario(str(path)).to_yaml()
    assert rec.parameters["scenario_yaml"] == stored
    again = yaml.safe_load(stored)
    assert again["/**/plant"]["ros__parameters"]["friction"]["model"] == "lugre"


def test_duration_zero_runs_until_stopped() -> None:
    specs = loop_node_specs(config_dir() / "paper.yaml")
    assert specs[0].parameters["end_time"] == 0.0


@pytest.mark.parametrize("duration", [-1.0, float("nan"), float("inf")])
def test_bad_duration_is_refused(duration: float) -> None:
    with pytest.raises(ValueError, match="duration"):
        loop_node_specs(config_dir() / "paper.yaml", duration=duration)


def test_a_textbook_case_is_refused_with_a_reason() -> None:
    with pytest.raises(ValueError, match="textbook describing-function case"):
        loop_node_specs(config_dir() / "textbook-saturation.yaml")


def test_a_multi_joint_scenario_starts_one_plant_and_one_pid_for_every_joint() -> None:
    path = config_dir() / "arm.yaml"
    specs = {s.name: s for s in loop_node_specs(path, duration=5.0, record=True, bag="b")}
    joints = load_scenario_file(str(path)).joints
    assert len(joints) >= 3
    for node in ("plant", "pid"):
        params = specs[node].parameters
        assert params["joints"] == list(joints)
        assert all(isinstance(params[j], dict) for j in joints)  # each joint's own keys
    # the recorder stores the whole file (every joint), not one joint's loop
    stored = yaml.safe_load(specs["recorder"].parameters["scenario_yaml"])
    assert stored["/**/plant"]["ros__parameters"]["joints"] == list(joints)


def test_a_scenario_the_nodes_would_refuse_is_refused_naming_what_is_missing(tmp_path) -> None:
    text = (config_dir() / "arm.yaml").read_text().replace(
        "elbow: {p: 60.0, i: 800.0, d: 12.0, setpoint: 0.5}", "elbow: {p: 60.0, d: 12.0}")
    path = tmp_path / "arm-no-elbow-i.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"lacks pid\.elbow\.i, pid\.elbow\.setpoint"):
        loop_node_specs(path)
