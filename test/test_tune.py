"""lcsim tune: the PID's dead band and feed-forward, the hunting verdict, the remedies, the search.

Truths used: no hunting without integral action nor for pure Coulomb friction under this PID;
without integral action the loop sticks inside the static band |e| <= F_s/p; a cycle smaller
than the integrator dead band cannot be sustained; the kept property recomputed with
python-control from the loop's polynomials; hunting re-measured with simulate + measure.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from lc_monitor.measure import measure_limit_cycle
from lc_monitor.orbit import find_orbit
from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import simulate
from lc_monitor.stickslip import stick_slip_levels
from lc_monitor.tune import (
    assess,
    evaluate,
    gain_distance,
    linear_property,
    remedies,
    tune,
    with_gains,
)
from lc_pid.pid import Pid, PidGains

# ------------------------------------------------------------------ the PID's new features


def test_integrator_dead_band_holds_the_integral_inside_the_band() -> None:
    pid = Pid(PidGains(p=1.0, i=2.0, d=0.0, integrator_dead_band=0.5))
    assert pid.update(1.0, 0.8, 0.0) == 0.0  # primes
    # interval [0, 0.1] holds e = 0.2 < b: no increment; u = p e = 1 * 1.0
    assert pid.update(1.0, 0.0, 0.1) == pytest.approx(1.0, abs=1e-15)
    # interval [0.1, 0.2] holds e = 1.0 >= b: I = i e dt = 2 * 1.0 * 0.1
    assert pid.update(1.0, 0.5, 0.1) == pytest.approx(0.5 + 0.2, abs=1e-15)
    # e = 0.5 is on the band's edge: |e| < b is false, so it integrates: I += 2 * 0.5 * 0.1
    assert pid.update(1.0, 0.9, 0.1) == pytest.approx(0.1 + 0.3, abs=1e-15)
    assert pid.integral == pytest.approx(0.3, abs=1e-15)


def test_friction_feedforward_follows_the_velocity_sign_outside_the_dead_zone() -> None:
    g = PidGains(p=1.0, i=0.0, d=0.0, friction_feedforward=0.5,
                 feedforward_velocity_dead_zone=0.01)
    pid = Pid(g)
    pid.update(1.0, 0.0, 0.0, measurement_rate=0.02)
    assert pid.update(1.0, 0.0, 0.01, measurement_rate=0.02) == pytest.approx(1.5)
    assert pid.update(1.0, 0.0, 0.01, measurement_rate=-0.02) == pytest.approx(0.5)
    assert pid.update(1.0, 0.0, 0.01, measurement_rate=0.005) == pytest.approx(1.0)  # dead zone
    # without a measured rate: the backward difference (0.001 m in 0.01 s = 0.1 m/s > 0.01)
    pid2 = Pid(g)
    pid2.update(1.0, 0.0, 0.0)
    assert pid2.update(1.0, 0.001, 0.01) == pytest.approx(0.999 + 0.5)


@pytest.mark.parametrize("key", ["integrator_dead_band", "friction_feedforward",
                                 "feedforward_velocity_dead_zone"])
def test_new_gains_reject_bad_values(key: str) -> None:
    with pytest.raises(ValueError, match=key):
        PidGains(p=1.0, i=1.0, d=1.0, **{key: -1.0})


@pytest.mark.parametrize("name, sets", [
    ("canudas1995", ["pid.integrator_dead_band=0.03"]),
    ("paper-lugre", ["pid.integrator_dead_band=0.02"]),
    ("paper-lugre", ["pid.friction_feedforward=1.0", "pid.feedforward_velocity_dead_zone=1e-4"]),
    # exact Coulomb feed-forward on canudas1995 leaves a 0.1 mm, 0.19 s micro-cycle
    ("canudas1995", ["pid.friction_feedforward=1.0", "pid.feedforward_velocity_dead_zone=1e-4"]),
])
def test_orbit_with_dead_band_or_feed_forward_is_the_sampled_pids_cycle(name, sets) -> None:
    # The continuous loop's dead band and feed-forward against lc_pid.Pid's (a separate
    # implementation) in the sampled lock-step loop: the same stable cycle, to the hold's
    # effect, O(control period / period).
    from lc_monitor.orbit import compare_sampled

    sc = load_scenario(name, sets)
    orb = find_orbit(sc, tol=1e-9, waveform_points=0)
    assert orb.found and orb.stable and orb.residual < 1e-8, orb.reason
    cmp = compare_sampled(orb, sc)
    assert cmp["detected"]
    tol = max(0.01, 3.0 * sc.control_period / orb.period)
    assert abs(cmp["amplitude_rel_diff"]) < tol and abs(cmp["period_rel_diff"]) < tol, cmp


def test_the_dead_band_that_stops_the_hunting_is_a_fold_the_sampled_loop_confirms() -> None:
    # Continuation in the dead band b (now a key of the continuous loop) finds where the
    # hunting cycle ends; the sampled lock-step loop (lc_pid.Pid) hunts just below it and
    # settles just above (600 s runs from rest: 29 periods).
    from lc_monitor.continuation import continue_orbit

    sc = load_scenario("paper-lugre", ["pid.integrator_dead_band=0.045"])
    br = continue_orbit(sc, "pid.integrator_dead_band", 0.06, max_points=60,
                        stop_at=("fold",))
    (fold,) = br.folds
    assert 0.045 < fold.value < 0.06
    for b, hunts in ((fold.value - 0.001, True), (fold.value + 0.001, False)):
        run = simulate(load_scenario("paper-lugre", [f"pid.integrator_dead_band={b!r}"]), 600.0)
        late = run.t > 300.0
        m = measure_limit_cycle(run.t[late], run.x[late])
        assert m.detected == hunts, (b, m)
        if not hunts:
            assert np.ptp(run.x[run.t > 400.0]) < 1e-6


def test_a_dead_band_wider_than_the_sticking_error_leaves_no_orbit() -> None:
    # paper-lugre sticks at |e| ~ 0.05 m: with the band wider, the integral never moves the
    # stuck mass, so there is no cycle; the sampled loop settles too
    sc = load_scenario("paper-lugre", ["pid.integrator_dead_band=0.06"])
    assert not find_orbit(sc, waveform_points=0).found
    assert assess(sc).status == "settled"


def test_scenario_keys_reach_the_gains() -> None:
    sc = load_scenario("canudas1995", ["pid.integrator_dead_band=0.01",
                                       "pid.friction_feedforward=0.9"])
    assert sc.gains.integrator_dead_band == 0.01
    assert sc.gains.friction_feedforward == 0.9


# ------------------------------------------------------------------ the verdicts and remedies


@pytest.fixture(scope="module")
def canudas() -> tuple:
    sc = load_scenario("canudas1995")
    return sc, evaluate(sc)


def test_original_hunting_matches_an_independent_measurement(canudas: tuple) -> None:
    sc, ev = canudas
    assert ev.status == "hunting"
    run = simulate(sc, 200.0)
    m = measure_limit_cycle(run.t, run.x)
    assert m.detected
    assert ev.amplitude == pytest.approx(m.amplitude, rel=0.05)
    assert ev.period == pytest.approx(m.period, rel=0.05)


def test_no_integral_action_sticks_inside_the_static_band(canudas: tuple) -> None:
    sc, ev = canudas
    a = assess(with_gains(sc, i=0.0), hunting_start=ev.final_state)
    assert a.status == "settled"
    fs, _ = stick_slip_levels(sc)
    # |e| <= F_s/p, plus the contact's pre-slide deflection F_s/sigma0
    assert abs(a.steady_state_error) <= fs / sc.gains.p + fs / sc.friction_params["sigma0"]
    assert abs(a.switched.steady_state_error) <= fs / sc.gains.p + 1e-4


def test_pure_coulomb_friction_does_not_hunt() -> None:
    a = assess(load_scenario("coulomb-pid"))
    assert a.status == "settled"
    assert abs(a.steady_state_error) < 1e-3


def test_remedies_on_canudas(canudas: tuple) -> None:
    sc, ev = canudas
    names = ["integrator dead band", "Coulomb feed-forward exact", "Coulomb feed-forward -20%",
             "Coulomb feed-forward +20%"]
    rows = {r.remedy: r for r in remedies(sc, ev, only=names)}
    assert list(rows) == names
    # exact Coulomb feed-forward leaves at most a micro-cycle (0.1 mm against 64 mm)
    exact = rows["Coulomb feed-forward exact"].evaluation
    assert exact.status == "settled" or exact.amplitude < ev.amplitude / 100
    # a cycle smaller than the integrator dead band cannot be sustained
    db = rows["integrator dead band"].evaluation  # b = the original amplitude
    if db.status == "hunting":
        assert db.amplitude >= ev.amplitude
    # the +-20 % feed-forwards are reported as an independent run shows them
    for name in ("Coulomb feed-forward -20%", "Coulomb feed-forward +20%"):
        r = rows[name].evaluation
        assert r.status in ("hunting", "settled", "undecided")
        _, fc = stick_slip_levels(sc)
        err = -0.2 if name.endswith("-20%") else 0.2
        # the orbit's verdict runs nothing (duration 0): then 20 of its periods, 200 s at least
        dur = r.from_rest.duration or max(200.0, 20.0 * r.period)
        run = simulate(with_gains(sc, friction_feedforward=fc * (1 + err),
                                  feedforward_velocity_dead_zone=1e-4), dur)
        m = measure_limit_cycle(run.t, run.x)
        if r.from_rest.status == "hunting":
            assert m.detected and m.amplitude == pytest.approx(r.from_rest.amplitude, rel=0.1)
        elif r.from_rest.status == "settled":
            assert np.max(np.abs(run.x[run.t > run.t[-1] / 2] - run.x[-1])) <= 1e-3


def test_dead_band_wider_than_the_cycle_stops_it(canudas: tuple) -> None:
    sc, ev = canudas
    for b in (0.5 * ev.amplitude, 2.0 * ev.amplitude):
        a = assess(with_gains(sc, integrator_dead_band=b), hunting_start=ev.final_state)
        if a.status == "hunting":  # a sustained cycle is never smaller than the band
            assert a.amplitude >= b
        if a.status == "settled":  # and the integrator rests inside it
            assert abs(a.steady_state_error) < b + 1e-3


# ------------------------------------------------------------------ the search


def _independent_property(sc, keep: str, p: float, i: float, d: float) -> float:
    m = sc.mass
    if keep == "settling":
        return ct.step_info(ct.tf([p, i], [m, d, p, i]))["SettlingTime"]
    _, pm, _, wc = ct.margin(ct.tf([d, p, i], [m, 0.0, 0.0, 0.0]))
    return wc if keep == "crossover" else pm


def test_tuned_gains_stop_the_hunting_and_keep_the_property() -> None:
    sc = load_scenario("paper-lugre")
    keep = "phase-margin"
    # one direction (where the CLI's 28-direction search ends) keeps the runtime modest
    res = tune(sc, keep=keep, tolerance=0.1, directions=[(1.0, 0.0, 1.0)], bisections=3)
    assert res.found, res.reason
    p, i, d = res.gains
    assert res.distance == pytest.approx(gain_distance(sc, (p, i, d)), rel=1e-9)
    k0 = _independent_property(sc, keep, sc.gains.p, sc.gains.i, sc.gains.d)
    k1 = _independent_property(sc, keep, p, i, d)
    assert abs(k1 / k0 - 1.0) <= 0.1
    assert res.kept_after == pytest.approx(k1, rel=1e-6)
    tuned = with_gains(sc, p=p, i=i, d=d)
    orb = find_orbit(tuned, waveform_points=0,
                     start_time=10 * res.tuned.from_rest.slowest_period)
    assert not (orb.found and orb.stable)
    t_long = max(10 * res.tuned.from_rest.slowest_period, 400.0)
    run = simulate(tuned, t_long)
    m = measure_limit_cycle(run.t, run.x)
    assert not m.detected or m.amplitude < 1e-3
    assert abs(run.x[-1] - sc.setpoint) < 1e-3
    assert linear_property(sc, keep) == pytest.approx(k0, rel=1e-9)


def test_cli_tune_json_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from lc_monitor.app.cli import main

    assert main(["tune", "--scenario", "coulomb-pid", "--json", "--no-remedies"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["found"] is False and out["original"]["status"] == "settled"
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--scenario", "coulomb-pid", "--tolerance", "2"])
    assert exc.value.code == 2
    assert main(["tune", "--scenario", "coulomb-pid", "--max-factor", "0.5"]) == 2
    assert "max-factor" in capsys.readouterr().err
    assert main(["tune", "--scenario", "textbook-saturation"]) == 2
    err = capsys.readouterr().err
    assert "textbook" in err and len(err.strip().splitlines()) == 1
    assert main(["tune", "--scenario", "canudas1995", "--set", "pid.i=0"]) == 2
    assert "i=0.0" in capsys.readouterr().err
    assert math.isfinite(linear_property(load_scenario("coulomb-pid"), "crossover"))
