"""The better-than-DF method (lc_monitor.stickslip, stick-slip event map) against the exact
orbits of lc_monitor.orbit: exact in the limit it is derived for (stiction + Coulomb friction),
closer than the describing function (which has no solution) for the hunting scenarios, and
agreeing on "no cycle" for Coulomb friction."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest

from lc_monitor.loop import scenario_loops
from lc_monitor.orbit import find_orbit
from lc_monitor.predict import predict_scenario
from lc_monitor.scenario import config_dir, load_scenario
from lc_monitor.stickslip import stick_slip_cycle, stick_slip_levels


def _stribeck_scenario(tmp: Path, v_s: float) -> Path:
    # canudas1995's loop with a static Stribeck friction (same F_s, F_c) and a tiny v_s: as
    # v_s -> 0 it becomes exactly the stiction + Coulomb friction the map is derived for
    text = (config_dir() / "canudas1995.yaml").read_text()
    lines = [ln for ln in text.splitlines() if "sigma" not in ln.split(":")[0]]
    text = "\n".join(lines).replace("model: lugre", "model: stribeck")
    text = text.replace("v_s: 0.001", f"v_s: {v_s}")
    path = tmp / f"stribeck-{v_s}.yaml"
    path.write_text(text)
    return path


@functools.cache
def _orbit(name: str):
    return find_orbit(load_scenario(name))


def test_map_is_exact_for_stiction_plus_coulomb(tmp_path: Path) -> None:
    errs = []
    for v_s in (1e-4, 1e-5):
        sc = load_scenario(str(_stribeck_scenario(tmp_path, v_s)))
        ss = stick_slip_cycle(sc)
        orb = find_orbit(sc)
        assert ss.found and orb.found
        errs.append(max(abs(ss.amplitude / orb.amplitude - 1), abs(ss.period / orb.period - 1)))
        assert ss.stable is True and orb.stable is True
    # the exact orbit of the static Stribeck loop converges to the map as the dip sharpens
    assert errs[1] < 2e-3
    assert errs[1] < 0.5 * errs[0]


@pytest.mark.parametrize("name,limit", [("paper-lugre", 0.10), ("canudas1995", 0.10),
                                        ("paper", 0.25)])
def test_better_than_df_against_orbit(name: str, limit: float) -> None:
    sc = load_scenario(name)
    orb = _orbit(name)
    ss = stick_slip_cycle(sc)
    assert orb.found and ss.found
    err = max(abs(ss.amplitude / orb.amplitude - 1), abs(ss.period / orb.period - 1))
    assert err < limit
    # the single-sinusoid DF of the same friction (the one predict uses) has no solution at all
    # for this loop, for either input, and stays well away from one
    pred = predict_scenario(sc, paper_eq23=False)
    assert not pred.estimates
    assert {m.input for m in pred.no_intersection} == {"position", "velocity"}
    assert min(m.closest_residual for m in pred.no_intersection) > 0.05


def test_gx_matches_transfer_function() -> None:
    # the G_x the module docstring reasons with: s / (m s^3 + d s^2 + p s + i) at s = jw, and its
    # real and imaginary parts as stated there
    sc = load_scenario("paper")
    w = np.array([0.1, 1.0, 7.0])
    s = 1j * w
    g = sc.gains
    gx = scenario_loops(sc, inputs=("position",))["position"](w)
    assert np.allclose(gx, s / (sc.mass * s**3 + g.d * s**2 + g.p * s + g.i))
    D2 = (g.i - g.d * w**2) ** 2 + (g.p * w - sc.mass * w**3) ** 2
    assert np.allclose(gx.real, w**2 * (g.p - sc.mass * w**2) / D2)
    assert np.allclose(gx.imag, w * (g.i - g.d * w**2) / D2)


def test_coulomb_no_cycle_agrees_with_orbit() -> None:
    sc = load_scenario("coulomb-pid")
    ss = stick_slip_cycle(sc)
    assert not ss.found and "settles" in ss.reason
    assert stick_slip_levels(sc)[0] == stick_slip_levels(sc)[1]
    assert not _orbit("coulomb-pid").found


def test_symmetry_and_mean() -> None:
    # f_ext = 0: the cycle is odd-symmetric about the setpoint (stuck at r -/+ a)
    sc = load_scenario("canudas1995")
    ss = stick_slip_cycle(sc)
    lo, hi = ss.stick_positions
    assert lo + hi == pytest.approx(2 * sc.setpoint, abs=1e-9)
    assert ss.amplitude == pytest.approx(0.5 * (hi - lo))
    assert ss.omega == pytest.approx(2 * math.pi / ss.period)
    assert ss.period == pytest.approx(ss.stick_time + ss.slip_time)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="scan"):
        stick_slip_cycle(load_scenario("paper"), scan=3)
    with pytest.raises(ValueError, match="i=0"):
        stick_slip_cycle(load_scenario("paper", ["pid.i=0"]))
    with pytest.raises(ValueError, match="textbook"):
        stick_slip_cycle(load_scenario("textbook-saturation"))


def test_the_defective_case_propagates_a_uniform_grid_as_the_per_point_exponentials():
    # a huge mass clusters the slip eigenvalues: the modal form is refused (cond(V) > 1e8) and
    # the augmented matrix exponential is used; on the slip scan's uniform grid it is stepped
    from lc_monitor.stickslip import StickSlipMap, stick_slip_levels

    sc = load_scenario("paper", ["plant.mass=1.5e16"])
    mp = StickSlipMap(sc, *stick_slip_levels(sc))
    assert mp._modal(1.0) is None
    xi0 = np.array([-0.1, 0.0, 1.2])
    grid = 0.5 + mp.dt * np.arange(1, 513)
    stepped = mp.trajectory(1.0, xi0, grid)
    pointwise = np.array([mp.trajectory(1.0, xi0, np.array([t]))[:, 0] for t in grid]).T
    assert np.max(np.abs(stepped - pointwise)) <= 1e-12 * np.max(np.abs(pointwise))


def test_slip_scans_past_the_work_budget_are_refused_naming_the_time_scales():
    from lc_monitor.stickslip import stick_slip_cycle

    sc = load_scenario("paper", ["pid.d=1000"])
    # independent: the slip dynamics x' = A x of (y, v, I), fastest over slowest |eigenvalue|
    g, m = sc.gains, sc.mass
    lam = np.abs(np.linalg.eigvals(np.array([[0.0, 1.0, 0.0], [-g.p / m, -g.d / m, 1.0 / m],
                                             [-g.i, 0.0, 0.0]])))
    with pytest.raises(ValueError, match=r"refused: its slip scans passed 3e\+07") as err:
        stick_slip_cycle(sc)
    assert f"time scales are {lam.max() / lam.min():.3g} apart" in str(err.value)
