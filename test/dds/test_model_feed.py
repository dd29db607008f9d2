"""DDS: ModelFeed reads stand-ins of ros2_control controllers and follows a live gain change.

The stand-ins run in a process of their own (as controllers run inside the controller manager),
declaring the parameters the real ones declare (ros2_controllers jazzy:
joint_trajectory_controller_parameters.yaml, pid_controller.yaml, and ``update_rate`` from
controller_interface_base.cpp): names, types, read-only flags and defaults.
"""

from __future__ import annotations

import math
import textwrap
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from lc_monitor.monitor.core import predict_sections
from lc_monitor.monitor.joint_models import ModelBook, read_model_file, resolve_node_name
from lc_monitor.monitor.model_feed import ModelFeed
from lc_monitor.predict import predict_cycles
from lc_monitor.scenario import load_scenario

pytestmark = pytest.mark.dds

STAND_INS = '''
import math, sys
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

RO = ParameterDescriptor(read_only=True)

def gains(node, dof, extra):
    for key, val in {"p": 0.0, "i": 0.0, "d": 0.0, "u_clamp_max": math.inf,
                     "u_clamp_min": -math.inf, "i_clamp_max": math.inf,
                     "i_clamp_min": -math.inf, "tracking_time_constant": 0.0, **extra}.items():
        node.declare_parameter(f"gains.{dof}.{key}", val)
    node.declare_parameter(f"gains.{dof}.antiwindup_strategy", "legacy", RO)

rclpy.init()
jtc = Node("joint_trajectory_controller")
jtc.declare_parameter("update_rate", 500)
jtc.declare_parameter("joints", ["shoulder", "elbow"], RO)
jtc.declare_parameter("command_joints", Parameter.Type.STRING_ARRAY, RO)  # [] by default
jtc.declare_parameter("command_interfaces", ["effort"], RO)
jtc.declare_parameter("state_interfaces", ["position", "velocity"], RO)
jtc.declare_parameter("open_loop_control", False, RO)
jtc.declare_parameter("constraints.goal_time", 0.0)
for j, (p, i, d) in {"shoulder": (80.0, 5.0, 6.0), "elbow": (30.0, 20.0, 4.0)}.items():
    gains(jtc, j, {"p": p, "i": i, "d": d, "i_clamp": math.inf, "ff_velocity_scale": 0.0,
                   "error_deadband": 0.0})
pidc = Node("pid_controller")
pidc.declare_parameter("update_rate", 1000)
pidc.declare_parameter("dof_names", ["wrist"], RO)
pidc.declare_parameter("command_interface", "effort", RO)
pidc.declare_parameter("reference_and_state_interfaces", ["position", "velocity"], RO)
pidc.declare_parameter("enable_feedforward", False)
gains(pidc, "wrist", {"p": 7.0, "i": 2.0, "d": 0.5, "error_deadband": 1e-16,
                      "feedforward_gain": 0.0, "antiwindup": False})
executor = SingleThreadedExecutor()
executor.add_node(jtc)
executor.add_node(pidc)
print("stand-ins up", flush=True)
try:
    executor.spin()
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    rclpy.try_shutdown()
'''

MODEL_FILE = """\
/**/plant:
  ros__parameters:
    joints: [shoulder, elbow, wrist]
    joint_type: revolute
    friction: {model: stribeck, F_c: 1.0, F_s: 1.8}
    shoulder: {mass: 2.0}
    elbow: {mass: 0.5}
    wrist: {mass: 0.1, friction: {model: coulomb, F_c: 0.2}}
"""


def test_feed_reads_controller_stand_ins_and_follows_a_live_gain_change(dds):
    script = dds.tmp / "stand_ins.py"
    script.write_text(STAND_INS)
    model_path = dds.tmp / "arm_model.yaml"
    model_path.write_text(MODEL_FILE)
    proc = dds.group.start_python("stand_ins", [str(script)])

    monitor = dds.node("monitor")
    ns = monitor.get_namespace()
    book = ModelBook(model_file=read_model_file(model_path),
                     controllers=[resolve_node_name(n, ns)
                                  for n in ("joint_trajectory_controller", "/pid_controller")])
    feed = ModelFeed(monitor, book)
    changed: set[str] = set()

    def models_from(want: dict[str, str]) -> bool:
        changed.update(feed.poll())
        return all(book.model(j).sources.get("gains") == src for j, src in want.items())

    want = {"shoulder": "/joint_trajectory_controller", "elbow": "/joint_trajectory_controller",
            "wrist": "/pid_controller"}
    t_start = time.monotonic()
    assert dds.spin_until(lambda: models_from(want), 60.0), (
        f"{[book.model(j).line for j in want]}\n"
        f"{[feed.state(n) for n in book.sources]}\n{dds.log_of(proc)}")
    t_read = time.monotonic() - t_start
    assert changed == set(want)
    elbow = book.model("elbow")
    assert elbow.sections["pid"]["p"] == 30.0 and elbow.sections["plant"]["control_period"] == 0.002
    assert book.model("wrist").sections["plant"]["control_period"] == 0.001
    assert book.model("wrist").sections["pid"]["p"] == 7.0

    # a live `ros2 param set /joint_trajectory_controller gains.elbow.p 45.0`, from another node
    cli = AsyncParameterClient(dds.node("cli"), "/joint_trajectory_controller")
    assert dds.spin_until(cli.services_are_ready, 60.0)
    t_set = time.monotonic()
    fut = cli.set_parameters([Parameter("gains.elbow.p", value=45.0)])
    assert dds.spin_until(fut.done, 60.0) and fut.result().results[0].successful
    changed.clear()
    assert dds.spin_until(
        lambda: models_from(want) and book.model("elbow").sections["pid"]["p"] == 45.0, 60.0), (
        book.model("elbow").line)
    # reported, not asserted (speed lives in benchmarks)
    print(f"\nmodels of 3 joints from 2 stand-ins {t_read:.3f} s after the feed was made; live p "
          f"change in the book {time.monotonic() - t_set:.3f} s after set_parameters")
    assert changed == {"elbow"}  # the other joints' models did not change
    assert feed.state("/joint_trajectory_controller") == "read"

    # the live model predicts what the same loop written as one scenario file predicts
    single = dds.tmp / "elbow.yaml"
    single.write_text(textwrap.dedent("""\
        /**/plant:
          ros__parameters:
            joint_name: elbow
            joint_type: revolute
            mass: 0.5
            control_period: 0.002
            friction: {model: stribeck, F_c: 1.0, F_s: 1.8}
        /**/pid:
          ros__parameters: {p: 45.0, i: 20.0, d: 4.0, setpoint: 0.0}
        """))
    online = predict_sections(book.model("elbow").sections)
    ss = predict_cycles(load_scenario(str(single)), inputs=("position",),
                        paper_eq23=False).stick_slip
    assert online.state == "ok" and ss is not None and ss.found
    assert (online.stick_slip_amplitude, online.stick_slip_period) == (ss.amplitude, ss.period)
    assert math.isfinite(online.amplitude)


def _level(st) -> int:
    return st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")


def _equivalent(tmp, p: float):
    """The elbow's loop written as one scenario file: what the model file and the JTC stand-in
    give it (inertia 0.5 kg m^2, Stribeck friction, p/20/4 at 500 Hz)."""
    single = tmp / f"elbow_p{p:g}.yaml"
    single.write_text(textwrap.dedent(f"""\
        /**/plant:
          ros__parameters:
            joint_name: elbow
            joint_type: revolute
            mass: 0.5
            control_period: 0.002
            friction: {{model: stribeck, F_c: 1.0, F_s: 1.8}}
        /**/pid:
          ros__parameters: {{p: {p}, i: 20.0, d: 4.0, setpoint: 0.0}}
        """))
    return load_scenario(str(single))


def test_monitor_node_predicts_from_the_model_file_and_controller_gains_live(dds):
    """The monitor node on a robot without our plant and pid (issue 13 item 7): the elbow's
    inertia and friction from a model file, its gains from a joint_trajectory_controller
    stand-in. Its published prediction is the one of the same loop written as one scenario
    file, and follows a live gain change; a joint nobody describes says "no model for", not
    "pending"; the log names each joint's model and the model file's joint the robot lacks; a
    bad model_file is refused with the reason, an empty one removes the file's models."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from lc_monitor.stickslip import stick_slip_cycle

    script = dds.tmp / "stand_ins.py"
    script.write_text(STAND_INS)
    model_path = dds.tmp / "arm_model.yaml"
    model_path.write_text(MODEL_FILE)
    dds.group.start_python("stand_ins", [str(script)])
    params = dds.params({"monitor": {
        "joints": [], "model_file": str(model_path), "plant_node": "", "controller_node": "",
        "controllers": ["joint_trajectory_controller", "/pid_controller"]}})
    statuses: dict[str, dict] = {}
    obs = dds.node("robot")

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            statuses[st.name] = {"level": _level(st), "message": st.message,
                                 "values": {kv.key: kv.value for kv in st.values}}

    obs.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    names = ["shoulder", "elbow", "wrist_joint", "gripper"]  # the file's "wrist" is not here
    pub = obs.create_publisher(JointState, "joint_states", 100)

    def publish() -> None:
        msg = JointState(name=names, position=[0.1, 0.2, 0.3, 0.0], velocity=[0.0] * 4,
                         effort=[0.0] * 4)
        msg.header.stamp = obs.get_clock().now().to_msg()
        pub.publish(msg)

    obs.create_timer(0.02, publish)
    mon = dds.start("monitor", "lc_monitor", "monitor", params)

    def elbow_amplitude(want: float) -> bool:
        v = statuses.get("/monitor: elbow", {}).get("values", {})
        return v.get("predicted_state") == "ok" and \
            float(v.get("predicted_stick_slip_amplitude", "nan")) == want

    ss30 = stick_slip_cycle(_equivalent(dds.tmp, 30.0))
    assert ss30.found
    assert dds.spin_until(lambda: elbow_amplitude(ss30.amplitude), 180.0), (
        f"{statuses.get('/monitor: elbow')}\n{dds.logs()}")
    elbow = statuses["/monitor: elbow"]
    assert float(elbow["values"]["predicted_stick_slip_period"]) == ss30.period
    assert elbow["values"]["joint_type"] == "revolute"  # the model file's units
    gripper = statuses["/monitor: gripper"]["values"]
    assert gripper["predicted_state"] == "no_model", gripper
    assert gripper["predicted_reason"].startswith(
        "no model for gripper (no model file entry; no controller gains: "), gripper
    assert "prediction: no model for gripper (" in statuses["/monitor: gripper"]["message"]
    log = dds.log_of(mon)
    assert ("prediction: elbow: inertia 0.5 kg·m² + stribeck friction from arm_model.yaml; "
            "gains p=30, i=20, d=4 from /joint_trajectory_controller; period 2 ms "
            "(/joint_trajectory_controller update_rate 500 Hz)") in log, log
    assert ("model file arm_model.yaml describes wrist, which is not in joint_states (joints "
            "there: shoulder, elbow, wrist_joint, gripper); did you mean wrist_joint?") in log, log

    # a live `ros2 param set /joint_trajectory_controller gains.elbow.p 45.0`
    cli = AsyncParameterClient(dds.node("cli"), "/joint_trajectory_controller")
    assert dds.spin_until(cli.services_are_ready, 60.0)
    fut = cli.set_parameters([Parameter("gains.elbow.p", value=45.0)])
    assert dds.spin_until(fut.done, 60.0) and fut.result().results[0].successful
    ss45 = stick_slip_cycle(_equivalent(dds.tmp, 45.0))
    assert ss45.found and ss45.amplitude != ss30.amplitude
    assert dds.spin_until(lambda: elbow_amplitude(ss45.amplitude), 120.0), (
        f"{statuses.get('/monitor: elbow')}\n{dds.log_of(mon)}")
    assert "gains p=45, i=20, d=4 from /joint_trajectory_controller" in dds.log_of(mon)

    # a live error_deadband reaches the model as its integrator dead band: the stick-slip map,
    # which has none, now declines to answer for this loop, naming it
    fut = cli.set_parameters([Parameter("gains.elbow.error_deadband", value=0.01)])
    assert dds.spin_until(fut.done, 60.0) and fut.result().results[0].successful

    def declined() -> bool:
        v = statuses.get("/monitor: elbow", {}).get("values", {})
        return "pid.integrator_dead_band" in v.get("predicted_stick_slip_reason", "")

    assert dds.spin_until(declined, 120.0), (
        f"{statuses.get('/monitor: elbow')}\n{dds.log_of(mon)}")
    assert "error_deadband=0.01" in dds.log_of(mon)

    # the monitor's own model parameters, live
    me = AsyncParameterClient(obs, "/monitor")
    assert dds.spin_until(me.services_are_ready, 60.0)
    for change, word in (
            (Parameter("model_file", value=str(dds.tmp / "missing.yaml")), "missing.yaml"),
            (Parameter("controllers", value=["jtc"]), "cannot change while running"),
            (Parameter("controllers", value=["1jtc"]), "node name")):
        fut = me.set_parameters([change])
        assert dds.spin_until(fut.done, 30.0)
        (res,) = fut.result().results
        assert not res.successful and word in res.reason, res.reason
    fut = me.set_parameters([Parameter("model_file", value="")])
    assert dds.spin_until(fut.done, 30.0) and fut.result().results[0].successful

    def elbow_without_model() -> bool:
        v = statuses.get("/monitor: elbow", {}).get("values", {})
        return v.get("predicted_state") == "no_model" \
            and v.get("predicted_reason", "").startswith("no model for elbow (no model file")

    assert dds.spin_until(elbow_without_model, 60.0), statuses.get("/monitor: elbow")
    assert "Traceback" not in dds.logs()
