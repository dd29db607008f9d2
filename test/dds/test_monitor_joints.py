"""DDS: one monitor node watches a 6-joint arm that is not ours (issue 13's acceptance test).

A stand-in robot (``arm_source.py``, its own process under ``/arm1``) publishes one
``joint_states`` at 200 Hz with wall-clock stamps, no ``/clock``, no plant or pid node of ours:
``elbow_joint`` hunts (the steady-state stick-slip cycle of our simulator on the shipped
``canudas1995`` scenario, time-scaled so its 24.4 s period becomes ~1.5 s), two joints stand
still, three follow smooth commanded sinusoids, and its URDF (``robot_description``) says every
joint is revolute. The monitor watches six joints, one of them misspelled (``wrist3_joint``).

In one monitor node: STALE before anything is published, then WARN for the hunting joint only
(in rad, its period the simulator's), OK for the still and the smoothly moving joints, ERROR
naming the misspelled joint with the suggestion; when the robot stops, STALE with the last
values kept.

On a branch without the hunting-vs-commanded-motion classifier (issue 13 item 6), the smooth
joints are WARN: that assertion is the last one of the test and is expected to fail there.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64

from lc_monitor.measure import measure_limit_cycle
from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import simulate

pytestmark = pytest.mark.dds

HERE = Path(__file__).resolve().parent
NS = "/arm1"
TIME_SCALE = 16.0  # canudas1995 hunts at ~24.4 s: 1/16 of it is ~1.5 s
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint", "wrist_3_joint")
HUNTING = "elbow_joint"
STILL = ("shoulder_pan_joint", "wrist_2_joint")
SMOOTH = {"shoulder_lift_joint": 1.3, "wrist_1_joint": 1.7}  # joint -> period [s] (arm_source)
MISSPELLED, MEANT = "wrist3_joint", "wrist_3_joint"
WATCHED = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
           "wrist_2_joint", MISSPELLED)
OK, WARN, ERROR, STALE = 0, 1, 2, 3


def hunting_cycle(path: Path) -> float:
    """Save one steady-state period of canudas1995's simulated hunting, time-scaled; return
    its period as the batch measurement of the simulated run says (time-scaled)."""
    sc = load_scenario("canudas1995")
    run = simulate(sc, 200.0)
    period = measure_limit_cycle(run.t, run.x).period
    sel = run.t >= run.t[-1] - period
    tau = (run.t[sel] - (run.t[-1] - period)) / TIME_SCALE
    np.savez(path, tau=tau, x=run.x[sel], v=run.v[sel] * TIME_SCALE,
             period=period / TIME_SCALE)
    return period / TIME_SCALE


def _level(st) -> int:
    return st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")


def test_one_monitor_six_joints_levels_units_and_stale(dds):
    period = hunting_cycle(dds.tmp / "hunting.npz")
    params = dds.params({"monitor": {"joints": list(WATCHED), "stale_timeout": 1.0,
                                     "predict": False}})
    latest: dict[str, dict] = {}  # joint -> last status seen
    first_sample_wall: dict[str, float] = {}
    obs = dds.node("observer")
    prefix = f"{NS}/monitor: "

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if not st.name.startswith(prefix):
                continue
            joint = st.name[len(prefix):]
            values = {kv.key: kv.value for kv in st.values}
            latest[joint] = {"level": _level(st), "message": st.message,
                             "hardware_id": st.hardware_id, "values": values}
            if values.get("samples", "0") != "0":
                first_sample_wall.setdefault(joint, time.monotonic())

    cycle_flag: list[float] = []
    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    obs.create_subscription(Float64, f"{NS}/monitor/{HUNTING}/cycle_detected",
                            lambda m: cycle_flag.append(m.data), 100)
    dds.start("monitor", "lc_monitor", "monitor", params, extra=("-r", f"__ns:={NS}"))

    # Nothing published yet: STALE for every watched joint, not OK "no limit cycle".
    assert dds.spin_until(lambda: set(WATCHED) <= set(latest), 90.0), dds.logs()
    for j in WATCHED:
        st = latest[j]
        assert st["level"] == STALE and "no sample yet" in st["message"], (j, st)
        assert "no publisher" in st["message"] and st["hardware_id"] == j, (j, st)

    arm = dds.group.start_python("arm_source", [str(HERE / "arm_source.py"),
                                               str(dds.tmp / "hunting.npz"),
                                               "--ros-args", "-r", f"__ns:={NS}"])

    def settled() -> bool:
        # the hunting joint warns, and every smooth joint has moved for 6 of its periods
        if latest.get(HUNTING, {}).get("level") != WARN:
            return False
        now = time.monotonic()
        return all(j in first_sample_wall and now - first_sample_wall[j] > 6 * per
                   for j, per in SMOOTH.items())

    assert dds.spin_until(settled, 120.0), f"{latest}\n{dds.logs()}"
    snapshot = {j: dict(st) for j, st in latest.items()}

    hunt = snapshot[HUNTING]
    assert "limit cycle" in hunt["message"] and " rad" in hunt["message"], hunt
    assert hunt["values"]["joint_type"] == "revolute"
    assert float(hunt["values"]["measured_period"]) == pytest.approx(period, rel=0.05)
    assert dds.spin_until(lambda: 1.0 in cycle_flag, 30.0), cycle_flag[-5:]
    for j in STILL:
        assert snapshot[j]["level"] == OK, (j, snapshot[j])
        assert int(snapshot[j]["values"]["samples"]) > 0
    miss = snapshot[MISSPELLED]
    assert miss["level"] == ERROR, miss
    assert f"joint '{MISSPELLED}' not in" in miss["message"], miss
    assert f"did you mean '{MEANT}'" in miss["message"], miss
    for j in JOINTS:
        if j != MEANT:
            assert j in miss["message"], (j, miss)  # the joints present are listed

    # The robot stops: STALE, the last measured values kept.
    dds.group.stop_one(arm)
    data_joints = [j for j in WATCHED if j != MISSPELLED]

    def stale() -> bool:
        return all(latest[j]["level"] == STALE and "no sample for" in latest[j]["message"]
                   for j in data_joints)

    assert dds.spin_until(stale, 60.0), f"{latest}\n{dds.logs()}"
    last = latest[HUNTING]["values"]
    assert int(last["samples"]) >= int(hunt["values"]["samples"])
    assert math.isfinite(float(last["measured_period"]))
    assert latest[MISSPELLED]["level"] in (STALE, ERROR)
    assert "Traceback" not in dds.logs()

    # Last, because it needs the hunting-vs-commanded-motion classifier (issue 13 item 6):
    # smoothly commanded periodic motion is not hunting.
    for j in SMOOTH:
        assert snapshot[j]["level"] == OK, (j, snapshot[j])


def test_monitor_parameters_checked_live_and_joints_followed(dds):
    """Bad stale_timeout / joint_types sets are rejected with the reason (the node keeps its
    values); a live ``joints`` set changes the statuses; watching every joint before any
    message is one STALE status."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    params = dds.params({"monitor": {"joints": [], "predict": False,
                                     "hardware_id": "arm-7/{joint}"}})
    names: list[list[str]] = []
    hw: list[list[str]] = []
    obs = dds.node("observer")

    def on_diag(msg: DiagnosticArray) -> None:
        names.append([st.name for st in msg.status])
        hw.append([st.hardware_id for st in msg.status])

    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    dds.start("monitor", "lc_monitor", "monitor", params)
    assert dds.spin_until(lambda: bool(names), 90.0), dds.logs()
    assert names[-1] == ["/monitor: (all joints)"]
    client = AsyncParameterClient(obs, "monitor")
    assert dds.spin_until(client.services_are_ready, 60.0)
    for change, word in (([Parameter("stale_timeout", value=0.0)], "stale_timeout"),
                         ([Parameter("stale_timeout", value=float("nan"))], "stale_timeout"),
                         ([Parameter("joint_types", value=["elbow=fixed"])], "fixed"),
                         ([Parameter("joint_types", value=["elbow"])], "JOINT=TYPE")):
        fut = client.set_parameters(change)
        assert dds.spin_until(fut.done, 30.0)
        (res,) = fut.result().results
        assert not res.successful and word in res.reason, res.reason
    fut = client.set_parameters([Parameter("joints", value=["a", "b"])])
    assert dds.spin_until(fut.done, 30.0) and fut.result().results[0].successful
    assert dds.spin_until(lambda: names[-1] == ["/monitor: a", "/monitor: b"], 30.0), names[-3:]
    assert hw[-1] == ["arm-7/a", "arm-7/b"]
    assert "Traceback" not in dds.logs()


REF_EXPECTED = {  # joint -> (level, the start of the hunting reason), by the reference
    "lift": (OK, "follows the reference"),
    "elbow": (WARN, "oscillation around a constant reference"),
    "wrist": (OK, "follows the reference"),
    "roll": (WARN, "oscillation around a constant reference"),
}


def test_reference_topic_decides_hunting_or_commanded(dds):
    """Through the node with real topics (issue 13 item 6, the reference half): a stand-in
    publishes four joints and their references (``reference_source.py``). A smooth sinusoid
    that follows its moving reference is OK and a stick-slip wave around a constant one WARNs;
    so are the two cases the shape alone gets wrong: a dwelling wave that its reference
    commands (OK) and a smooth oscillation around a constant reference (WARN). One monitor
    takes the JointState reference by name; a second one takes the Float64 kind (our PID's
    ``reference``) for its one joint."""
    params = dds.params({
        "monitor": {"joints": list(REF_EXPECTED), "predict": False,
                    "reference_topic": "reference_states"},
        "monitor_f": {"joints": ["roll"], "predict": False, "reference_topic": "setpoint",
                      "reference_type": "float64"}})
    latest: dict[str, dict] = {}
    obs = dds.node("observer")

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            latest[st.name] = {"level": _level(st), "message": st.message,
                               "values": {kv.key: kv.value for kv in st.values}}

    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    dds.start("monitor", "lc_monitor", "monitor", params)
    dds.start("monitor_f", "lc_monitor", "monitor", params, extra=("-r", "__node:=monitor_f"))
    dds.group.start_python("reference_source", [str(HERE / "reference_source.py"),
                                                "--subscribers", "1"])

    def verdicts() -> dict[str, tuple[int, str]]:
        out = {}
        for name, st in latest.items():
            reason = st["values"].get("hunting_reason", "")
            out[name] = (st["level"], next((w for _, w in REF_EXPECTED.values()
                                            if reason.startswith(w)), reason))
        return out

    want = {f"/monitor: {j}": exp for j, exp in REF_EXPECTED.items()}
    want["/monitor_f: roll"] = REF_EXPECTED["roll"]

    def settled() -> bool:
        got = verdicts()
        return all(got.get(name) == exp for name, exp in want.items())

    assert dds.spin_until(settled, 120.0), f"{verdicts()}\n{dds.logs()}"
    for name in want:
        st = latest[name]
        assert st["values"]["detected"] == "true", (name, st)
        assert float(st["values"]["hunting_reference_motion"]) >= 0.0, (name, st)
        if st["level"] == WARN:
            assert st["message"].startswith("limit cycle: "), (name, st)
        else:
            assert st["message"].startswith("periodic motion, not hunting (follows the "
                                            "reference"), (name, st)
    log = dds.logs()
    assert "reference: /reference_states (sensor_msgs/JointState)" in log, log
    assert "reference: /setpoint (std_msgs/Float64) of joint roll" in log, log
    assert "Traceback" not in log
