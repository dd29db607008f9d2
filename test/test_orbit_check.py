"""``check_orbit``: the orbit's error measured against truths that do not share its compiled
fixed-substep integrator. The independent truth is :class:`ReferenceLoop`, the loop's ODE written
from the model equations and solved by ``solve_ivp`` Radau; the tests check (a) that the
substep-halving (Richardson) bound covers the true error on held-out cases, and is not much larger,
and (b) that the reference is the same loop, correctly integrated: the compiled orbit converges
to it at the integrator's second order as the substep shrinks, and so does a compiled transient
of the Dahl loop."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from lc_monitor.app import cli
from lc_monitor.orbit import (
    ClosedLoop,
    OrbitCheck,
    ReferenceLoop,
    check_orbit,
    find_orbit,
)
from lc_monitor.scenario import load_scenario

# held-out cases: the bound's safety factor is Roache's standard 1.25, not fitted to them
# (paper-lugre with i = 6 was first run after the code was written)
HELD_OUT = {
    "canudas-i12": ("canudas1995", ("pid.i=12",)),
    "paper-lugre-i6": ("paper-lugre", ("pid.i=6",)),
}


@functools.cache
def _checked(key: str) -> tuple[object, OrbitCheck]:
    name, overrides = HELD_OUT[key]
    sc = load_scenario(name, list(overrides))
    orb = find_orbit(sc, waveform_points=0)
    assert orb.found, orb.reason
    return orb, check_orbit(orb, sc)


@pytest.mark.parametrize("key", sorted(HELD_OUT))
def test_richardson_bound_covers_the_true_error(key: str) -> None:
    orb, ck = _checked(key)
    assert ck.reference is not None and ck.reference.startswith("solve_ivp Radau")
    # the reference orbit is converged (its own Newton residual) and differs from the orbit
    assert ck.reference_residual < 1e-9 and ck.reference_converged is True
    assert ck.period_error != 0.0 and ck.amplitude_error != 0.0
    assert ck.asymptotic_period and ck.asymptotic_amplitude
    for bound, err in ((ck.discretisation_error_period, ck.period_error),
                       (ck.discretisation_error_amplitude, ck.amplitude_error)):
        assert abs(err) <= bound
        # and not absurdly larger: measured 1.25 (the safety factor) on both cases
        assert bound < 2.0 * abs(err)
    assert ck.bound_covers_reference is True
    # the error is far above the Newton residual: this is what the old same-integrator check hid
    assert abs(ck.period_error) / orb.period > 1e3 * orb.residual


def test_compiled_orbit_converges_to_reference_at_second_order() -> None:
    # errors of the orbits at h, h/2, h/4 against the independent reference shrink 4x per halving:
    # the reference is the loop the compiled integrator discretises (a wrong model term would
    # leave a constant offset, ratio -> 1) and is far more accurate than the h/4 orbit
    _, ck = _checked("canudas-i12")
    eT = [T - ck.reference_period for T in ck.periods]
    eA = [A - ck.reference_amplitude for A in ck.amplitudes]
    for e in (eT, eA):
        for k in range(2):
            assert 3.6 < e[k] / e[k + 1] < 4.4


def test_one_period_from_the_orbit_state_underestimates_the_error() -> None:
    # why check_orbit solves for the reference's own fixed point: the return time depends on the
    # section state to first order, so one reference period started on the orbit's (slightly
    # wrong) section state carries only part of the orbit's period error
    orb, ck = _checked("canudas-i12")
    sc = load_scenario("canudas1995", ["pid.i=12"])
    ref = ReferenceLoop(sc)
    q = np.array(list(orb.section_state.values()))
    scales = np.array([orb.amplitude, abs(q[0]), abs(q[1]), 1e-5])
    one = ref.return_map(q, orb.section_level, orb.period, scales)
    assert abs(orb.period - one["period"]) < 0.5 * abs(ck.period_error)


@pytest.mark.parametrize("exponent", [1.0, 2.0])
def test_dahl_reference_matches_compiled_transient_at_second_order(exponent: float) -> None:
    # Dahl has no hunting orbit (no Stribeck dip), so its ODE is checked on a transient: the
    # compiled loop from rest (pre-slide, then sliding) converges to solve_ivp at order 2
    sc = load_scenario("paper", ["friction.model=dahl", f"friction.exponent={exponent}"])
    T = 3.0
    sol = ReferenceLoop(sc).integrate([sc.x0, sc.v0, 0.0, 0.0], T, [1.0, 1.0, 1.0, 1.0])
    assert sol.success
    yr = sol.y[:, -1]
    errs = []
    for h in (1e-4, 5e-5, 2.5e-5):
        loop = ClosedLoop(sc, h)
        st = loop.initial_state()
        loop.run(st, T)
        assert st.t == pytest.approx(T)
        yc = np.array([st.y[0], st.y[1], st.c[0]])
        errs.append(np.abs(yc - yr[:3]))
    for k in range(2):
        assert np.all((3.5 < errs[k] / errs[k + 1]) & (errs[k] / errs[k + 1] < 4.5))


def test_models_without_smooth_ode_get_richardson_only() -> None:
    sc = load_scenario("paper", ["friction.model=stribeck"])
    orb = find_orbit(sc, waveform_points=0)
    assert orb.found, orb.reason
    ck = check_orbit(orb, sc)
    assert ck.reference is None and "set-valued" in ck.reference_reason
    assert ck.bound_covers_reference is None
    # the static map's sticking is resolved exactly inside the substep: clean second order
    assert 1.8 < ck.order_period < 2.2 and ck.asymptotic_period
    assert 0.0 < ck.discretisation_error_period < 1e-5 * orb.period
    for model in ("paper", "gms", "karnopp"):
        with pytest.raises(ValueError, match="no smooth reference ODE"):
            ReferenceLoop(load_scenario("paper", [f"friction.model={model}"]))


def test_check_needs_a_found_orbit() -> None:
    sc = load_scenario("coulomb-pid")
    with pytest.raises(ValueError, match="found orbit"):
        check_orbit(find_orbit(sc), sc)


def test_cli_check_reports_both_checks(capsys) -> None:
    assert cli.main(["orbit", "--scenario", "paper-lugre", "--check"]) == 0
    out = capsys.readouterr().out
    assert "independent reference" in out and "solve_ivp Radau" in out
    assert "not the compiled kernels" in out
    assert "substep halving" in out and "cover the error against the reference? yes" in out
    assert "same integrator" in out


def test_cli_check_json(capsys) -> None:
    assert cli.main(["orbit", "--scenario", "canudas1995", "--check", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ck = out["check"]
    assert ck["reference"]["method"].startswith("solve_ivp Radau")
    assert "independent solve_ivp" in ck["compared"]
    err = abs(ck["reference"]["period_error"])
    assert err <= ck["richardson"]["discretisation_error_period"] < 2.0 * err
    assert ck["reference"]["bound_covers_reference"] is True
    # the same-integrator long simulation is still reported, and sees far less than the error
    assert abs(out["long_simulation"]["period_rel_diff"]) * out["period"] < 0.1 * err
