"""DDS: the monitor fetches the loop's parameters and re-predicts after a live gain change; our
single-joint plant and pid describe their joint only."""

from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from lc_monitor.app.launcher import node_sections
from lc_monitor.scenario import load_scenario

pytestmark = pytest.mark.dds

PRED_KEYS = ("predicted_state", "predicted_amplitude", "predicted_omega",
             "predicted_closest_amplitude", "predicted_closest_omega",
             "predicted_closest_residual")


def test_live_p_change_changes_published_prediction(dds):
    # coulomb-pid: a rate-independent friction law, the cheapest DF table to build; its DF
    # finds no crossing, so the prediction is the closest approach of G and -1/N, which moves
    # with p (G = PID * plant changes, the friction's table is re-used).
    sc = load_scenario("coulomb-pid")
    sections = node_sections(sc.sections, duration=None, subscribers=2)
    sections["plant"]["lockstep_timeout"] = 0.05
    # a second joint the single-joint plant and pid do not describe
    sections["monitor"]["joints"] = ["joint1", "joint2"]
    params = dds.params(sections)
    statuses: list[dict[str, str]] = []
    other: list[tuple[int, dict[str, str]]] = []
    obs = dds.node("observer")

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if st.name == "/monitor: joint1":
                statuses.append(values)
            elif st.name == "/monitor: joint2":
                other.append((int.from_bytes(st.level, "little"), values))

    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    dds.start("monitor", "lc_monitor", "monitor", params)
    dds.start("pid", "lc_pid", "pid", params)
    dds.start("plant", "friction_plant", "plant", params)

    def ready() -> bool:
        return bool(statuses) and statuses[-1].get("predicted_state") not in (
            None, "pending", "no_model")

    assert dds.spin_until(ready, 150.0), f"no prediction\n{dds.logs()}"
    before = {k: statuses[-1][k] for k in PRED_KEYS}
    assert before["predicted_state"] in ("ok", "none"), before
    pid = AsyncParameterClient(obs, "pid")
    assert dds.spin_until(pid.services_are_ready, 60.0), dds.logs()
    t_set = time.monotonic()
    fut = pid.set_parameters([Parameter("p", value=12.0)])
    assert dds.spin_until(fut.done, 30.0) and fut.result().results[0].successful

    def changed() -> bool:
        cur = statuses[-1]
        return any(cur.get(k) != before[k] for k in PRED_KEYS[1:]) \
            and cur.get("predicted_state") not in ("pending", "no_model")

    assert dds.spin_until(changed, 60.0), f"prediction unchanged: {before}\n{dds.logs()}"
    # reported, not asserted (speed lives in benchmarks): gain change -> new prediction published
    print(f"\nnew prediction published {time.monotonic() - t_set:.3f} s after the p change")
    # the log says which model each joint uses, the new gain included
    log = dds.logs()
    assert "prediction: joint1: mass 1 kg + coulomb friction from /plant; gains p=12," in log, log
    level, values = other[-1]
    assert level == 2 and values["samples"] == "0"  # ERROR: not in joint_states
    # joint2: our single-joint nodes describe joint1 only; said, not "pending" for ever
    assert values["predicted_state"] == "no_model", values
    assert values["predicted_reason"].startswith("no model for joint2 ("), values
    assert "prediction: no model for joint2 (" in log
