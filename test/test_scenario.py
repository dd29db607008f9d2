"""Scenario files, overrides and the CLI's handling of bad scenarios."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from lc_monitor.scenario import (
    apply_overrides,
    available_scenarios,
    config_dir,
    load_scenario,
    load_yaml,
    read_sections,
    resolve_scenario_path,
)

REQUIRED = ("paper", "paper-lugre", "canudas1995", "coulomb-pid")


def test_required_scenarios_are_shipped() -> None:
    names = available_scenarios()
    for name in REQUIRED:
        assert name in names


@pytest.mark.parametrize("name", REQUIRED)
def test_scenario_round_trips_through_its_yaml(name: str, tmp_path) -> None:
    s = load_scenario(name)
    path = tmp_path / f"{name}.yaml"
    path.write_text(s.to_yaml())
    again = load_scenario(str(path))
    assert again.flat_parameters() == s.flat_parameters()
    assert again.gains == s.gains
    assert dict(again.friction_params) == dict(s.friction_params)


@pytest.mark.parametrize("name", REQUIRED)
def test_numeric_parameters_are_doubles_for_ros(name: str) -> None:
    # rclpy rejects an INTEGER value for a parameter declared DOUBLE.
    data = yaml.safe_load(load_scenario(name, ["pid.p=5"]).to_yaml())
    assert isinstance(data["/**/pid"]["ros__parameters"]["p"], float)
    for value in data["/**/plant"]["ros__parameters"]["friction"].values():
        assert not isinstance(value, int) or isinstance(value, bool)


def test_paper_scenario_has_the_papers_values() -> None:
    s = load_scenario("paper")
    assert (s.mass, s.gains.p, s.gains.d, s.gains.i, s.setpoint) == (1.0, 3.0, 6.0, 4.0, 1.0)
    fp = s.friction_params
    assert s.friction_model == "paper"
    assert (fp["Z_b"], fp["F_s"], fp["F_c"], fp["v_s"], fp["sigma"], fp["tau"]) == (
        0.001, 1.0, 0.6, 0.01, 100.0, 0.002,
    )


def test_overrides_change_the_named_value() -> None:
    s = load_scenario("paper", ["pid.p=5", "friction.F_s=1.2", "plant.mass=2", "lcsim.duration=7"])
    assert s.gains.p == 5.0
    assert s.friction_params["F_s"] == 1.2
    assert s.mass == 2.0
    assert s.duration == 7.0


def test_changing_the_model_drops_the_old_models_parameters() -> None:
    s = load_scenario("paper", ["friction.model=coulomb", "friction.F_c=0.5"])
    assert s.friction_model == "coulomb"
    assert dict(s.friction_params) == {"F_c": 0.5}


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        (["pid.q=1"], "pid.q"),
        (["nosuch.p=1"], "nosuch"),
        (["pid.p"], "SECTION.KEY=VALUE"),
        (["plant.mass=-1"], "mass"),
        (["plant.mass=abc"], "mass"),
        (["friction.F_c=2"], "F_c"),
        (["friction.Z_b=0"], "Z_b"),
        (["friction.model=nosuch"], "nosuch"),
        (["plant.control_period=0"], "control_period"),
    ],
)
def test_bad_overrides_raise_naming_the_value(overrides: list[str], needle: str) -> None:
    with pytest.raises(ValueError, match=needle.replace(".", r"\.")):
        load_scenario("paper", overrides)


def test_unknown_scenario_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match="paper-lugre"):
        resolve_scenario_path("no-such-scenario")


def test_bad_scenario_files_are_rejected(tmp_path) -> None:
    bad_yaml = tmp_path / "a.yaml"
    bad_yaml.write_text("plant: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        read_sections(bad_yaml)
    wrong_shape = tmp_path / "b.yaml"
    wrong_shape.write_text("plant:\n  mass: 1.0\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        read_sections(wrong_shape)
    unknown = tmp_path / "c.yaml"
    unknown.write_text("robot:\n  ros__parameters: {a: 1}\n")
    with pytest.raises(ValueError, match="robot"):
        read_sections(unknown)


def test_apply_overrides_leaves_its_input_alone() -> None:
    sections = read_sections(resolve_scenario_path("paper"))
    before = yaml.safe_dump(sections)
    apply_overrides(sections, ["pid.p=9"])
    assert yaml.safe_dump(sections) == before


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--scenario", "no-such-scenario"],
        ["simulate", "--scenario", "paper", "--set", "pid.q=1"],
        ["simulate", "--scenario", "paper", "--set", "friction.F_c=5"],
        ["simulate", "--scenario", "arm"],                       # which joint?
        ["orbit", "--scenario", "arm"],
        ["report", "--scenario", "arm"],
        ["simulate", "--scenario", "arm", "--joint", "hand"],    # no such joint
        ["simulate", "--scenario", "paper", "--joint", "elbow"],
        ["predict", "--scenario", "arm", "--plot", "x.png"],     # one plot, four joints
        ["run", "--scenario", "textbook-saturation"],            # not a loop: nothing to run
    ],
)
def test_cli_exits_2_with_one_line(argv: list[str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "lc_monitor.app.cli", *argv],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "error" in lines[0]
    assert "Traceback" not in proc.stderr


def test_joint_type_sets_the_units() -> None:
    s = load_scenario("paper")
    assert s.joint_type == "prismatic"
    assert (s.units.position, s.units.velocity, s.units.force) == ("m", "m/s", "N")
    r = load_scenario("paper", ["plant.joint_type=revolute"])
    assert (r.units.position, r.units.velocity, r.units.force) == ("rad", "rad/s", "N·m")
    # the same equations: only the reading of the numbers changes
    assert r.gains == s.gains and r.mass == s.mass
    t = load_scenario("textbook-saturation", ["plant.joint_type=revolute"])
    assert (t.units.position, t.units.velocity, t.units.force) == ("", "", "")
    with pytest.raises(ValueError, match=r"plant\.joint_type"):
        load_scenario("paper", ["plant.joint_type=helical"])


def test_simulate_and_orbit_text_in_the_joints_units(capsys) -> None:
    import re

    from lc_monitor.app.cli import main

    for argv in (["simulate", "--duration", "100"], ["orbit"]):
        assert main([*argv, "--scenario", "paper", "--set", "plant.joint_type=revolute"]) == 0
        text = capsys.readouterr().out
        assert re.search(r"[0-9] rad\b", text) and "kg·m²" in text, text
        # the orbit's own reasons are not printed for a found orbit; no metre anywhere
        assert not re.search(r"[0-9] m\b", text), text


# ------------------------------------------------------------------------ the YAML loader
def test_load_yaml_reads_exponent_floats_as_ros_does() -> None:
    assert load_yaml("[1e-3, 1E5, -2e+2, 1.5e3, 1_000, 12, '1e-3', 1e]", "t") == [
        1e-3, 1e5, -200.0, 1500.0, 1000, 12, "1e-3", "1e"]


def test_load_yaml_refuses_deep_nesting_and_alias_bombs_but_keeps_small_aliases() -> None:
    assert load_yaml("a: &x [1, 2]\nb: *x\n", "t") == {"a": [1, 2], "b": [1, 2]}
    with pytest.raises(ValueError, match="nested deeper than 64 levels"):
        load_yaml("[" * 65 + "]" * 65, "t")
    assert load_yaml("[" * 63 + "]" * 63, "t") is not None
    laughs = 'a1: &a1 [l, l, l, l, l, l, l, l, l]\n' + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(2, 8))
    with pytest.raises(ValueError, match="expands to more than 100000 nodes"):
        load_yaml(laughs, "t")
    with pytest.raises(ValueError, match=r"^t is not valid YAML"):
        load_yaml("a: \x00", "t")


def test_scenario_files_over_the_size_limit_or_not_text_are_refused(tmp_path) -> None:
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    with pytest.raises(ValueError, match="larger than 1048576 bytes"):
        read_sections(big)
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"plant: \xff\xfe")
    with pytest.raises(ValueError, match="not UTF-8 text"):
        read_sections(binary)


@pytest.mark.parametrize(("overrides", "message"), [
    (["pid.p=abc"], "pid.p must be a number, got pid.p='abc'"),
    (["pid.p={}"], "pid.p must be a number, got pid.p={}"),
    (["pid.i=-1"], "pid.i must be finite and >= 0"),
    (["pid.antiwindup_strategy=[1]"], "pid.antiwindup_strategy must be a string"),
    (["plant.x0=" + "9" * 400], "plant.x0 must be a finite number, got plant.x0=<integer"),
    (["lcsim.box={amplitude: [2, 1], omega: [1, 2]}"], "lcsim.box.amplitude must satisfy"),
    (["lcsim.box={amplitude: 1}"], "lcsim.box.amplitude must be a list of 2 numbers"),
    (["lcsim.linear_plant={num: [1], den: [0, 1]}"], "lcsim.linear_plant must be proper"),
    (["lcsim.nonlinearity={model: [1]}"], "lcsim.nonlinearity.model must be a string"),
    (["monitor.detector.cycles=1"], "monitor.detector.cycles must be an integer in 2..10000"),
    (["monitor.detector.bogus=1"], "unknown key 'detector.bogus'"),
    (["plant.publish_friction=1"], "plant.publish_friction must be true or false"),
])
def test_every_error_names_the_key_and_the_value(overrides: list[str], message: str) -> None:
    base = ["lcsim.linear_plant={num: [1], den: [1, 1]}"] if "nonlinearity" in overrides[0] \
        else []
    with pytest.raises(ValueError) as err:
        load_scenario("paper", [*base, *overrides])
    assert message in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("key", ["plant", "/plant", "/**/plant"])
def test_node_keys_with_or_without_wildcard_name_the_same_section(key: str, tmp_path) -> None:
    text = load_scenario("paper").to_yaml().replace("/**/plant:", f"{key}:")
    assert f"\n{key}:\n" in text
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert load_scenario(str(path)).flat_parameters() == load_scenario("paper").flat_parameters()


def test_shipped_files_key_every_node_with_the_wildcard() -> None:
    # a plain `plant:` key matches only /plant: under a namespace the node would get defaults
    for name in available_scenarios():
        raw = yaml.safe_load((config_dir() / f"{name}.yaml").read_text())
        nodes = [k for k in raw if k != "lcsim"]
        assert nodes and all(k.startswith("/**/") for k in nodes), (name, nodes)


@pytest.mark.parametrize(("keys", "match"), [
    (("plant", "/**/plant"), "section 'plant' given twice"),
    (("/arm1/plant",), r"unknown section '/arm1/plant'"),
    (("/**/planter",), r"unknown section '/\*\*/planter'"),
])
def test_bad_or_repeated_node_keys_are_refused_by_name(keys, match, tmp_path) -> None:
    body = "  ros__parameters: {mass: 1.0, friction: {model: coulomb}}\n"
    path = tmp_path / "s.yaml"
    path.write_text("".join(f"{k}:\n{body}" for k in keys))
    with pytest.raises(ValueError, match=match):
        load_scenario(str(path))


ARM = """\
/**/plant:
  ros__parameters:
    joints: [shoulder, elbow]
    control_period: 0.005
    joint_type: revolute
    friction: {model: coulomb, F_c: 1.0}
    shoulder:
      mass: 2.0
      friction: {model: lugre, sigma0: 100000.0, sigma1: 316.2, sigma2: 0.4, F_c: 1.0,
                 F_s: 1.5, v_s: 0.001}
    elbow:
      mass: 0.5
      friction: {F_c: 0.5}
/**/pid:
  ros__parameters:
    joints: [shoulder, elbow]
    d: 6.0
    shoulder: {p: 3.0, i: 4.0, setpoint: 1.0}
    elbow: {p: 10.0, d: 4.0, setpoint: 0.5}
lcsim:
  ros__parameters: {duration: 100.0}
"""


def test_a_joint_of_a_multi_joint_file_is_its_own_keys_over_the_shared_ones(tmp_path) -> None:
    from lc_monitor.scenario import load_joint_scenarios

    path = tmp_path / "arm.yaml"
    path.write_text(ARM)
    loops = load_joint_scenarios(str(path), ["pid.elbow.p=12", "plant.shoulder.x0=0.1"])
    assert list(loops) == ["shoulder", "elbow"]
    sh, el = loops["shoulder"], loops["elbow"]
    assert (sh.mass, sh.friction_model, sh.x0, sh.joint_type) == (2.0, "lugre", 0.1, "revolute")
    assert (sh.gains.p, sh.gains.i, sh.gains.d, sh.setpoint) == (3.0, 4.0, 6.0, 1.0)
    # a friction map without a model is merged into the shared one; a model replaces it whole
    assert (el.mass, el.friction_model, dict(el.friction_params)) == (0.5, "coulomb",
                                                                     {"F_c": 0.5})
    assert "sigma0" in sh.friction_params and (el.gains.p, el.gains.d) == (12.0, 4.0)
    assert el.sections["plant"]["ros__parameters"]["joint_name"] == "elbow"
    with pytest.raises(ValueError, match=r"2 joints \(shoulder, elbow\)"):
        load_scenario(str(path))
    with pytest.raises(ValueError, match=r"unknown key 'pid.elbow.q'"):
        load_joint_scenarios(str(path), ["pid.elbow.q=1"])


@pytest.mark.parametrize(("edit", "match"), [
    (("joints: [shoulder, elbow]", "joints: [shoulder, shoulder]"), "repeats a name"),
    (("joints: [shoulder, elbow]", "joints: [shoulder, mass]"), "must be a ROS parameter name"),
    (("joints: [shoulder, elbow]", "joints: [shoulder, 2nd]"), "must be a ROS parameter name"),
    (("      mass: 0.5\n", "      mass: 0.5\n      masss: 1.0\n"),
     "unknown key 'plant.elbow.masss'"),
    (("    elbow:\n      mass: 0.5\n      friction: {F_c: 0.5}\n", "    elbow: 3\n"),
     "plant.elbow .*must be a map"),
])
def test_bad_joint_lists_and_subsections_are_refused_by_name(edit, match, tmp_path) -> None:
    from lc_monitor.scenario import load_joint_scenarios

    path = tmp_path / "arm.yaml"
    assert edit[0] in ARM
    path.write_text(ARM.replace(edit[0], edit[1], 1))
    with pytest.raises(ValueError, match=match):
        load_joint_scenarios(str(path))


# ------------------------------------------------------------------------ multi-joint files
def test_the_shipped_arm_is_independent_loops_with_exactly_one_hunting_joint() -> None:
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.scenario import load_scenario_file
    from lc_monitor.simulate import simulate

    arm = load_scenario_file("arm")
    assert arm.multi_joint and 3 <= len(arm.joints) <= 6
    hunting = []
    for joint, loop in arm.joints.items():
        assert loop.joint_type == "revolute" and loop.units.position == "rad"
        # judged from many periods: 10 x the file's duration
        r = simulate(loop, 10 * loop.duration)
        if measure_limit_cycle(r.t, r.x).detected:
            hunting.append(joint)
            assert loop.gains.i > 0.0 and loop.make_friction().breakaway_force > \
                loop.friction_params["F_c"]  # integral action on a joint with stiction
        else:  # at rest at the end (a PD joint in its stiction band, the wrist at its setpoint)
            assert abs(r.v[-1000:]).max() < 1e-9, joint
    assert len(hunting) == 1, hunting


def test_a_joint_subsection_may_not_set_what_the_plant_node_shares(tmp_path) -> None:
    from lc_monitor.scenario import load_scenario_file

    path = tmp_path / "arm.yaml"
    path.write_text(ARM.replace("      mass: 0.5\n", "      mass: 0.5\n      substep: 1.0e-5\n"))
    with pytest.raises(ValueError, match=r"plant\.elbow\.substep is shared by every joint"):
        load_scenario_file(str(path))


def test_a_scenario_file_writes_and_reads_back_every_joint(tmp_path) -> None:
    from lc_monitor.scenario import load_scenario_file

    arm = load_scenario_file("arm", ["pid.elbow.p=61"])
    path = tmp_path / "again.yaml"
    path.write_text(arm.to_yaml())
    again = load_scenario_file(str(path))
    assert list(again.joints) == list(arm.joints)
    for j in arm.joints:
        assert again.joints[j].flat_parameters() == arm.joints[j].flat_parameters()
    assert again.joint("elbow").gains.p == 61.0
    with pytest.raises(ValueError, match=r"choose one"):
        again.joint()
    # a single-joint file: one joint, the same Scenario and YAML as load_scenario gives
    paper = load_scenario_file("paper")
    assert not paper.multi_joint and list(paper.joints) == ["joint1"]
    assert paper.to_yaml() == load_scenario("paper").to_yaml()
    assert paper.joint("joint1").flat_parameters() == load_scenario("paper").flat_parameters()


def test_simulate_of_one_joint_is_that_joints_loop(capsys) -> None:
    import json

    from lc_monitor.app.cli import main
    from lc_monitor.scenario import load_joint_scenarios

    assert main(["simulate", "--scenario", "arm", "--joint", "elbow", "--duration", "10",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    loop = load_joint_scenarios("arm")["elbow"]
    assert out["scenario"] == "arm/elbow" and out["parameters"] == loop.flat_parameters()


def test_predict_of_a_multi_joint_file_predicts_every_joint(capsys) -> None:
    import json

    from lc_monitor.app.cli import main

    assert main(["predict", "--scenario", "arm", "--json", "--input", "position"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["joints"]) == ["base", "shoulder", "elbow", "wrist"]
    found = {j: bool(v["orbit"] and v["orbit"]["found"]) for j, v in out["joints"].items()}
    assert found == {"base": False, "shoulder": False, "elbow": True, "wrist": False}
