"""lcsim identify against known truth: recordings simulated from known parameters.

The truth is the scenario the in-process loop (:func:`lc_monitor.simulate.simulate`, the
reference of the ROS runs) was simulated with; the recordings get Gaussian position noise,
encoder quantization, effort noise and dropped samples. The closed-loop check is held against a
second method: the identified scenario simulated and measured like the recording.

Tolerances (what the method reaches on these records, with margin; the measured errors are in
docs/identify.md): a 200 s hunting record at 200 Hz with position noise 1e-5 m and recorded
velocity: m, F_c, F_s within 1 %, sigma2 within 2 %, v_s within 25 %, the identified loop's cycle
within 3 % of the recorded one in amplitude and period. Position only, encoder step 1e-5 m,
effort noise 1e-3 N, 1 % of the samples dropped: m within 2 %, F_c and F_s within 1 %, sigma2
within 5 %. LuGre data (canudas1995, 200 s, noise 1e-5 m) fitted with LuGre: m, F_c, F_s
within 2 %, sigma2 within 5 %, the simulated cycle within 3 %; v_s, sigma0, sigma1 reported
undetermined.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lc_monitor.identify import closed_loop_check, identified_sections, identify
from lc_monitor.measure import measure_limit_cycle
from lc_monitor.scenario import load_scenario, scenario_from_sections
from lc_monitor.simulate import simulate

STRIBECK = {"model": "stribeck", "F_c": 1.0, "F_s": 1.5, "v_s": 0.001, "sigma": 0.4}
TRUE = {"m": 1.0, "F_c": 1.0, "F_s": 1.5, "v_s": 0.001, "sigma2": 0.4}


def _stribeck_scenario() -> Any:
    """canudas1995's loop (p=3, i=4, d=6, unit mass) with static Stribeck friction."""
    sec = copy.deepcopy(load_scenario("canudas1995").sections)
    sec["plant"]["ros__parameters"]["friction"] = dict(STRIBECK)
    return scenario_from_sections(sec, "stribeck-truth")


@pytest.fixture(scope="module")
def stribeck_run() -> Any:
    scen = _stribeck_scenario()
    return scen, simulate(scen, 200.0)


def _rel(value: float | None, truth: float) -> float:
    assert value is not None
    return abs(value / truth - 1.0)


def _cycle_of(scenario: Any) -> Any:
    res = simulate(scenario, 200.0)
    return measure_limit_cycle(res.t, res.x)


def test_hunting_record_with_position_noise(stribeck_run: Any) -> None:
    scen, run = stribeck_run
    x = run.x + np.random.default_rng(1).normal(0.0, 1e-5, run.x.size)
    res = identify(run.t, x, run.u, run.v, bootstrap=6)
    e = res.estimates
    for name, tol in (("m", 0.01), ("F_c", 0.01), ("F_s", 0.01), ("sigma2", 0.02),
                      ("v_s", 0.25)):
        assert e[name].identifiable, name
        assert _rel(e[name].value, TRUE[name]) < tol, (name, e[name].value)
        assert e[name].std is not None and e[name].std >= 0
    # Every 95 % interval (bootstrap or v_s's profile, joined with the range over F_s's step)
    # holds the truth, and is informative: narrower than 2 % for m, F_c, F_s and sigma2, a
    # factor 2 each way for v_s.
    for name in ("m", "F_c", "F_s", "sigma2", "v_s"):
        lo, hi = e[name].ci95 or (np.nan, np.nan)
        assert lo <= TRUE[name] <= hi, (name, lo, hi)
        assert lo <= e[name].value <= hi, (name, lo, e[name].value, hi)
        assert hi / lo < (4.0 if name == "v_s" else 1.02), (name, lo, hi)
    assert res.nrmse_holdout < 0.01
    assert "sigma0" not in e  # a static model has no pre-sliding parameters
    # Closed loop: the identified scenario's orbit and, independently, its simulated cycle,
    # beside the recorded cycle.
    ident = scenario_from_sections(identified_sections(
        res, scen.sections, control_period=scen.control_period, joint_name="joint1"), "ident")
    chk = closed_loop_check(ident, run.t, x)
    assert abs(chk["amplitude_rel_error"]) < 0.03
    assert abs(chk["period_rel_error"]) < 0.03
    measured = measure_limit_cycle(run.t, run.x)
    sim = _cycle_of(ident)
    assert abs(sim.amplitude / measured.amplitude - 1.0) < 0.03
    assert abs(sim.period / measured.period - 1.0) < 0.03


def test_position_only_quantized_effort_noise_dropped_samples(stribeck_run: Any) -> None:
    _scen, run = stribeck_run
    rng = np.random.default_rng(5)
    q = 1e-5
    x = np.round(run.x / q) * q                    # encoder of 1e-5 m
    u = run.u + rng.normal(0.0, 1e-3, run.u.size)  # effort noise
    keep = rng.random(run.t.size) > 0.01           # 1 % of the samples lost
    nan_v = np.full(int(keep.sum()), np.nan)            # a velocity field not measured
    res = identify(run.t[keep], x[keep], u[keep], nan_v, bootstrap=0)
    assert res.velocity_source.startswith("Savitzky-Golay")
    assert res.position_resolution == pytest.approx(q, rel=0.01)
    e = res.estimates
    for name, tol in (("m", 0.02), ("F_c", 0.01), ("F_s", 0.01), ("sigma2", 0.05)):
        assert _rel(e[name].value, TRUE[name]) < tol, (name, e[name].value)
    # v_s: its fit comes out far off here (+78 %); it must not be passed off as known
    vs = e["v_s"]
    assert vs.ci95 is not None
    assert (vs.ci95[0] <= TRUE["v_s"] <= vs.ci95[1]) or (not vs.identifiable and vs.reason), vs


def test_lugre_record_fitted_static_reports_the_mismatch() -> None:
    """canudas1995 is LuGre: its creep and bristle damping are not in a static curve. The fit
    must say so through its numbers (held-out error, the closed-loop check), not hide it."""
    scen = load_scenario("canudas1995")
    run = simulate(scen, 200.0)
    x = run.x + np.random.default_rng(2).normal(0.0, 1e-5, run.x.size)
    res = identify(run.t, x, run.u, run.v, bootstrap=0)
    assert res.model == "stribeck"
    ident = scenario_from_sections(identified_sections(
        res, scen.sections, control_period=scen.control_period, joint_name="joint1"), "ident")
    chk = closed_loop_check(ident, run.t, x)
    measured = measure_limit_cycle(run.t, run.x)
    sim = _cycle_of(ident)
    # The check's numbers are the truth's: the identified loop's simulated cycle is off too,
    # by the same sign and comparable size.
    err_sim = sim.period / measured.period - 1.0
    assert np.sign(err_sim) == np.sign(chk["period_rel_error"])
    assert abs(err_sim - chk["period_rel_error"]) < 0.05
    # The mismatch shows: a held-out error far above the noise, a cycle off by more than 5 %.
    assert res.nrmse_holdout > 0.02
    assert max(abs(chk["amplitude_rel_error"]), abs(chk["period_rel_error"])) > 0.05


@pytest.mark.slow
def test_paper_record_fitted_with_lugre() -> None:
    """Model mismatch the other way round: the paper's hysteretic model fitted with LuGre. The
    sliding parameters come out; sigma0/sigma1 are flagged or given with their spread, and the
    fit quality is reported."""
    scen = load_scenario("paper")
    run = simulate(scen, 70.0)
    x = run.x + np.random.default_rng(4).normal(0.0, 1e-5, run.x.size)
    res = identify(run.t, x, run.u, run.v, model="lugre", bootstrap=2)
    assert res.model == "lugre"
    e = res.estimates
    assert {"sigma0", "sigma1"} <= set(e)
    for name in ("v_s", "sigma0", "sigma1"):
        assert not e[name].identifiable and e[name].value is None and e[name].reason
    # paper: F_c = 0.6; the sliding level is what the slip phases show
    assert _rel(e["F_c"].value, 0.6) < 0.05
    assert np.isfinite(res.nrmse_holdout)


@pytest.mark.slow
def test_lugre_record_fitted_with_lugre() -> None:
    """canudas1995 (LuGre) fitted with LuGre: the sliding parameters and the cycle come out;
    v_s, sigma0, sigma1 are reported as not determined (see the module docstring)."""
    scen = load_scenario("canudas1995")
    run = simulate(scen, 200.0)
    x = run.x + np.random.default_rng(6).normal(0.0, 1e-5, run.x.size)
    res = identify(run.t, x, run.u, run.v, model="lugre", bootstrap=0)
    e = res.estimates
    truth = {"m": 1.0, "F_c": 1.0, "F_s": 1.5, "sigma2": 0.4}
    for name, tol in (("m", 0.02), ("F_c", 0.02), ("F_s", 0.02), ("sigma2", 0.05)):
        assert _rel(e[name].value, truth[name]) < tol, (name, e[name].value)
    for name in ("v_s", "sigma0", "sigma1"):
        assert not e[name].identifiable and e[name].value is None
    ident = scenario_from_sections(identified_sections(
        res, scen.sections, control_period=scen.control_period, joint_name="joint1"), "ident")
    measured = measure_limit_cycle(run.t, run.x)
    sim = _cycle_of(ident)
    assert abs(sim.amplitude / measured.amplitude - 1.0) < 0.03
    assert abs(sim.period / measured.period - 1.0) < 0.03


def test_bad_input_is_refused_with_the_value() -> None:
    t = np.arange(200) * 0.005
    with pytest.raises(ValueError, match="model must be one of"):
        identify(t, t, t, model="gms")
    with pytest.raises(ValueError, match="one length"):
        identify(t, t[:-1], t)
    with pytest.raises(ValueError, match="slip phase"):
        identify(t, np.zeros_like(t), np.zeros_like(t))   # a joint at rest: nothing to fit


# -- the command, through a bag --------------------------------------------------------------
def _write_bag(folder: Path, scen: Any, run: Any, x: np.ndarray, *, effort: bool = True,
               commands: bool = False) -> Path:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from lc_monitor.recording.writer import BagRecorder

    with BagRecorder(folder, scenario_yaml=scen.to_yaml()) as rec:
        cid = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        kid = rec.add_topic("/joint_commands", "sensor_msgs/msg/JointState") if commands else 0
        msg = JointState()
        msg.name = ["joint1"]
        cmd = JointState()
        cmd.name = ["joint1"]
        cmd.position = [float("nan")]
        cmd.velocity = [float("nan")]
        for k in range(len(run.t)):
            ns = int(run.stamp_ns[k])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            msg.position = [float(x[k])]
            msg.velocity = [float(run.v[k])]
            msg.effort = [float(run.u[k])] if effort else []
            rec.write(cid, serialize_message(msg), ns)
            if commands:   # what our PID publishes: effort only, stamped like the state
                cmd.header.stamp = msg.header.stamp
                cmd.effort = [float(run.u[k])]
                rec.write(kid, serialize_message(cmd), ns + 1000)
    return folder


def _cli(argv: list[str]) -> tuple[int, str, str]:
    from lc_monitor.app.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_cli_bag_to_scenario_to_prediction(stribeck_run: Any, tmp_path: Path) -> None:
    scen, run = stribeck_run
    x = run.x + np.random.default_rng(3).normal(0.0, 1e-5, run.x.size)
    bag = _write_bag(tmp_path / "bag", scen, run, x)
    out_file = tmp_path / "ident.yaml"
    code, out, err = _cli(["identify", str(bag), "--json", "--out", str(out_file),
                           "--bootstrap", "0"])
    assert code == 0, err
    data = json.loads(out)
    assert data["effort_source"] == "/joint_states effort"
    assert data["controller_source"] == "the bag's stored scenario"
    assert data["closed_loop"]["agrees"] is True
    par = data["identification"]["parameters"]
    assert _rel(par["F_s"]["value"], 1.5) < 0.01
    # The written file is a scenario the other commands take; its loop is the identified one.
    written = load_scenario(str(out_file))
    assert written.friction_model == "stribeck"
    assert written.mass == pytest.approx(par["m"]["value"])
    assert written.gains.p == scen.gains.p and written.setpoint == scen.setpoint
    code, out, err = _cli(["predict", "--scenario", str(out_file), "--json"])
    assert code == 0, err
    # a written model that does not reproduce the bag (the inertia doubled by --set) fails its
    # check: exit 1, as analyze --scenario for a difference
    code, out, err = _cli(["identify", str(bag), "--json", "--bootstrap", "0", "--set",
                           "plant.mass=2.0"])
    assert code == 1, err
    chk = json.loads(out)["closed_loop"]
    assert chk["agrees"] is False
    assert max(abs(chk["amplitude_rel_error"]), abs(chk["period_rel_error"])) > chk["margin"]
    # lcsim analyze with the identified model agrees with the bag; with twice the mass it warns
    code, out, err = _cli(["analyze", str(bag), "--scenario", str(out_file), "--json"])
    assert code == 0, err
    assert json.loads(out)["model_check"]["joint1"]["agrees"] is True
    code, out, err = _cli(["analyze", str(bag), "--scenario", str(out_file), "--set",
                           "plant.mass=2.0"])
    assert code == 0, err
    assert "warning: joint joint1: the cycle" in out


def test_cli_errors_are_one_line(stribeck_run: Any, tmp_path: Path) -> None:
    scen, run = stribeck_run
    code, _, err = _cli(["identify", str(tmp_path / "missing")])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    # a bag without any effort (and no joint_commands): the applied force is needed
    k = slice(0, 2000)
    short = type("R", (), {"t": run.t[k], "stamp_ns": run.stamp_ns[k], "v": run.v[k],
                           "u": run.u[k]})()
    bag = _write_bag(tmp_path / "noeffort", scen, short, run.x[k], effort=False)
    code, _, err = _cli(["identify", str(bag)])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "effort" in err


def test_cli_effort_from_joint_commands(stribeck_run: Any, tmp_path: Path) -> None:
    """A JointState without effort: the recorded commands are the applied force."""
    scen, run = stribeck_run
    k = slice(0, 12000)   # 60 s: a few cycles
    part = type("R", (), {"t": run.t[k], "stamp_ns": run.stamp_ns[k], "v": run.v[k],
                          "u": run.u[k]})()
    bag = _write_bag(tmp_path / "cmds", scen, part, run.x[k], effort=False, commands=True)
    code, out, err = _cli(["identify", str(bag), "--json", "--bootstrap", "0", "--no-check"])
    assert code == 0, err
    data = json.loads(out)
    assert data["effort_source"] == "/joint_commands effort"
    assert _rel(data["identification"]["parameters"]["F_c"]["value"], 1.0) < 0.01


def test_cli_report(stribeck_run: Any, tmp_path: Path) -> None:
    """--report writes an HTML page with the estimates and its two figures (PNG files)."""
    scen, run = stribeck_run
    k = slice(0, 12000)   # 60 s: a few cycles, enough windows for a held-out quarter
    part = type("R", (), {"t": run.t[k], "stamp_ns": run.stamp_ns[k], "v": run.v[k],
                          "u": run.u[k]})()
    bag = _write_bag(tmp_path / "rep", scen, part, run.x[k])
    rep = tmp_path / "report"
    code, out, err = _cli(["identify", str(bag), "--json", "--bootstrap", "0", "--report",
                           str(rep)])
    data = json.loads(out)
    assert code == (0 if data["closed_loop"]["agrees"] else 1), err
    assert data["report"] == str(rep / "index.html")
    page = (rep / "index.html").read_text()
    for png in ("holdout.png", "friction_curve.png"):
        assert (rep / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f'src="{png}"' in page
    for name, e in data["identification"]["parameters"].items():
        assert f"<td>{name}</td>" in page
        if not e["identifiable"]:
            assert "not identifiable" in page
    assert "Held-out slip windows" in page and "95 % band" in page
    assert "Closed-loop check" in page and "identified model's orbit" in page
    assert data["closed_loop"]["agrees"] is (">agrees<" in page.replace("<b>", ">")
                                             .replace("</b>", "<"))
    # a file where the folder should go: one line, exit 2
    code, _, err = _cli(["identify", str(bag), "--report", str(rep / "index.html")])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "not a folder" in err, err


def test_cli_multi_joint_bag_identifies_the_asked_joint(tmp_path: Path) -> None:
    """A 2-joint bag (a multi-joint scenario stored): --joint elbow takes the elbow's position
    and effort; its truth (unit mass, STRIBECK) differs from the shoulder's (mass 2, weaker
    friction), so values from the wrong column would miss it by tens of percent."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from lc_monitor.recording.writer import BagRecorder
    from lc_monitor.scenario import load_joint_scenarios, sections_yaml

    gains = {"p": 3.0, "i": 4.0, "d": 6.0, "setpoint": 1.0}
    sections = {
        "plant": {"ros__parameters": {
            "joints": ["shoulder", "elbow"], "control_period": 0.005, "mass": 1.0,
            "friction": dict(STRIBECK),
            "shoulder": {"mass": 2.0, "friction": {"model": "stribeck", "F_c": 0.8,
                                                   "F_s": 1.1, "v_s": 0.002, "sigma": 0.3}}}},
        "pid": {"ros__parameters": {"joints": ["shoulder", "elbow"], "shoulder": dict(gains),
                                    "elbow": dict(gains)}},
        "monitor": {"ros__parameters": {"joints": []}},
        "lcsim": {"ros__parameters": {"duration": 60.0, "description": "two joints"}},
    }
    text = sections_yaml(sections, "two")
    (tmp_path / "two.yaml").write_text(text)
    scens = load_joint_scenarios(str(tmp_path / "two.yaml"))
    runs = {j: simulate(s, 60.0) for j, s in scens.items()}
    with BagRecorder(tmp_path / "bag", scenario_yaml=text) as rec:
        cid = rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        msg = JointState()
        msg.name = ["shoulder", "elbow"]
        ref = runs["elbow"]
        for k in range(len(ref.t)):
            ns = int(ref.stamp_ns[k])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            msg.position = [float(runs[j].x[k]) for j in msg.name]
            msg.velocity = [float(runs[j].v[k]) for j in msg.name]
            msg.effort = [float(runs[j].u[k]) for j in msg.name]
            rec.write(cid, serialize_message(msg), ns)
    code, out, err = _cli(["identify", str(tmp_path / "bag"), "--joint", "elbow", "--json",
                           "--bootstrap", "0", "--no-check"])
    assert code == 0, err
    data = json.loads(out)
    assert data["joint"] == "elbow"
    assert data["effort_source"] == "/joint_states effort"
    par = data["identification"]["parameters"]
    for name in ("m", "F_c", "F_s"):
        assert _rel(par[name]["value"], TRUE[name]) < 0.02, (name, par[name]["value"])
    # the controller written is the elbow's, from the stored multi-joint scenario
    assert data["controller_source"] == "the bag's stored scenario"
    # and the shoulder, the first joint (the default), is its own truth
    code, out, err = _cli(["identify", str(tmp_path / "bag"), "--json", "--bootstrap", "0",
                           "--no-check"])
    assert code == 0, err
    data = json.loads(out)
    assert data["joint"] == "shoulder"
    par = data["identification"]["parameters"]
    # (60 s of the heavier joint: fewer, slower cycles, so 5 %; the wrong joint's data would
    # be 50-100 % off)
    for name, truth in (("m", 2.0), ("F_c", 0.8), ("F_s", 1.1)):
        assert _rel(par[name]["value"], truth) < 0.05, (name, par[name]["value"])
