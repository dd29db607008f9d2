"""Prediction: python-control's example, two cycles checked by simulation, no-intersection, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from lc_monitor.describing import df_relay_dead_zone, df_saturation, make_element
from lc_monitor.loop import linear_plant_loop
from lc_monitor.predict import AnalyticSource, find_limit_cycles, predict_scenario


def test_python_control_example():
    from lc_monitor.scenario import load_scenario

    r = predict_scenario(load_scenario("textbook-saturation"))
    assert len(r.estimates) == 1 and not r.no_intersection
    e = r.estimates[0]
    # independent truth: phase crossover of 8/(s^3+2s^2+2s+1) is w = sqrt(2), G = -8/3,
    # so N(A) = 3/8 for the analytic saturation DF, solved by bracketing
    a_ref = brentq(lambda a: float(df_saturation(a, 1.0).real) - 3 / 8, 1.01, 20, xtol=1e-14)
    assert abs(e.amplitude - a_ref) < 1e-4 and abs(e.omega - math.sqrt(2)) < 1e-4
    assert abs(e.amplitude - 3.344) < 1e-3
    assert e.stable and e.reliable and e.input == "position"
    d = r.to_dict()
    assert {"method", "input", "amplitude", "omega", "period", "stable", "reliable"} <= set(
        d["predictions"][0])
    json.dumps(d)


K, DELTA = 1.6, 0.1


def _sim_amplitude(y0: float, t_end: float = 110.0, dt: float = 4e-3) -> float:
    """RK4 of y = K/(s+1)^3 u, u = -relay_dead_zone(y); returns the late peak |y|."""
    A = np.array([[-1.0, 0, 0], [1.0, -1.0, 0], [0, 1.0, -1.0]])
    B = np.array([K, 0.0, 0.0])
    x = np.array([0.0, 0.0, y0])

    def f(x):
        y = x[2]
        u = -(np.sign(y) if abs(y) > DELTA else 0.0)
        return A @ x + B * u

    n = int(t_end / dt)
    peak = 0.0
    for k in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k * dt > t_end - 30:
            peak = max(peak, abs(x[2]))
    return peak


def test_two_intersections_classified_and_checked_by_simulation():
    G = linear_plant_loop([K], [1.0, 3.0, 3.0, 1.0])
    src = AnalyticSource(make_element("relay_dead_zone", amplitude=1.0, dead_zone=DELTA))
    est, miss = find_limit_cycles(G, src, {"amplitude": (0.101, 5.0), "omega": (0.3, 5.0)})
    assert miss is None and len(est) == 2
    small, large = sorted(est, key=lambda e: e.amplitude)
    # independent: G(j sqrt 3) = -K/8, so both roots solve N(A) = 8/K
    for e in (small, large):
        assert abs(e.omega - math.sqrt(3)) < 1e-8
        assert abs(float(df_relay_dead_zone(e.amplitude, 1.0, DELTA).real) - 8 / K) < 1e-9
    assert not small.stable and large.stable
    # the verdicts against the real loop: below the unstable cycle it dies out, above it the
    # motion grows to the stable one (DF amplitude within 15%)
    assert _sim_amplitude(0.8 * small.amplitude) < 1e-3
    grown = _sim_amplitude(1.4 * small.amplitude)
    assert abs(grown / large.amplitude - 1) < 0.15
    shrunk = _sim_amplitude(2.5 * large.amplitude)
    assert abs(shrunk / large.amplitude - 1) < 0.15


def test_no_intersection_is_a_result_with_a_reason():
    G = linear_plant_loop([1.0], [1.0, 1.0])  # 1/(s+1): never on the negative real axis
    src = AnalyticSource(make_element("relay"))
    est, miss = find_limit_cycles(G, src, {"amplitude": (0.01, 10.0), "omega": (0.01, 100.0)})
    assert est == [] and miss is not None
    assert "never" in miss.reason and "negative real axis" in miss.reason


def test_coulomb_pid_has_no_cycle():
    from lc_monitor.scenario import load_scenario

    r = predict_scenario(load_scenario("coulomb-pid"), inputs=("position",))
    assert not r.estimates and len(r.no_intersection) == 1
    assert r.no_intersection[0].reason


@pytest.mark.parametrize("box", [{"amplitude": (1.0, 1.0), "omega": (0.1, 1.0)},
                                 {"amplitude": (1.0, 2.0), "omega": (-1.0, 1.0)},
                                 {"amplitude": (1.0, 2.0)}])
def test_bad_box(box):
    G = linear_plant_loop([8.0], [1.0, 2.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="box"):
        find_limit_cycles(G, AnalyticSource(make_element("saturation")), box)


def test_cli_exit_2_with_one_line(tmp_path, capsys):
    from lc_monitor.app.cli import main

    assert main(["predict", "--scenario", "no-such-scenario"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no-such-scenario" in err[0]
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "plant:\n  ros__parameters:\n    friction: {model: coulomb, F_c: 0.0}\n"
        "lcsim:\n  ros__parameters:\n    linear_plant: {num: [8.0], den: [1.0, 2.0, 2.0, 1.0]}\n"
        "    nonlinearity: {model: saturation, limit: 1.0}\n"
        "    box: {amplitude: [5.0, 1.0], omega: [0.5, 3.0]}\n")
    assert main(["predict", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "box.amplitude" in err[0]
    bad.write_text(bad.read_text().replace("saturation", "nosuch").replace("[5.0, 1.0]", "[1, 5]"))
    assert main(["predict", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nosuch" in err[0]


def test_cli_json_and_plot(tmp_path, capsys):
    from lc_monitor.app.cli import main

    png = tmp_path / "n.png"
    assert main(["predict", "--scenario", "textbook-saturation", "--json", "--plot",
                 str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "textbook-saturation" and len(out["predictions"]) == 1
    assert png.stat().st_size > 1000


def test_eq23_root_is_not_passive_and_not_valid():
    """The printed eq. 23 has a root for the paper's loop, where its N would supply energy."""
    from lc_monitor.paper_audit import eq23_printed
    from lc_monitor.scenario import load_scenario

    sc = load_scenario("paper")
    r = predict_scenario(sc, inputs=("position",))
    (e,) = [e for e in r.estimates if e.method == "df-paper-eq23"]
    fp = sc.friction_params
    n = complex(eq23_printed(e.amplitude, F_s=fp["F_s"], Z_b=fp["Z_b"], out_of_range="nan"))
    assert n.imag < 0  # independent evaluation: the element generates energy per cycle
    # ... which this loop needs above w = sqrt(i/d), where Im G_x(jw) < 0
    assert e.omega > math.sqrt(sc.gains.i / sc.gains.d)
    assert e.passive is False and e.valid is False
    assert "not passive" in e.invalid_reason
    d = e.to_dict()
    assert d["passive"] is False and d["valid"] is False


def test_memoryless_saturation_root_is_passive_and_valid():
    from lc_monitor.scenario import load_scenario

    (e,) = predict_scenario(load_scenario("textbook-saturation")).estimates
    assert float(df_saturation(e.amplitude, 1.0).imag) == 0.0  # memoryless: Im N = 0
    assert e.passive is True and e.valid is True and e.invalid_reason == ""


def test_box_extended_when_the_closest_approach_is_on_its_edge():
    """canudas1995: in the default box the closest approach of G_x and -1/N sits at its
    omega_min edge; the extended box finds a closer one beyond that edge, inside the new box."""
    from lc_monitor.loop import scenario_loops
    from lc_monitor.predict import DEFAULT_BOX, table_source
    from lc_monitor.scenario import load_scenario

    sc = load_scenario("canudas1995")
    G = scenario_loops(sc, inputs=("position",))["position"]
    _, first = find_limit_cycles(G, table_source(sc.make_friction(), "position", DEFAULT_BOX),
                                 DEFAULT_BOX)
    assert first is not None and first.on_edge == "omega_min"
    (miss,) = predict_scenario(sc, inputs=("position",)).no_intersection
    assert miss.extensions >= 1 and miss.box["omega"][0] < DEFAULT_BOX["omega"][0]
    assert miss.on_edge is None
    assert miss.closest_omega < DEFAULT_BOX["omega"][0]  # just outside the original box
    assert miss.closest_residual < first.closest_residual
    # independent check of the reported closest point: |1 + G N| there is what it says
    n = table_source(sc.make_friction(), "position", miss.box).refine(miss.closest_amplitude,
                                                                      miss.closest_omega)[0]
    phi = abs(1 + complex(G(miss.closest_omega)) * n)
    assert phi == pytest.approx(miss.closest_residual, rel=1e-3)


def test_closest_approach_still_on_the_edge_is_named(tmp_path, capsys):
    """1/(s+1) with a relay: |1 + G N| > 1 everywhere and tends to 1 as A grows, so the closest
    approach stays on the amplitude_max edge however far the box is extended."""
    from lc_monitor.app.cli import main
    from lc_monitor.predict import BOX_EXTENSION_FACTOR, MAX_BOX_EXTENSIONS
    from lc_monitor.scenario import load_scenario

    f = tmp_path / "edge.yaml"
    f.write_text(
        "plant:\n  ros__parameters:\n    friction: {model: coulomb, F_c: 0.0}\n"
        "lcsim:\n  ros__parameters:\n    linear_plant: {num: [1.0], den: [1.0, 1.0]}\n"
        "    nonlinearity: {model: relay, amplitude: 1.0}\n"
        "    box: {amplitude: [0.1, 10.0], omega: [0.1, 10.0]}\n")
    (miss,) = predict_scenario(load_scenario(str(f))).no_intersection
    assert "amplitude_max" in miss.on_edge
    assert miss.box["amplitude"][1] == pytest.approx(
        10.0 * BOX_EXTENSION_FACTOR**MAX_BOX_EXTENSIONS)
    assert main(["predict", "--scenario", str(f), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "amplitude_max" in out["no_intersection"][0]["on_edge"]
    assert main(["predict", "--scenario", str(f)]) == 0
    line = capsys.readouterr().out.splitlines()[1]
    assert "[ON THE " in line and "amplitude_max" in line


def test_text_units_follow_the_loop(capsys):
    import re

    from lc_monitor.app.cli import main

    assert main(["predict", "--scenario", "textbook-saturation"]) == 0
    text = capsys.readouterr().out
    assert "A = 3.344," in text and not re.search(r"\bm\b", text)
    assert main(["predict", "--scenario", "paper", "--input", "position", "--no-eq23",
                 "--set", "plant.joint_type=revolute"]) == 0
    text = capsys.readouterr().out
    assert re.search(r"A = [0-9.]+ rad,", text) and not re.search(r"\bm\b", text)


def test_cli_json_has_orbit_and_stick_slip_sections(capsys):
    """lcsim predict --json: the exact orbit (as lcsim orbit finds it) and the stick-slip map
    with its error against it, beside the unchanged DF sections."""
    from lc_monitor.app.cli import main

    assert main(["predict", "--scenario", "canudas1995", "--input", "position", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert main(["orbit", "--scenario", "canudas1995", "--json"]) == 0
    orbit = json.loads(capsys.readouterr().out)
    assert out["orbit"]["method"] == "exact-orbit" and out["orbit"]["found"]
    assert out["orbit"]["period"] == pytest.approx(orbit["period"], rel=1e-9)
    assert out["orbit"]["amplitude"] == pytest.approx(orbit["amplitude"], rel=1e-9)
    ss = out["stick_slip"]
    assert ss["method"] == "stick-slip-map" and ss["found"]
    assert ss["error_vs_orbit"]["amplitude"] == pytest.approx(
        ss["amplitude"] / orbit["amplitude"] - 1, rel=1e-9)
    assert ss["error_vs_orbit"]["period"] == pytest.approx(ss["period"] / orbit["period"] - 1,
                                                           rel=1e-9)
    assert out["no_intersection"][0]["extensions"] >= 1
    assert main(["predict", "--scenario", "textbook-saturation", "--json"]) == 0
    tb = json.loads(capsys.readouterr().out)
    assert tb["orbit"] is None and tb["stick_slip"] is None
    assert tb["predictions"][0]["valid"] is True
