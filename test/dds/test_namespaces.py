"""DDS: the shipped parameter files configure nodes in any namespace (wildcard node keys)."""

from __future__ import annotations

import pytest
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from lc_monitor.scenario import config_dir, load_scenario

pytestmark = pytest.mark.dds


def _get(dds, client: AsyncParameterClient, names: list[str]) -> list:
    fut = client.get_parameters(names)
    assert dds.spin_until(fut.done, 30.0), "get_parameters timed out"
    return [parameter_value_to_python(v) for v in fut.result().values]


@pytest.mark.parametrize("namespace", ["/arm1", "/robots/left"])
def test_namespaced_nodes_read_their_sections_of_a_shipped_file(dds, namespace):
    # `ros2 run ... --ros-args -r __ns:=/arm1 --params-file config/canudas1995.yaml`: with a
    # plain `pid:` key the node would start with p = i = d = 0 and no warning.
    path = config_dir() / "canudas1995.yaml"
    sc = load_scenario(str(path))
    ns = ("-r", f"__ns:={namespace}")
    dds.start("plant", "friction_plant", "plant", path, extra=ns)
    dds.start("pid", "lc_pid", "pid", path, extra=ns)
    obs = dds.node("observer")
    plant = AsyncParameterClient(obs, f"{namespace}/plant")
    pid = AsyncParameterClient(obs, f"{namespace}/pid")
    assert dds.spin_until(lambda: plant.services_are_ready() and pid.services_are_ready(),
                          60.0), dds.logs()
    assert _get(dds, pid, ["p", "i", "d", "setpoint"]) == [
        sc.gains.p, sc.gains.i, sc.gains.d, sc.setpoint]
    assert _get(dds, plant, ["mass", "friction.model", "friction.sigma0"]) == [
        sc.mass, sc.friction_model, sc.friction_params["sigma0"]]


def _exit_line(dds, proc) -> str:
    """The process's exit status and its output, once it has exited (60 s at most)."""
    proc.popen.wait(timeout=60.0)
    return dds.log_of(proc)


@pytest.mark.parametrize(("keys", "ns", "missing"), [
    # a pid file lacking p: the node must not start with p = 0
    ({"/**/pid": {"i": 4.0, "d": 6.0, "setpoint": 1.0}}, None, "p"),
    # a file keyed for another node name (/pid matches only /pid, not /arm1/pid): nothing given
    ({"/pid": {"p": 3.0, "i": 4.0, "d": 6.0, "setpoint": 1.0}}, "/arm1", "p, i, d, setpoint"),
    # a joint without its own i and no shared one
    ({"/**/pid": {"joints": ["a", "b"], "d": 1.0, "a": {"p": 1.0, "i": 1.0, "setpoint": 0.0},
                  "b": {"p": 1.0, "setpoint": 0.0}}}, None, "b.i"),
])
def test_a_pid_without_its_required_parameters_refuses_to_start(dds, keys, ns, missing):
    import yaml

    path = dds.tmp / "pid.yaml"
    path.write_text(yaml.safe_dump({k: {"ros__parameters": v} for k, v in keys.items()}))
    extra = ("-r", f"__ns:={ns}") if ns else ()
    pid = dds.start("pid", "lc_pid", "pid", path, extra=extra)
    text = _exit_line(dds, pid)
    assert pid.returncode() == 2, text
    lines = [t for t in text.splitlines() if "missing required parameters" in t]
    assert len(lines) == 1 and f"parameters {missing} (" in lines[0], text
    assert f"{ns or ''}/pid" in lines[0] and "Traceback" not in text, text


def test_a_plant_without_mass_or_friction_model_refuses_to_start(dds):
    path = dds.params({"plant": {"friction": {"model": "coulomb"}}})
    plant = dds.start("plant", "friction_plant", "plant", path)
    text = _exit_line(dds, plant)
    assert plant.returncode() == 2 and "missing required parameters mass (" in text, text
    path = dds.params({"plant": {"joints": ["a", "b"], "mass": 1.0,
                                 "a": {"friction": {"model": "coulomb"}}}}, "arm.yaml")
    plant = dds.start("plant2", "friction_plant", "plant", path)
    text = _exit_line(dds, plant)
    assert plant.returncode() == 2 and "parameters b.friction.model (" in text, text
    assert "Traceback" not in text
    # a hand-written file with an integer where a double is declared: one line, no traceback
    path = dds.params({"plant": {"mass": 1, "friction": {"model": "coulomb"}}}, "int.yaml")
    plant = dds.start("plant3", "friction_plant", "plant", path)
    text = _exit_line(dds, plant)
    assert plant.returncode() == 2 and "plant: error:" in text and "'mass'" in text, text
    assert "Traceback" not in text


def test_two_lockstep_plants_in_one_domain_do_not_both_publish_clock(dds):
    """Two loops under /arm1 and /arm2 in one domain: both would publish /clock.

    The rule: a lock-step plant that sees another /clock writer stops with one line naming it
    and exits 2. Which one sees the other first is a matter of discovery; at least one must
    refuse, and the two never keep stepping side by side.
    """
    path = dds.params({"plant": {"mass": 1.0, "friction": {"model": "coulomb"},
                                 "wait_for_subscribers": 0, "lockstep_timeout": 0.01,
                                 "command_timeout": 0.0}})
    plants = {ns: dds.start(f"plant{ns.replace('/', '_')}", "friction_plant", "plant", path,
                            extra=("-r", f"__ns:={ns}")) for ns in ("/arm1", "/arm2")}
    assert dds.spin_until(lambda: any(not p.alive() for p in plants.values()), 60.0), \
        dds.logs()
    dds.spin_for(2.0)  # the survivor, if any, has seen the other's /clock or never will
    stopped = {ns: p for ns, p in plants.items() if not p.alive()}
    for ns, p in stopped.items():
        other = "/arm2/plant" if ns == "/arm1" else "/arm1/plant"
        text = dds.log_of(p)
        assert p.returncode() == 2, text
        assert f"another node publishes /clock in this ROS domain ({other})" in text, text
        assert "Traceback" not in text, text
    assert stopped, dds.logs()
