"""ModelBook without DDS: model files, our nodes, ros2_control gains, precedence, changes."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest

from lc_monitor.monitor.core import predict_sections
from lc_monitor.monitor.joint_models import (
    DEFAULT_CONTROL_PERIOD,
    ModelBook,
    read_model_file,
    resolve_node_name,
)
from lc_monitor.params import flatten_params
from lc_monitor.predict import predict_cycles
from lc_monitor.scenario import load_scenario, scenario_from_sections

JTC = "/joint_trajectory_controller"
PIDC = "/pid_controller"

# A 3-joint arm: shared revolute + Stribeck friction, the elbow its own inertia and friction
# values, file gains for the shoulder only.
ARM = """\
/**/plant:
  ros__parameters:
    joints: [shoulder, elbow, wrist]
    joint_type: revolute
    control_period: 0.004
    friction: {model: stribeck, F_c: 1.0, F_s: 1.5}
    shoulder: {mass: 2.0}
    elbow:
      mass: 0.5
      friction: {F_s: 1.8}
    wrist:
      mass: 0.1
      friction: {model: coulomb, F_c: 0.2}
/**/pid:
  ros__parameters:
    joints: [shoulder, elbow, wrist]
    setpoint: 0.25
    shoulder: {p: 3.0, i: 4.0, d: 6.0}
/**/monitor:
  ros__parameters:
    joints: []
"""


def _write(tmp_path: Path, text: str, name: str = "arm_model.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _jtc(joints, interfaces=("effort",), rate=500, **gains) -> dict:
    """A joint_trajectory_controller's parameters as its services report them (jazzy names and
    defaults: joint_trajectory_controller_parameters.yaml)."""
    out = {"joints": list(joints), "command_joints": [], "command_interfaces": list(interfaces),
           "state_interfaces": ["position", "velocity"], "open_loop_control": False,
           "update_rate": rate, "constraints.goal_time": 0.0,
           "interpolation_method": "splines"}
    for j in joints:
        out.update({f"gains.{j}.p": 0.0, f"gains.{j}.i": 0.0, f"gains.{j}.d": 0.0,
                    f"gains.{j}.i_clamp": math.inf, f"gains.{j}.i_clamp_max": math.inf,
                    f"gains.{j}.i_clamp_min": -math.inf, f"gains.{j}.ff_velocity_scale": 0.0,
                    f"gains.{j}.u_clamp_max": math.inf, f"gains.{j}.u_clamp_min": -math.inf,
                    f"gains.{j}.antiwindup_strategy": "legacy",
                    f"gains.{j}.tracking_time_constant": 0.0,
                    f"gains.{j}.error_deadband": 0.0})
    for key, val in gains.items():
        joint, name = key.split("__")
        out[f"gains.{joint}.{name}"] = val
    return out


def _pidc(dofs, interface="effort", refs=("position", "velocity"), rate=1000, states=(),
          **gains) -> dict:
    """ros2_controllers' pid_controller parameters (jazzy pid_controller.yaml names)."""
    out = {"dof_names": list(dofs), "reference_and_state_dof_names": list(states),
           "command_interface": interface, "reference_and_state_interfaces": list(refs),
           "enable_feedforward": False, "update_rate": rate}
    for j in dofs:
        out.update({f"gains.{j}.p": 0.0, f"gains.{j}.i": 0.0, f"gains.{j}.d": 0.0,
                    f"gains.{j}.u_clamp_max": math.inf, f"gains.{j}.u_clamp_min": -math.inf,
                    f"gains.{j}.antiwindup": False, f"gains.{j}.i_clamp_max": math.inf,
                    f"gains.{j}.i_clamp_min": -math.inf,
                    f"gains.{j}.antiwindup_strategy": "legacy",
                    f"gains.{j}.tracking_time_constant": 0.0,
                    f"gains.{j}.error_deadband": 1e-16, f"gains.{j}.feedforward_gain": 0.0,
                    f"gains.{j}.angle_wraparound": False, f"gains.{j}.save_i_term": True})
    for key, val in gains.items():
        joint, name = key.split("__")
        out[f"gains.{joint}.{name}"] = val
    return out


def _own_plant(scenario: str) -> dict:
    """Our plant node's parameters: the scenario's plus node settings and other models' keys."""
    flat = flatten_params(load_scenario(scenario).sections["plant"]["ros__parameters"])
    return {**flat, "clock_mode": "lockstep", "use_sim_time": False, "wait_for_subscribers": 1,
            "friction.sigma0": 1e5, "friction.delta": 2.0, "qos_overrides./clock.depth": 10}


def _own_pid(scenario: str) -> dict:
    return {**flatten_params(load_scenario(scenario).sections["pid"]["ros__parameters"]),
            "joint_name": "joint1", "use_sim_time": False}


# ---------------------------------------------------------------------------- model files
def test_multi_joint_file_gives_each_joint_its_own_keys_over_the_shared_ones(tmp_path) -> None:
    mf = read_model_file(_write(tmp_path, ARM))
    assert mf.joints == ("shoulder", "elbow", "wrist") and mf.label == "arm_model.yaml"
    book = ModelBook(model_file=mf)
    sh = book.model("shoulder")
    assert sh.ok and sh.sources["mechanics"] == sh.sources["gains"] == "arm_model.yaml"
    # the values as written in the file, overlaid by hand
    assert sh.sections["plant"] == {"mass": 2.0, "joint_type": "revolute",
                                    "friction": {"model": "stribeck", "F_c": 1.0, "F_s": 1.5},
                                    "control_period": 0.004}
    assert sh.sections["pid"] == {"p": 3.0, "i": 4.0, "d": 6.0, "setpoint": 0.25}
    assert "shoulder: inertia 2 kg·m² + stribeck friction from arm_model.yaml" in sh.description
    assert "gains p=3, i=4, d=6 from arm_model.yaml" in sh.description
    elbow = book.model("elbow")
    assert not elbow.ok
    assert elbow.line == ("prediction: no model for elbow (no controller gains)")
    wrist_plant = read_model_file(_write(tmp_path, ARM)).entries["wrist"].mechanics
    assert wrist_plant["friction"] == {"model": "coulomb", "F_c": 0.2}  # replaced whole


def test_single_joint_file_describes_its_joint_name(tmp_path) -> None:
    path = _write(tmp_path, """\
        /**/plant:
          ros__parameters:
            joint_name: elbow_joint
            mass: 0.7
            friction: {model: coulomb, F_c: 2.0}
        """)
    mf = read_model_file(path)
    assert mf.joints == ("elbow_joint",)
    m = ModelBook(model_file=mf).model("elbow_joint")
    assert not m.ok and m.reason == "no controller gains"


@pytest.mark.parametrize(("text", "named"), [
    (ARM.replace("elbow:\n      mass: 0.5", "elbow:\n      maass: 0.5"), "plant.elbow.maass"),
    (ARM.replace("mass: 0.1", "joint_type: revolute"), "plant.mass is missing"),
    (ARM.replace("shoulder: {p: 3.0, i: 4.0, d: 6.0}", "shoulder: {p: 3.0, i: 4.0}"),
     "pid.d is missing"),
    (ARM.replace("F_c: 0.2", "F_c: -0.2"), "F_c"),
    (ARM.replace("mass: 2.0", "mass: -2.0"), "plant.mass"),
    (ARM.replace("joint_type: revolute", "joint_type: spherical"), "plant.joint_type"),
    (ARM.replace("    shoulder: {p: 3.0", "    joints: [shoulder, hand]\n    shoulder: {p: 3.0")
     .replace("    joints: [shoulder, elbow, wrist]\n    setpoint", "    setpoint"), "hand"),
    ("/**/plant:\n  ros__parameters: {mass: 1.0, friction: {model: coulomb}}\n",
     "plant.joint_name is missing"),
    ("/**/pid:\n  ros__parameters: {p: 1.0, i: 0.0, d: 0.0, joint_name: a}\n",
     "no plant section"),
    (ARM + "lcsim:\n  ros__parameters:\n    linear_plant: {num: [1.0], den: [1.0, 1.0]}\n",
     "lcsim.linear_plant"),
    ("plant: [1, 2\n", "not valid YAML"),
])
def test_bad_model_files_give_one_line_naming_the_key(tmp_path, text: str, named: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as err:
        read_model_file(path)
    msg = str(err.value)
    assert "\n" not in msg and named in msg and f"model file {path}" in msg, msg


def test_a_missing_model_file_is_named(tmp_path) -> None:
    with pytest.raises(ValueError, match=r"model file .*nope\.yaml"):
        read_model_file(tmp_path / "nope.yaml")


def test_model_file_joints_the_robot_does_not_have_are_reported_with_a_close_match(
        tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)))
    present = ["shoulder", "elbow_joint", "wrist"]
    (warning,) = book.unmatched(present)
    assert "describes elbow, which is not in joint_states" in warning
    assert "did you mean elbow_joint?" in warning
    assert book.model("shoulder").ok  # the others are unaffected
    assert book.unmatched(["shoulder", "elbow", "wrist", "extra"]) == []


# ---------------------------------------------------------------------------- controllers
def test_file_mechanics_plus_jtc_effort_gains_make_the_joints_model(tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[JTC])
    changed = book.on_parameters(JTC, _jtc(["elbow", "wrist"], rate=250, elbow__p=50.0,
                                           elbow__i=10.0, elbow__d=2.0))
    assert changed == {"elbow", "wrist"}
    m = book.model("elbow")
    assert m.ok
    assert m.sections["plant"] == {"mass": 0.5, "joint_type": "revolute",
                                   "friction": {"model": "stribeck", "F_c": 1.0, "F_s": 1.8},
                                   "control_period": 1 / 250}
    # JTC's effort PID: error = reference - state, d on the error velocity (= -v at a hold)
    assert m.sections["pid"] == {"p": 50.0, "i": 10.0, "d": 2.0, "antiwindup_strategy": "none",
                                 "derivative_on": "measurement", "u_clamp_min": -math.inf,
                                 "u_clamp_max": math.inf, "tracking_time_constant": 0.0,
                                 "setpoint": 0.25}
    assert m.sources == {"mechanics": "arm_model.yaml", "gains": JTC,
                         "control_period": f"{JTC} update_rate 250 Hz",
                         "setpoint": "arm_model.yaml"}
    assert m.description.startswith("elbow: inertia 0.5 kg·m² + stribeck friction from "
                                    "arm_model.yaml; gains p=50, i=10, d=2 from "
                                    "/joint_trajectory_controller; period 4 ms")
    assert any("legacy anti-windup" in n for n in m.notes)
    assert "\n" not in m.line and m.line.startswith("prediction: elbow: ")


def test_a_controllers_error_deadband_is_the_models_integrator_dead_band(tmp_path) -> None:
    # control_toolbox holds the integral where |e| <= error_deadband: our integrator dead band
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[JTC])
    book.on_parameters(JTC, _jtc(["elbow"], elbow__p=50.0, elbow__i=10.0, elbow__d=2.0,
                                 elbow__error_deadband=2e-3))
    m = book.model("elbow")
    assert m.ok and m.sections["pid"]["integrator_dead_band"] == 2e-3
    assert any("error_deadband=0.002" in n for n in m.notes)
    book.on_parameters(JTC, _jtc(["elbow"], elbow__p=50.0, elbow__i=10.0, elbow__d=2.0,
                                 elbow__error_deadband=1e-16))  # the default: none
    assert "integrator_dead_band" not in book.model("elbow").sections["pid"]


def test_predicted_cycle_from_file_and_controller_equals_the_equivalent_scenario_file(
        tmp_path) -> None:
    """The independent path: the same loop written by hand as one single-joint scenario file,
    loaded by load_scenario and predicted by predict_cycles."""
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[JTC])
    book.on_parameters(JTC, _jtc(["elbow"], rate=500, elbow__p=30.0, elbow__i=20.0,
                                 elbow__d=4.0))
    online = predict_sections(book.model("elbow").sections, "online")
    single = _write(tmp_path, """\
        /**/plant:
          ros__parameters:
            joint_name: elbow
            joint_type: revolute
            mass: 0.5
            control_period: 0.002
            friction: {model: stribeck, F_c: 1.0, F_s: 1.8}
        /**/pid:
          ros__parameters: {p: 30.0, i: 20.0, d: 4.0, setpoint: 0.25}
        """, "elbow.yaml")
    cycles = predict_cycles(load_scenario(str(single)), inputs=("position",), paper_eq23=False)
    assert online.state == "ok", online.reason
    assert cycles.stick_slip is not None and cycles.stick_slip.found
    assert (online.stick_slip_amplitude, online.stick_slip_period) == (
        cycles.stick_slip.amplitude, cycles.stick_slip.period)
    if cycles.orbit is not None and cycles.orbit.found:
        assert (online.amplitude, online.period) == (cycles.orbit.amplitude, cycles.orbit.period)
    else:
        assert online.method == "stick-slip-map"
        assert (online.amplitude, online.period) == (cycles.stick_slip.amplitude,
                                                     cycles.stick_slip.period)


def test_live_controller_gains_override_the_files_and_our_pid_nodes(tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[JTC],
                     pid_node="/pid")
    assert book.model("shoulder").sources["gains"] == "arm_model.yaml"
    book.on_parameters("/pid", {"joints": ["shoulder"], "shoulder.p": 7.0, "shoulder.i": 1.0,
                                "shoulder.d": 2.0, "setpoint": 0.5})
    m = book.model("shoulder")
    assert m.sources["gains"] == "/pid" and m.sections["pid"]["p"] == 7.0
    assert m.sections["pid"]["setpoint"] == 0.5 and m.sources["setpoint"] == "/pid"
    assert m.sections["plant"]["control_period"] == 0.004  # ours have no rate: the file's
    book.on_parameters(JTC, _jtc(["shoulder"], rate=100, shoulder__p=90.0, shoulder__i=5.0,
                                 shoulder__d=9.0))
    m = book.model("shoulder")
    assert m.sources["gains"] == JTC and (m.sections["pid"]["p"], m.sections["pid"]["d"]) == (
        90.0, 9.0)
    assert m.sections["plant"]["control_period"] == 0.01
    assert m.sources["setpoint"] == "arm_model.yaml"


def test_first_listed_controller_that_runs_a_force_loop_wins(tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)),
                     controllers=[JTC, PIDC])
    book.on_parameters(JTC, _jtc(["elbow"], interfaces=["position"]))
    book.on_parameters(PIDC, _pidc(["elbow"], elbow__p=11.0, elbow__i=1.0, elbow__d=1.5))
    m = book.model("elbow")
    assert m.ok and m.sources["gains"] == PIDC and m.sections["pid"]["p"] == 11.0
    assert m.sections["plant"]["control_period"] == 1e-3


@pytest.mark.parametrize(("params", "why"), [
    (_jtc(["elbow"], interfaces=["velocity"]), "its PID outputs a velocity, not an effort"),
    (_jtc(["elbow"], interfaces=["position"]), "no PID acts on elbow's effort"),
    (_jtc(["elbow"], interfaces=["position", "effort"]), "command_interfaces [position, effort]"),
    ({**_jtc(["elbow", "wrist"]), "command_joints": ["wrist"]}, "command_joints"),
    ({k: v for k, v in _jtc(["elbow"]).items() if k != "command_interfaces"},
     "has no command_interfaces"),
    (_jtc(["elbow"], elbow__i_clamp_max=2.0), "gains.elbow.i_clamp_max=2 is not modelled"),
    (_jtc(["elbow"], elbow__i_clamp=3.0), "gains.elbow.i_clamp=3 is not modelled"),
    (_jtc(["elbow"], elbow__error_deadband=-1e-3), "gains.elbow.error_deadband must be >= 0"),
    (_jtc(["elbow"], elbow__p=-1.0), "gains.elbow.p must be finite and >= 0"),
    (_jtc(["elbow"], elbow__d="x"), "gains.elbow.d must be a number"),
    ({"joints": ["elbow"], "interface_name": "effort"}, "forwards effort commands"),
    (_pidc(["elbow"], interface="velocity"), "writes elbow/velocity"),
    (_pidc(["elbow"], refs=["velocity"]), "not a position loop"),
    ({**_pidc(["elbow"], refs=["position"], elbow__feedforward_gain=2.0),
      "enable_feedforward": True}, "feedforward_gain=2"),
])
def test_controllers_whose_loop_is_not_ours_give_no_model_with_the_reason(
        tmp_path, params: dict, why: str) -> None:
    node = PIDC if "dof_names" in params else JTC
    # the file has gains for the shoulder only; give the elbow file gains too: they must not
    # be used when a listed controller says the robot runs another loop
    text = ARM.replace("shoulder: {p: 3.0, i: 4.0, d: 6.0}",
                       "shoulder: {p: 3.0, i: 4.0, d: 6.0}\n    elbow: {p: 1.0, i: 1.0, d: 1.0}")
    book = ModelBook(model_file=read_model_file(_write(tmp_path, text)), controllers=[node])
    assert book.model("elbow").sources["gains"] == "arm_model.yaml"
    assert book.on_parameters(node, params) >= {"elbow"}
    m = book.model("elbow")
    assert not m.ok and m.sections is None
    assert why in m.reason and node in m.reason, m.reason
    assert m.line == f"prediction: no model for elbow ({m.reason})" and "pending" not in m.line


def test_pid_controller_dofs_map_to_joints_and_its_derivative_follows_its_interfaces(
        tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[PIDC])
    book.on_parameters(PIDC, _pidc(["elbow_motor"], states=["elbow"], refs=["position"],
                                   elbow_motor__p=5.0, elbow_motor__i=2.0, elbow_motor__d=0.5,
                                   elbow_motor__antiwindup_strategy="back_calculation",
                                   elbow_motor__tracking_time_constant=0.3,
                                   elbow_motor__u_clamp_max=40.0, elbow_motor__u_clamp_min=-40.0))
    m = book.model("elbow")
    assert m.ok, m.reason
    assert m.sections["pid"] == {"p": 5.0, "i": 2.0, "d": 0.5,
                                 "antiwindup_strategy": "back_calculation",
                                 "derivative_on": "error", "u_clamp_min": -40.0,
                                 "u_clamp_max": 40.0, "tracking_time_constant": 0.3,
                                 "setpoint": 0.25}
    assert any("position differences" in n for n in m.notes)
    assert not any("legacy" in n for n in m.notes)
    sc = scenario_from_sections({k: {"ros__parameters": v} for k, v in m.sections.items()}, "x")
    assert (sc.gains.u_clamp_max, sc.gains.effective_tracking_time_constant) == (40.0, 0.3)


def test_an_integral_clamped_to_zero_is_no_integral_action(tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[JTC])
    book.on_parameters(JTC, _jtc(["elbow"], elbow__p=5.0, elbow__i=3.0, elbow__i_clamp=0.0))
    m = book.model("elbow")
    assert m.ok and m.sections["pid"]["i"] == 0.0 and any("i = 0" in n for n in m.notes)


# ---------------------------------------------------------------------------- our own nodes
def test_our_single_joint_nodes_give_the_scenario_they_run() -> None:
    book = ModelBook(plant_node="/plant", pid_node="/pid")
    book.on_parameters("/plant", _own_plant("paper"))
    assert book.on_parameters("/pid", _own_pid("paper")) == {"joint1"}
    m = book.model("joint1")
    built = scenario_from_sections({k: {"ros__parameters": v} for k, v in m.sections.items()},
                                   "x")
    ref = load_scenario("paper")
    for attr in ("friction_model", "mass", "control_period", "setpoint", "gains", "joint_type"):
        assert getattr(built, attr) == getattr(ref, attr), attr
    assert dict(built.friction_params) == dict(ref.friction_params)  # other models' keys gone
    assert m.sources["mechanics"] == "/plant" and m.sources["control_period"] == "/plant"


def test_our_plant_node_overrides_the_files_mechanics(tmp_path) -> None:
    text = ARM.replace("shoulder: {p: 3.0, i: 4.0, d: 6.0}",
                       "shoulder: {p: 3.0, i: 4.0, d: 6.0}\n    elbow: {p: 1.0, i: 1.0, d: 1.0}")
    book = ModelBook(model_file=read_model_file(_write(tmp_path, text)), plant_node="/plant")
    own = {"joints": ["shoulder", "elbow"], "joint_type": "revolute", "control_period": 0.005,
           "friction.model": "coulomb", "friction.F_c": 0.7, "friction.F_s": 9.0,
           "elbow.mass": 0.8, "shoulder.mass": 1.1, "joint_name": "joint1"}
    changed = book.on_parameters("/plant", own)
    assert changed == {"shoulder", "elbow"}
    m = book.model("elbow")
    assert m.sources["mechanics"] == "/plant" and m.sources["gains"] == "arm_model.yaml"
    assert m.sections["plant"] == {"mass": 0.8, "joint_type": "revolute",
                                   "friction": {"model": "coulomb", "F_c": 0.7},
                                   "control_period": 0.005}
    assert book.model("wrist").sources["mechanics"] == "arm_model.yaml"


# ---------------------------------------------------------------------------- changes
def test_parameter_events_report_the_joints_whose_model_changed(tmp_path) -> None:
    book = ModelBook(model_file=read_model_file(_write(tmp_path, ARM)), controllers=[JTC])
    book.watch(["shoulder", "elbow", "wrist", "gripper"])
    assert "not reached yet" in book.model("gripper").reason
    assert book.on_parameters(JTC, _jtc(["elbow", "wrist"], elbow__p=1.0, elbow__i=1.0,
                                         elbow__d=1.0)) == {"elbow", "wrist", "gripper"}
    assert book.model("gripper").reason == ("no model file entry; no controller gains: "
                                            f"{JTC} does not list gripper")
    assert book.on_parameters(JTC, {"gains.elbow.p": 2.0}) == {"elbow"}
    assert book.model("elbow").sections["pid"]["p"] == 2.0
    assert book.on_parameters(JTC, {"gains.elbow.p": 2.0}) == frozenset()     # same value
    assert book.on_parameters(JTC, {"constraints.goal_time": 3.0}) == frozenset()  # not a gain
    assert book.on_parameters("/other", {"gains.elbow.p": 9.0}) == frozenset()  # not a source
    assert book.on_parameters(JTC, {"update_rate": 100}) == {"elbow", "wrist"}
    assert book.on_parameters(JTC, {}, deleted=["gains.wrist.p"]) == {"wrist"}
    assert "no gains.wrist.p" in book.model("wrist").reason
    assert book.set_model_file(None) >= {"shoulder", "elbow"}
    assert book.model("elbow").reason == "no model file"


def test_without_any_source_every_joint_says_why_never_pending() -> None:
    book = ModelBook()
    book.watch(["a"])
    assert book.model("a").line == "prediction: no model for a (no model file; no controller gains)"


def test_node_names_resolve_and_bad_ones_are_named() -> None:
    assert resolve_node_name("jtc", "/") == "/jtc"
    assert resolve_node_name("jtc", "/arm1/") == "/arm1/jtc"
    assert resolve_node_name("/cm/jtc", "/arm1") == "/cm/jtc"
    for bad in ("", "a b", "1jtc", "/a//b", "~/x"):
        with pytest.raises(ValueError, match="node name"):
            resolve_node_name(bad, "/")
    with pytest.raises(ValueError, match="given twice"):
        ModelBook(controllers=["/pid"], pid_node="/pid")


def test_default_control_period_is_said() -> None:
    book = ModelBook(plant_node="/plant", pid_node="/pid")
    plant = {k: v for k, v in _own_plant("paper").items() if k != "control_period"}
    book.on_parameters("/plant", plant)
    book.on_parameters("/pid", _own_pid("paper"))
    m = book.model("joint1")
    assert m.sections["plant"]["control_period"] == DEFAULT_CONTROL_PERIOD
    assert "default: no source gives one" in m.description
