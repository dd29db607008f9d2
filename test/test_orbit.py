"""Exact periodic orbits (lc_monitor.orbit) against independent truths: a long forward simulation
of the same loop, the integral-action conservation law (mean of x = setpoint on any periodic
orbit), the decay of perturbations predicted by the Floquet multipliers, and the O(T) convergence
of the sampled loop to the continuous one."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from lc_monitor.app import cli
from lc_monitor.orbit import (
    ClosedLoop,
    ReturnMap,
    compare_sampled,
    find_orbit,
    simulate_continuous,
)
from lc_monitor.scenario import load_scenario

HUNTING = ("paper-lugre", "canudas1995")


@functools.cache
def _orbit(name: str):
    return find_orbit(load_scenario(name))


@pytest.mark.parametrize("name", HUNTING)
def test_orbit_matches_long_simulation(name: str) -> None:
    sc = load_scenario(name)
    orb = _orbit(name)
    assert orb.found, orb.reason
    run = simulate_continuous(sc, sc.duration, orb.section_level)
    assert run.periods.size >= 3
    # the long run from the scenario's initial state has settled onto the same cycle
    assert run.periods[-1] == pytest.approx(orb.period, rel=1e-3)
    assert run.amplitudes[-1] == pytest.approx(orb.amplitude, rel=1e-3)
    # and in fact far closer than 0.1 %: the orbit is exact up to the integrator
    assert abs(run.periods[-1] / orb.period - 1) < 1e-6
    assert abs(run.amplitudes[-1] / orb.amplitude - 1) < 1e-6
    assert orb.peak_to_peak == pytest.approx(2 * orb.amplitude)
    assert orb.omega == pytest.approx(2 * math.pi / orb.period)


@pytest.mark.parametrize("name", HUNTING)
def test_orbit_mean_is_setpoint(name: str) -> None:
    # I' = i (r - x) and I periodic  =>  the time average of x over one period is exactly r
    sc = load_scenario(name)
    orb = _orbit(name)
    assert abs(orb.mean - sc.setpoint) < 1e-6 * orb.amplitude
    assert orb.x_min < sc.setpoint < orb.x_max


@pytest.mark.parametrize("name", HUNTING)
def test_floquet_verdict_matches_perturbed_simulation(name: str) -> None:
    sc = load_scenario(name)
    orb = _orbit(name)
    assert orb.stable is True
    mu = orb.max_multiplier
    assert 0.0 <= mu < 1.0
    loop = ClosedLoop(sc)
    # rebuild the return map on the converged section and perturb the velocity by 1 %
    pm = ReturnMap(loop, _section_state(loop, orb), orb.section_level, orb.period)
    q = np.array(list(orb.section_state.values()))
    d0 = np.zeros_like(q)
    d0[0] = 0.01 * q[0]
    r1 = pm(q + d0)
    r2 = pm(r1["q"])
    e0 = np.max(np.abs(d0) / pm.layout.scales)
    e1 = np.max(np.abs(r1["q"] - q) / pm.layout.scales)
    e2 = np.max(np.abs(r2["q"] - q) / pm.layout.scales)
    # the simulation contracts back to the orbit, at a rate no worse than the multipliers allow
    assert e1 < e0 and e2 < e1 + 1e-9
    assert e1 / e0 < 20 * mu + 1e-3


def _section_state(loop: ClosedLoop, orb) -> object:
    # a state on the section with the orbit's discrete memory: run onto the cycle and cross
    st = loop.initial_state()
    loop.run(st, orb.start_time)
    res = loop.run(st, 3 * orb.period, level=orb.section_level)
    from lc_monitor.orbit import _interpolate

    return _interpolate(res["state_prev"], st, res["theta"], orb.section_level, False)


def test_sampled_loop_converges_to_orbit_as_period_shrinks() -> None:
    orb = _orbit("paper-lugre")
    devs = []
    for T in (0.01, 0.005):
        sc = load_scenario("paper-lugre", [f"plant.control_period={T}"])
        cmp = compare_sampled(orb, sc)
        assert cmp["detected"]
        devs.append((abs(cmp["period_rel_diff"]), abs(cmp["amplitude_rel_diff"])))
    # zero-order hold + forward-Euler integral: an O(T) deviation from the continuous loop
    assert max(devs[1]) < 0.01
    for k in range(2):
        assert 1.7 < devs[0][k] / devs[1][k] < 2.4


def test_coulomb_has_no_orbit() -> None:
    orb = find_orbit(load_scenario("coulomb-pid"))
    assert not orb.found
    assert "no sustained oscillation" in orb.reason
    assert orb.to_dict()["found"] is False


def test_bad_arguments_raise() -> None:
    sc = load_scenario("paper-lugre")
    with pytest.raises(ValueError, match="tol"):
        find_orbit(sc, tol=0.0)
    with pytest.raises(ValueError, match="substep"):
        ClosedLoop(sc, substep=-1.0)
    with pytest.raises(ValueError, match="duration"):
        simulate_continuous(sc, -1.0)
    with pytest.raises(ValueError, match="textbook"):
        find_orbit(load_scenario("textbook-saturation"))


@pytest.mark.parametrize(
    "argv",
    [
        ["orbit", "--scenario", "no-such-scenario"],
        ["orbit", "--scenario", "paper", "--set", "pid.p=-1"],
        ["orbit", "--scenario", "paper", "--set", "nonsense"],
        ["orbit", "--scenario", "textbook-saturation"],
    ],
)
def test_cli_bad_input_exit_2_one_line(argv, capsys) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lcsim orbit: error:")
    assert len(err.splitlines()) == 1


def test_map_seed_and_simulation_seed_find_the_same_orbit() -> None:
    # two independent starts (the stick-slip map's prediction, a start-up simulation)
    sc = load_scenario("paper-lugre")
    a = _orbit("paper-lugre")
    b = find_orbit(sc, seed="simulation", waveform_points=0)
    assert a.start_method == "stick-slip map" and b.start_method == "simulation"
    assert b.start_time > 0
    assert b.period == pytest.approx(a.period, rel=1e-8)
    assert b.amplitude == pytest.approx(a.amplitude, rel=1e-8)
    with pytest.raises(ValueError, match="seed"):
        find_orbit(sc, seed="guess")


# ------------------------------------------------------------------------------ work budget
def test_the_orbit_search_is_refused_up_front_when_its_estimate_is_over_budget(monkeypatch):
    from lc_monitor import orbit as orbit_mod

    with pytest.raises(ValueError, match=r"start-up simulation of 200 s at plant.substep=1e-09 s "
                                         r"is 2e\+11 substeps"):
        find_orbit(load_scenario("paper-lugre", ["plant.substep=1e-9"]))
    # estimate: 20 periods of (4 x 20.8 s + 10 s) / 1e-4 s = 9.3e5 substeps each
    monkeypatch.setattr(orbit_mod, "MAX_SUBSTEPS", 3_000_000)
    res = find_orbit(load_scenario("paper-lugre"), waveform_points=0)
    assert not res.found and "refused: the search is estimated at 20 periods" in res.reason


def test_the_work_actually_done_is_capped_and_reported(monkeypatch):
    from lc_monitor import orbit as orbit_mod

    monkeypatch.setattr(orbit_mod, "EXPECTED_PERIODS", 1)
    monkeypatch.setattr(orbit_mod, "MAX_SUBSTEPS", 3_000_000)
    lines: list[str] = []
    res = find_orbit(load_scenario("paper-lugre"), waveform_points=0, progress=lines.append)
    assert not res.found and res.reason.startswith("work budget exhausted"), res.reason
    # substeps spent (and reserved by runs in flight on the Jacobian's threads) never pass it
    spent = [float(ln.split()[2]) for ln in lines]
    assert lines and 0 < min(spent) and max(spent) <= 3_000_000
