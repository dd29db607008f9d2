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
