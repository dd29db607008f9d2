"""MonitorCore without DDS: measurement, levels, parameter revisions, prediction plumbing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lc_monitor.measure import measure_limit_cycle
from lc_monitor.monitor import core as monitor_core
from lc_monitor.monitor.core import (
    MonitorCore,
    Prediction,
    detector_config,
    predict_sections,
    status_key_values,
)
from lc_monitor.params import flatten_params
from lc_monitor.scenario import load_scenario

PERIOD_NS = 5_000_000


def _sine(duration: float, amp: float, period: float, mean: float = 1.0):
    ns = np.arange(int(duration / 0.005) + 1, dtype=np.int64) * PERIOD_NS
    t = ns * 1e-9
    return ns, mean + amp * np.sin(2 * np.pi * t / period)


def _stick_slip(duration: float, amp: float, period: float, mean: float = 1.0):
    """A stick-slip wave: flat at mean - amp, slip up in 10 % of the period, flat at mean + amp,
    slip down (the stick plateaus take 80 % of the period)."""
    ns = np.arange(int(duration / 0.005) + 1, dtype=np.int64) * PERIOD_NS
    ph = np.mod(ns * 1e-9 / period, 1.0)
    return ns, mean + np.interp(ph, [0.0, 0.1, 0.5, 0.6, 1.0], [-amp, amp, amp, -amp, -amp])


def _flat(scenario_name: str, overrides=()) -> dict[str, dict]:
    sc = load_scenario(scenario_name, list(overrides))
    return {sec: flatten_params(body["ros__parameters"])
            for sec, body in sc.sections.items()}


def test_stick_slip_wave_detected_as_warn_with_its_amplitude_and_period():
    ns, x = _stick_slip(40.0, 0.05, 2.5)
    core = MonitorCore(auto_predict=False)
    core.set_joint_type("prismatic")
    for k, xk in zip(ns, x, strict=True):
        core.on_sample(int(k), float(xk))
    st = core.status()
    assert st.level == "WARN" and st.detected
    assert st.samples == len(ns) and st.last_stamp_ns == int(ns[-1])
    assert st.measured.amplitude == pytest.approx(0.05, rel=1e-3)
    assert st.measured.period == pytest.approx(2.5, rel=1e-3)
    assert st.message.startswith("limit cycle: amplitude 0.05 m, period 2.5 s")
    assert "\n" not in st.message
    # the plateaus: 80 % of the period at zero speed, two stick phases per cycle
    assert st.hunting is not None and st.hunting.verdict == "hunting"
    assert st.hunting.dwell_fraction == pytest.approx(0.8, abs=0.05)  # reads low: smoothing
    assert st.hunting.dwell_count == 2


def test_sine_is_periodic_motion_not_hunting_ok_with_the_cycle_detected():
    """A smoothly commanded sinusoid is a sustained cycle, reported OK: its velocity is zero only
    at the turning points ((2/pi) asin(0.025) = 1.6 % of the period below the dwell speed)."""
    ns, x = _sine(40.0, 0.05, 2.5)
    v = 0.05 * 2 * np.pi / 2.5 * np.cos(2 * np.pi * ns * 1e-9 / 2.5)
    for with_v in (False, True):
        core = MonitorCore(auto_predict=False)
        core.set_joint_type("prismatic")
        for k, xk, vk in zip(ns, x, v, strict=True):
            if with_v:
                core.on_sample(int(k), float(xk), float(vk))
            else:
                core.on_sample(int(k), float(xk))
        st = core.status()
        assert st.level == "OK" and st.detected and core.cycle_detected()
        assert st.measured.amplitude == pytest.approx(0.05, rel=1e-3)
        assert st.hunting is not None and st.hunting.verdict == "commanded"
        assert st.hunting.velocity_source == ("joint_states" if with_v else "position")
        assert st.hunting.dwell_fraction == pytest.approx(2 / np.pi * np.arcsin(0.025),
                                                          abs=0.02)
        assert st.message.startswith("periodic motion, not hunting (dwell 2% of the period): "
                                     "amplitude 0.05 m, period 2.5 s"), st.message


def test_commanded_shoulder_sinusoid_on_a_wall_clock_is_ok():
    """The case of the issue: a shoulder joint commanded along 0.3 rad, 20 s sinusoids, its
    200 Hz JointStates stamped by a jittery wall clock and a 16-bit encoder, with a velocity
    field: a cycle is detected, and the monitor says OK, not hunting."""
    rng = np.random.default_rng(13)
    t = np.arange(0.0, 120.0, 0.005) + 2e-4 * rng.standard_normal(24_000)
    t = np.maximum.accumulate(t)
    ns = (1_700_000_000_000_000_000 + np.round(t * 1e9)).astype(np.int64)
    q = 2 * np.pi / 2**16
    x = np.round((0.4 + 0.3 * np.sin(2 * np.pi * t / 20.0)) / q) * q
    v = 0.3 * 2 * np.pi / 20.0 * np.cos(2 * np.pi * t / 20.0) + 1e-3 * rng.normal(size=t.size)
    core = MonitorCore(auto_predict=False)
    core.set_model(None, "no model for shoulder (no model file)", joint_type="revolute")
    for k, xk, vk in zip(ns.tolist(), x.tolist(), v.tolist(), strict=True):
        core.on_sample(k, xk, vk)
    st = core.status()
    assert st.detected and st.level == "OK" and st.hunting.verdict == "commanded"
    assert st.measured.period == pytest.approx(20.0, rel=1e-3)
    assert st.message.startswith("periodic motion, not hunting (dwell 2% of the period): "
                                 "amplitude 0.3 rad, period 20 s"), st.message


def test_simulated_hunting_warns_and_a_constant_reference_confirms_it():
    """The shipped LuGre hunting loop (Canudas de Wit 1995) gives WARN, from its stick phases
    alone and with the constant setpoint given as the reference; the same samples with a
    reference that moves with them are commanded motion (OK)."""
    from lc_monitor.simulate import simulate

    sim = simulate(load_scenario("canudas1995"), 120.0)
    ref_moving = sim.x[::-1].copy()
    for ref in (None, sim.reference, ref_moving):
        core = MonitorCore(auto_predict=False)
        for k, (ns, xk, vk) in enumerate(zip(sim.stamp_ns.tolist(), sim.x.tolist(),
                                             sim.v.tolist(), strict=True)):
            if ref is not None:
                core.on_reference(ns, float(ref[k]))
            core.on_sample(ns, xk, vk)
        st = core.status()
        assert st.detected and st.hunting is not None
        if ref is ref_moving:
            assert st.level == "OK" and st.hunting.verdict == "commanded"
            assert st.hunting.reason.startswith("follows the reference")
            continue
        assert st.level == "WARN" and st.hunting.verdict == "hunting"
        assert st.message.startswith("limit cycle: amplitude ")
        if ref is None:
            assert st.hunting.reason.startswith("stick-slip: 2 stick phases per cycle")
            assert math.isnan(st.hunting.reference_motion)
        else:
            assert st.hunting.reason.startswith("oscillation around a constant reference")
            assert st.hunting.reference_motion == 0.0


def test_incremental_core_equals_batch_measurement():
    ns, x = _sine(30.0, 0.02, 3.0)
    x = x + 0.002 * np.sin(2 * np.pi * ns * 1e-9 / 0.7)  # a harmonic-rich wave
    core = MonitorCore(auto_predict=False)
    for k, xk in zip(ns, x, strict=True):
        core.on_sample(int(k), float(xk))
    batch = measure_limit_cycle(ns * 1e-9, x)
    assert core.status().measured == batch


def test_converging_signal_is_ok():
    ns = np.arange(4000, dtype=np.int64) * PERIOD_NS
    t = ns * 1e-9
    x = 1.0 - np.exp(-t) * np.cos(3 * t)  # decays: no sustained cycle
    core = MonitorCore(auto_predict=False)
    for k, xk in zip(ns, x, strict=True):
        core.on_sample(int(k), float(xk))
    st = core.status()
    assert st.level == "OK" and not st.detected and st.message.startswith("no limit cycle")


def test_non_finite_samples_skipped_time_going_back_raises():
    core = MonitorCore(auto_predict=False)
    core.on_sample(0, 0.0)
    core.on_sample(PERIOD_NS, math.nan)
    assert core.status().samples == 1
    core.on_sample(2 * PERIOD_NS, 0.1)
    with pytest.raises(ValueError):
        core.on_sample(PERIOD_NS, 0.2)


def _sections(scenario_name: str, overrides=()) -> dict[str, dict]:
    """A joint model's sections (nested, as JointModel.sections holds them)."""
    sc = load_scenario(scenario_name, list(overrides))
    return {sec: dict(sc.sections[sec]["ros__parameters"]) for sec in ("plant", "pid")}


def test_revision_counts_only_effective_model_changes():
    core = MonitorCore(auto_predict=False)
    model = _sections("coulomb-pid")
    assert core.set_model(model)
    r = core.revision
    assert r == 1 and core.prediction.state == "pending"
    # the same model again, flat or nested names, extra sections: no change
    assert not core.set_model({k: flatten_params(v) for k, v in model.items()})
    assert not core.set_model({**model, "monitor": {"joint_name": "j"}})
    assert core.revision == r
    assert core.set_model({**model, "pid": {**model["pid"], "p": 5.0}})
    assert core.revision == r + 1
    rev, sections = core.prediction_request()
    assert rev == r + 1
    assert sections["pid"]["p"] == 5.0 and sections["plant"]["friction"]["model"] == "coulomb"


def test_no_model_is_said_in_the_prediction_and_the_message_never_pending():
    core = MonitorCore(auto_predict=False)
    why = "no model for elbow (no model file; no controller gains)"
    assert core.set_model(None, why)
    assert core.prediction.state == "no_model" and core.prediction.reason == why
    assert core.prediction_request() is None  # nothing to compute
    assert core.status().message == f"no limit cycle; prediction: {why}"
    kv = status_key_values(core.status())
    assert kv["predicted_state"] == "no_model" and kv["predicted_reason"] == why
    assert not core.set_model(None, why)  # the same: nothing changed
    # a model comes: it is predicted (with auto_predict, on the spot)
    model = _sections("coulomb-pid")
    assert core.set_model(model)
    req = core.prediction_request()
    assert req is not None and core.prediction.state == "pending"
    assert core.set_prediction(Prediction(state="none", revision=req[0]))
    # the model goes away again (e.g. the controller now commands positions): said at once,
    # and a late prediction of the old model is ignored
    assert core.set_model(None, "no model for elbow (/jtc commands velocity)")
    assert not core.set_prediction(Prediction(state="ok", revision=req[0]))
    assert core.prediction.state == "no_model" and "velocity" in core.status().message


def test_stale_prediction_ignored_and_request_cleared():
    core = MonitorCore(auto_predict=False)
    model = _sections("coulomb-pid")
    core.set_model({**model, "pid": {**model["pid"], "p": 1.0}})
    core.set_model({**model, "pid": {**model["pid"], "p": 2.0}})
    assert core.set_prediction(Prediction(state="none", revision=2))
    assert core.prediction_request() is None
    assert not core.set_prediction(Prediction(state="ok", revision=1))
    assert core.prediction.revision == 2


def test_predict_sections_builds_the_scenario_the_parameters_describe(monkeypatch):
    """The plant node reports every model's friction parameters; only the model's own reach
    the scenario, which must equal the scenario file's (gains, friction, mass)."""
    seen = {}

    def fake_predict(scenario, **kwargs):
        seen["s"] = scenario
        seen["kwargs"] = kwargs
        return type("R", (), {"estimates": (), "no_intersection": ()})()

    import lc_monitor.predict as predict

    monkeypatch.setattr(predict, "predict_scenario", fake_predict)
    flat = _flat("paper-lugre", ["pid.p=7"])
    flat["plant"].update({"friction.C": 1e4, "friction.Z_b": 1e-3})
    core = MonitorCore(auto_predict=True)
    core.set_model({sec: flat[sec] for sec in ("plant", "pid", "monitor", "lcsim")})
    st = core.status()
    ref = load_scenario("paper-lugre", ["pid.p=7"])
    got = seen["s"]
    assert got.gains == ref.gains and got.mass == ref.mass
    assert got.friction_model == ref.friction_model
    assert dict(got.friction_params) == dict(ref.friction_params)
    # The paper's eq. 23 is never asked for online; the headline is the exact orbit of the
    # very scenario the parameters describe, with the stick-slip map beside it.
    assert seen["kwargs"].get("paper_eq23") is False
    from lc_monitor.orbit import find_orbit
    from lc_monitor.predict import ORBIT_MAX_ITERATIONS, ORBIT_START_TIME
    from lc_monitor.stickslip import stick_slip_cycle

    orbit = find_orbit(ref, waveform_points=0, start_time=ORBIT_START_TIME,
                       max_iterations=ORBIT_MAX_ITERATIONS)
    ss = stick_slip_cycle(ref)
    p = st.predicted
    assert orbit.found and p.state == "ok" and p.method == "exact-orbit"
    assert (p.amplitude, p.period, p.stable) == (orbit.amplitude, orbit.period, orbit.stable)
    assert p.floquet_max == orbit.max_multiplier
    assert (p.stick_slip_amplitude, p.stick_slip_period) == (ss.amplitude, ss.period)
    assert p.stick_slip_amplitude_error == pytest.approx(ss.amplitude / orbit.amplitude - 1)
    assert p.df_state == "none"  # the fake DF result has neither roots nor a closest approach


def test_published_prediction_matches_the_simulated_cycle():
    """The headline (exact orbit) agrees with the sampled lock-step simulation to the sampling
    error; the stick-slip map, published beside it, is ~20 % off and says so."""
    from lc_monitor.simulate import simulate

    sc = load_scenario("paper")
    flat = _flat("paper")
    p = predict_sections({"plant": flat["plant"], "pid": flat["pid"]})
    sim = simulate(sc, 200.0)
    meas = measure_limit_cycle(sim.t, sim.x)
    assert meas.detected and p.method == "exact-orbit" and p.stable
    # ZOH + Euler integral at T = 5 ms: an O(T) deviation from the continuous loop's orbit
    assert abs(p.amplitude / meas.amplitude - 1) < 0.01
    assert abs(p.period / meas.period - 1) < 0.01
    assert abs(p.stick_slip_amplitude / meas.amplitude - 1) > 0.1
    assert p.stick_slip_amplitude_error == pytest.approx(
        p.stick_slip_amplitude / p.amplitude - 1, rel=1e-12)
    assert p.df_state == "none" and math.isfinite(p.closest_residual)


@pytest.mark.parametrize("sets", [["pid.integrator_dead_band=0.02"],
                                  ["pid.friction_feedforward=1.0",
                                   "pid.feedforward_velocity_dead_zone=1e-4"]])
def test_a_remedy_set_on_the_pid_node_is_in_the_prediction(sets):
    """The pid node's integrator dead band or feed-forward (as its parameters) reaches the
    headline, which then agrees with the sampled loop that has them (lc_pid.Pid)."""
    from lc_monitor.simulate import simulate

    sc = load_scenario("paper-lugre", sets)
    flat = _flat("paper-lugre", sets)
    p = predict_sections({"plant": flat["plant"], "pid": flat["pid"]})
    sim = simulate(sc, 200.0)
    meas = measure_limit_cycle(sim.t, sim.x)
    assert p.state == "ok" and p.method == "exact-orbit" and p.stable, p.reason
    assert abs(p.amplitude / meas.amplitude - 1) < 0.01
    assert abs(p.period / meas.period - 1) < 0.01
    # and it is not the loop without the remedy: the feed-forward halves the period
    plain = _flat("paper-lugre")
    base = predict_sections({"plant": plain["plant"], "pid": plain["pid"]})
    assert (abs(p.period / base.period - 1) > 0.5) == ("pid.friction_feedforward=1.0" in sets)


def test_stick_slip_map_published_with_a_label_when_the_orbit_is_not_found(monkeypatch):
    import lc_monitor.orbit as orbit_mod
    from lc_monitor.orbit import OrbitResult
    from lc_monitor.stickslip import stick_slip_cycle

    monkeypatch.setattr(orbit_mod, "find_orbit",
                        lambda sc, **kw: OrbitResult(sc.name, False, reason="Newton stalled"))
    flat = _flat("paper")
    p = predict_sections({"plant": flat["plant"], "pid": flat["pid"]})
    ss = stick_slip_cycle(load_scenario("paper"))
    assert p.state == "ok" and p.method == "stick-slip-map" and p.amplitude == ss.amplitude
    assert p.reason == "exact orbit not found: Newton stalled"
    assert p.orbit_reason == "Newton stalled" and math.isnan(p.stick_slip_amplitude_error)


def test_no_cycle_anywhere_is_reported_with_every_reason():
    flat = _flat("coulomb-pid")
    p = predict_sections({"plant": flat["plant"], "pid": flat["pid"]})
    assert p.state == "none"
    assert "-1/N" in p.reason and "stick-slip map" in p.reason
    assert "exact orbit not found" in p.reason and p.orbit_reason


def test_predict_sections_reports_missing_sections_and_bad_values():
    flat = _flat("coulomb-pid")
    p = predict_sections({"plant": flat["plant"]}, revision=3)
    assert p.state == "error" and "pid" in p.reason and p.revision == 3
    bad = dict(flat["plant"])
    bad["mass"] = -1.0
    p = predict_sections({"plant": bad, "pid": flat["pid"]})
    assert p.state == "error" and "mass" in p.reason


def test_primary_estimate_prefers_stable_reliable_valid_and_not_the_paper_formula():
    from lc_monitor.predict import CyclePredictions

    def est(stable, reliable, method, a, valid=True):
        return type("E", (), dict(stable=stable, reliable=reliable, method=method, valid=valid,
                                  position_amplitude=a, omega=2.0, period=math.pi,
                                  invalid_reason="" if valid else "not passive"))()

    res = type("R", (), {"estimates": (est(False, True, "df-numerical", 1.0),
                                       est(True, True, "df-paper-eq23", 2.0),
                                       est(True, True, "df-numerical", 5.0, valid=False),
                                       est(True, True, "df-analytic", 3.0),
                                       est(True, False, "df-numerical", 4.0)),
                         "no_intersection": ()})()
    p = monitor_core._pick(CyclePredictions(df=res), 7)
    assert (p.amplitude, p.method, p.count, p.revision) == (3.0, "df-analytic", 3, 7)
    assert p.df_count == 3 and p.reason == ""  # a textbook loop: no orbit to look for


def test_key_values_round_trip_exactly():
    ns, x = _sine(30.0, 0.03, 2.0)
    core = MonitorCore(auto_predict=False)
    for k, xk in zip(ns, x, strict=True):
        core.on_sample(int(k), float(xk))
    core.set_prediction(Prediction(state="ok", amplitude=0.1 / 3, omega=1.0 / 7, period=2.0,
                                   stable=True, reliable=False, method="df-numerical",
                                   count=1, revision=0))
    st = core.status()
    kv = status_key_values(st)
    assert all(isinstance(v, str) for v in kv.values())
    assert float(kv["measured_amplitude"]) == st.measured.amplitude
    assert float(kv["predicted_amplitude"]) == 0.1 / 3
    assert float(kv["predicted_omega"]) == 1.0 / 7
    assert int(kv["samples"]) == len(ns) and int(kv["last_stamp_ns"]) == int(ns[-1])
    assert kv["detected"] == "true" and kv["predicted_stability"] == "stable"
    assert kv["predicted_reliability"] == "unreliable"
    assert math.isnan(float(kv["predicted_closest_residual"]))


def test_key_values_parse_back_to_typed_values():
    """parse_key_values inverts status_key_values: every key, typed (ints, floats, booleans,
    None for NaN or empty), equal to the status it came from."""
    from lc_monitor.monitor.core import KEY_TYPES, parse_key_values

    ns, x = _sine(30.0, 0.03, 2.0)
    core = MonitorCore(auto_predict=False)
    core.on_sample(int(ns[0]), float(x[0]))
    st = core.status()  # nothing measured yet: NaNs and an empty stability
    typed = parse_key_values(status_key_values(st))
    assert list(typed) == list(KEY_TYPES)
    assert typed["samples"] == 1 and typed["detected"] is False
    assert typed["measured_amplitude"] is None and typed["predicted_stability"] is None
    assert typed["predicted_state"] == "pending"
    for k, xk in zip(ns[1:], x[1:], strict=True):
        core.on_sample(int(k), float(xk))
    core.set_prediction(Prediction(state="ok", amplitude=0.1 / 3, omega=1.0 / 7, period=2.0,
                                   stable=True, method="exact-orbit", count=1, revision=0,
                                   floquet_max=0.25, stick_slip_amplitude=0.04,
                                   stick_slip_amplitude_error=0.04 / (0.1 / 3) - 1,
                                   df_state="none", df_stable=False))
    st = core.status()
    typed = parse_key_values(status_key_values(st))
    assert typed["samples"] == len(ns) and typed["last_stamp_ns"] == int(ns[-1])
    assert typed["detected"] is True and typed["measured_amplitude"] == st.measured.amplitude
    assert typed["measured_cycles"] == st.measured.cycles
    assert typed["predicted_amplitude"] == 0.1 / 3 and typed["predicted_floquet_max"] == 0.25
    assert typed["predicted_stick_slip_amplitude_error_vs_orbit"] == 0.04 / (0.1 / 3) - 1
    assert typed["predicted_stability"] == "stable" and typed["predicted_reliability"] is None
    assert typed["predicted_df_stability"] == "unstable" and typed["predicted_df_count"] == 0
    assert typed["predicted_closest_residual"] is None
    import json

    json.dumps(typed, allow_nan=False)
    with pytest.raises(ValueError, match="no_such_key"):
        parse_key_values({"no_such_key": "1"})
    with pytest.raises(ValueError, match="detected"):
        parse_key_values({"detected": "yes"})


def test_status_message_units_follow_the_joint_type():
    ns, x = _stick_slip(40.0, 0.05, 2.5)
    core = MonitorCore(auto_predict=False)
    core.set_model(None, "no model for j (no controller gains)", joint_type="revolute",
                   source="/plant")
    assert core.joint_type == ("revolute", "/plant")
    for k, xk in zip(ns, x, strict=True):
        core.on_sample(int(k), float(xk))
    msg = core.status().message
    assert msg.startswith("limit cycle: amplitude 0.05 rad,"), msg


def test_detector_config_from_monitor_section():
    cfg = detector_config({"detector.cycles": 6.0, "early_cycles": 3, "joint_name": "x",
                           "detector.min_amplitude": 1e-6})
    assert cfg == {"cycles": 6, "early_cycles": 3, "min_amplitude": 1e-6}
    with pytest.raises(ValueError, match="cycles"):
        MonitorCore(detector={"cycles": 1})


def test_check_sample_names_what_a_live_node_must_ignore() -> None:
    core = MonitorCore(auto_predict=False)
    assert core.check_sample(0, 0.0) is None  # the first sample may be stamped 0
    core.on_sample(0, 0.0)
    core.on_sample(PERIOD_NS, 0.1)
    for ns, x, word in ((2 * PERIOD_NS, math.nan, "not finite"), (2 * PERIOD_NS, math.inf,
                        "not finite"), (2 * PERIOD_NS, 1e308, "beyond"),
                        (PERIOD_NS, 0.2, "duplicate"), (0, 0.2, "backwards")):
        why = core.check_sample(ns, x)
        assert why is not None and word in why, (ns, x, why)
    assert core.check_sample(2 * PERIOD_NS, -0.1) is None
    assert core.status().samples == 2


def test_level_key_changes_whenever_the_level_does():
    """The node's quick re-check compares ``level_key()`` every few samples and publishes at
    once when it changed: every change of the status level (here OK -> WARN when a hunting
    cycle is established, WARN -> OK when its reference starts to move with it) must change
    the key at the same sample."""
    ns, x = _stick_slip(30.0, 0.05, 2.5)
    core = MonitorCore(auto_predict=False)
    levels, keys = [], []
    for k, (nk, xk) in enumerate(zip(ns.tolist(), x.tolist(), strict=True)):
        # from 15 s on the reference follows the motion: commanded from the next full cycle
        core.on_reference(nk, 1.0 if k < 3000 else xk)
        core.on_sample(nk, xk)
        levels.append(core.status().level)
        keys.append(core.level_key())
    changes = [k for k in range(1, len(levels)) if levels[k] != levels[k - 1]]
    assert levels[0] == "OK" and "WARN" in levels and levels[-1] == "OK", changes
    assert len(changes) >= 2
    for k in changes:
        assert keys[k] != keys[k - 1], (k, levels[k - 1], levels[k], keys[k])
