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


def _flat(scenario_name: str, overrides=()) -> dict[str, dict]:
    sc = load_scenario(scenario_name, list(overrides))
    return {sec: flatten_params(body["ros__parameters"])
            for sec, body in sc.sections.items()}


def test_sine_detected_as_warn_with_its_amplitude_and_period():
    ns, x = _sine(40.0, 0.05, 2.5)
    core = MonitorCore(auto_predict=False)
    for k, xk in zip(ns, x, strict=True):
        core.on_sample(int(k), float(xk))
    st = core.status()
    assert st.level == "WARN" and st.detected
    assert st.samples == len(ns) and st.last_stamp_ns == int(ns[-1])
    assert st.measured.amplitude == pytest.approx(0.05, rel=1e-3)
    assert st.measured.period == pytest.approx(2.5, rel=1e-3)
    assert st.message.startswith("limit cycle") and "\n" not in st.message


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


def test_revision_counts_only_effective_model_changes():
    core = MonitorCore(auto_predict=False)
    flat = _flat("coulomb-pid")
    core.on_parameters("plant", flat["plant"])
    core.on_parameters("/pid", flat["pid"])         # namespaced node names are accepted
    r = core.revision
    assert r == 2
    core.on_parameters("pid", {"p": flat["pid"]["p"]})  # same value: no change
    core.on_parameters("pid", {"use_sim_time": True})    # node-only key
    core.on_parameters("monitor", {"joint_name": "j"})   # not a model section
    assert core.revision == r
    core.on_parameters("pid", {"p": 5.0})
    assert core.revision == r + 1
    rev, sections = core.prediction_request()
    assert rev == r + 1
    assert sections["pid"]["p"] == 5.0 and sections["plant"]["friction"]["model"] == "coulomb"


def test_stale_prediction_ignored_and_request_cleared():
    core = MonitorCore(auto_predict=False)
    core.on_parameters("pid", {"p": 1.0})
    core.on_parameters("pid", {"p": 2.0})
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
    flat["plant"].update({"friction.C": 1e4, "friction.Z_b": 1e-3, "use_sim_time": False})
    core = MonitorCore(auto_predict=True)
    for sec in ("plant", "pid", "monitor", "lcsim"):
        core.on_parameters(sec, flat[sec])
    st = core.status()
    ref = load_scenario("paper-lugre", ["pid.p=7"])
    got = seen["s"]
    assert got.gains == ref.gains and got.mass == ref.mass
    assert got.friction_model == ref.friction_model
    assert dict(got.friction_params) == dict(ref.friction_params)
    # The paper's eq. 23 is never asked for online; with no DF intersection the stick-slip
    # map stands in, for the very scenario the parameters describe.
    assert seen["kwargs"].get("paper_eq23") is False
    from lc_monitor.stickslip import stick_slip_cycle

    expected = stick_slip_cycle(ref)
    assert st.predicted.state == "ok" and st.predicted.method == "stick-slip-map"
    assert st.predicted.amplitude == expected.amplitude
    assert st.predicted.period == expected.period
    assert st.predicted.reason.startswith("DF: ")


def test_no_cycle_anywhere_is_reported_with_both_reasons():
    flat = _flat("coulomb-pid")
    p = predict_sections({"plant": flat["plant"], "pid": flat["pid"]})
    assert p.state == "none"
    assert "-1/N" in p.reason and "stick-slip map" in p.reason


def test_predict_sections_reports_missing_sections_and_bad_values():
    flat = _flat("coulomb-pid")
    p = predict_sections({"plant": flat["plant"]}, revision=3)
    assert p.state == "error" and "pid" in p.reason and p.revision == 3
    bad = dict(flat["plant"])
    bad["mass"] = -1.0
    p = predict_sections({"plant": bad, "pid": flat["pid"]})
    assert p.state == "error" and "mass" in p.reason


def test_primary_estimate_prefers_stable_reliable_and_not_the_paper_formula():
    def est(stable, reliable, method, a):
        return type("E", (), dict(stable=stable, reliable=reliable, method=method,
                                  position_amplitude=a, omega=2.0, period=math.pi))()

    res = type("R", (), {"estimates": (est(False, True, "df-numerical", 1.0),
                                       est(True, True, "df-paper-eq23", 2.0),
                                       est(True, True, "df-analytic", 3.0),
                                       est(True, False, "df-numerical", 4.0)),
                         "no_intersection": ()})()
    p = monitor_core._pick(res, 7)
    assert (p.amplitude, p.method, p.count, p.revision) == (3.0, "df-analytic", 3, 7)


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


def test_detector_config_from_monitor_section():
    cfg = detector_config({"detector.cycles": 6.0, "early_cycles": 3, "joint_name": "x",
                           "detector.min_amplitude": 1e-6})
    assert cfg == {"cycles": 6, "early_cycles": 3, "min_amplitude": 1e-6}
    with pytest.raises(ValueError, match="cycles"):
        MonitorCore(detector={"cycles": 1})
