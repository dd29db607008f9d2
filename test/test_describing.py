"""Describing functions: analytic vs numerical (independent truths), passivity, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from lc_monitor.describing import (
    ELEMENT_NAMES,
    df_backlash,
    df_coulomb,
    make_element,
    numerical_df,
)

AMPS = np.geomspace(0.13, 25.0, 40)
CASES = [
    ("relay", {"amplitude": 2.0}),
    ("relay_hysteresis", {"amplitude": 1.5, "hysteresis": 0.1}),
    ("relay_dead_zone", {"amplitude": 1.0, "dead_zone": 0.1}),
    ("saturation", {"limit": 1.0, "slope": 2.0}),
    ("dead_zone", {"width": 0.1, "slope": 1.5}),
    ("backlash", {"width": 0.2}),
]


@pytest.mark.parametrize(("name", "params"), CASES)
def test_numerical_matches_analytic(name, params):
    el = make_element(name, **params)
    r = numerical_df(el, AMPS)
    exact = el.analytic(AMPS)
    rel = np.abs(r.N - exact) / np.abs(exact)
    assert np.all(r.periodic)
    assert rel.max() < 1e-6, (name, rel.max())


@pytest.mark.parametrize("name", ["coulomb", "viscous"])
@pytest.mark.parametrize("inp", ["position", "velocity"])
def test_friction_elements_both_inputs(name, inp):
    el = make_element(name)
    for w in (0.3, 4.0):
        r = numerical_df(el, AMPS, w, input=inp)
        exact = el.analytic(AMPS, w, input=inp)
        assert np.max(np.abs(r.N / exact - 1)) < 1e-6


def test_relay_harmonics_are_those_of_a_square_wave():
    r = numerical_df(make_element("relay"), [0.5, 3.0])
    # square wave: c_n = 4M/(n pi) for odd n
    np.testing.assert_allclose(r.harmonic_ratio, [[1 / 3, 1 / 5]] * 2, rtol=1e-6)


def test_coulomb_model_from_friction_plant():
    from friction_plant.models import make_model

    m = make_model("coulomb", F_c=0.7)
    A = np.geomspace(1e-3, 1.0, 12)
    for inp in ("position", "velocity"):
        r = numerical_df(m, A, 1.7, input=inp)
        exact = df_coulomb(A, 0.7, input=inp)
        assert np.max(np.abs(r.N / exact - 1)) < 1e-6


def _models():
    from friction_plant.models import MODEL_NAMES

    return MODEL_NAMES


@pytest.mark.parametrize("name", _models())
def test_passivity_sign_every_friction_model(name):
    """A dissipative element: ∮F dx = pi A a1 > 0 (position), ∮F v dt = pi A b1/w > 0 (velocity)."""
    from friction_plant.models import make_model

    m = make_model(name)
    A = np.array([2e-4, 3e-3, 0.05, 0.5])
    rp = numerical_df(m, A, 1.0, input="position", rtol=1e-4)
    assert np.all(rp.N.imag > 0), (name, rp.N)
    rv = numerical_df(m, A, 1.0, input="velocity", rtol=1e-4)
    assert np.all(rv.N.real > 0), (name, rv.N)


def test_velocity_input_is_the_same_motion():
    """v = A sin wt is x = (A/w) sin(wt - pi/2): N_v(A, w) = N_x(A/w, w)/(jw), any model."""
    from friction_plant.models import make_model

    m = make_model("lugre")
    A_v, w = np.array([1e-3, 0.02, 0.3]), 2.0
    nv = numerical_df(m, A_v, w, input="velocity", rtol=1e-6).N
    nx = numerical_df(m, A_v / w, w, input="position", rtol=1e-6).N
    np.testing.assert_allclose(nv, nx / (1j * w), rtol=1e-5)


def test_rate_dependent_model_depends_on_omega_and_independent_does_not():
    from friction_plant.models import make_model

    A = np.array([0.01, 0.1])
    lug = make_model("lugre")
    n1 = numerical_df(lug, A, 0.5, rtol=1e-6).N
    n2 = numerical_df(lug, A, 5.0, rtol=1e-6).N
    assert np.max(np.abs(n1 / n2 - 1)) > 1e-3
    dahl = make_model("dahl")
    assert dahl.rate_independent
    d1 = numerical_df(dahl, A, 0.5).N
    d2 = numerical_df(dahl, A, 5.0).N
    np.testing.assert_allclose(d1, d2, rtol=1e-8)


def test_vectorised_over_amplitude_and_frequency_matches_scalar_calls():
    el = make_element("viscous", c=2.0)
    A = np.array([[0.1], [1.0]])
    w = np.array([[0.5, 2.0, 8.0]])
    r = numerical_df(el, A, w, input="position")
    assert r.N.shape == (2, 3)
    np.testing.assert_allclose(r.N, 1j * 2.0 * np.broadcast_to(w, (2, 3)), rtol=1e-10)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"amplitude": [1.0, 0.0]}, "amplitude"),
        ({"amplitude": [-1.0]}, "amplitude"),
        ({"amplitude": [1.0], "omega": 0.0}, "omega"),
        ({"amplitude": [1.0], "input": "force"}, "input"),
        ({"amplitude": [1.0], "panels": 6}, "panels"),
        ({"amplitude": [1.0], "periodic_rtol": 0.0}, "periodic_rtol=0.0"),
    ],
)
def test_bad_numerical_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        numerical_df(make_element("relay"), **kwargs)


def test_bad_elements():
    with pytest.raises(ValueError, match="unknown nonlinearity 'sat'"):
        make_element("sat")
    with pytest.raises(ValueError, match="unknown parameter 'width'"):
        make_element("relay", width=1.0)
    with pytest.raises(ValueError, match="limit"):
        make_element("saturation", limit=-1.0)
    with pytest.raises(ValueError, match="A must be"):
        make_element("relay").analytic(0.0)
    assert set(ELEMENT_NAMES) >= {"relay", "saturation", "backlash", "coulomb"}


@pytest.mark.parametrize("input", ["position", "velocity"])
@pytest.mark.parametrize("omega", [0.1, 3.0])
def test_lugre_fixed_point_matches_stepping_to_periodicity(input, omega):
    # the affine fixed point over half a period (auto) against the general engine that steps
    # the model period by period until it repeats (second method); harmonics 3 and 5 too
    from friction_plant.models import make_model

    m = make_model("lugre", sigma2=0.5)
    A = np.geomspace(1e-4, 0.3, 7)
    fast = numerical_df(m, A, omega, input=input, rtol=1e-6)
    slow = numerical_df(m, A, omega, input=input, rtol=1e-10, method="step")
    assert np.max(np.abs(fast.N / slow.N - 1)) < 1e-6
    c1 = np.abs(slow.harmonics[:, :1])
    assert np.max(np.abs(fast.harmonics - slow.harmonics) / c1) < 1e-5
    assert fast.periodic.all() and fast.periods == 0 and np.all(fast.mean == 0.0)
    assert np.all(fast.error < 1e-6)


@pytest.mark.parametrize("omega", [0.1, 10.0])
def test_lugre_small_amplitude_is_its_linear_pre_slide(omega):
    # A -> 0: z = x to first order, so N -> sigma0 + jw (sigma1 + sigma2), off by O(sigma0 A/F_s)
    # (the |v| z term); the deviation is below that bound and linear in A. Small amplitudes
    # contract slowly (exp(-4 sigma0 A/g) per period): the fixed point has no settling to do.
    from friction_plant.models import make_model

    m = make_model("lugre")
    p = m.params
    want = p["sigma0"] + 1j * omega * (p["sigma1"] + p["sigma2"])
    A = np.array([1e-9, 1e-10])
    dev = np.abs(numerical_df(m, A, omega, rtol=1e-10).N / want - 1)
    assert np.all(dev < p["sigma0"] * A / p["F_s"])
    assert 9.0 < dev[0] / dev[1] < 11.0


def test_lugre_fast_reversal_is_resolved():
    # X w = 2.5 m/s: the Stribeck rise sits within 0.004 rad of the reversal, narrower than any
    # initial panel's first node; without the graded edges this was off by 1e-4 (Radau: truth)
    from friction_plant.models import make_model
    from lc_monitor.app.bench.df import lugre_radau_df
    from lc_monitor.scenario import load_scenario

    params = dict(load_scenario("paper-lugre").friction_params)
    truth = lugre_radau_df(params, 0.5, 5.0, rtol=1e-10)
    got = numerical_df(make_model("lugre", **params), [0.5], 5.0, rtol=1e-6).N[0]
    assert abs(got / truth - 1) < 1e-6


@pytest.mark.parametrize("omega", [1.0, 10.0])
def test_gms_all_sticking_is_its_spring_and_dampers(omega):
    # below the smallest slip displacement every element sticks: GMS is the linear spring
    # sum k_i = sigma0 with the damping sigma1 (sum of sigma1_i) and sigma2 in parallel
    from friction_plant.models import make_model

    m = make_model("gms")
    p = m.params
    got = numerical_df(m, [1e-6], omega, rtol=1e-9).N[0]
    want = p["sigma0"] + 1j * omega * (p["sigma1"] + p["sigma2"])
    assert abs(got / want - 1) < 1e-9


def test_gms_single_element_is_the_jenkins_element():
    # one element, flat Stribeck curve, instant slip: the elastic-perfectly-plastic (Jenkins)
    # element F = k (x - b(x)), b a backlash of width 2 F_c / k: N = k (1 - N_backlash)
    from friction_plant.models import make_model

    k, F_c = 3e4, 1.0
    g = make_model("gms", N=1, k_0=k, alpha_0=1.0, F_c=F_c, F_s=F_c, C=1e9, sigma1=0.0,
                   sigma2=0.0)
    A = np.geomspace(2e-5, 1e-2, 7)
    got = numerical_df(g, A, 1.0, rtol=1e-7).N
    want = k * (1.0 - df_backlash(A, width=2.0 * F_c / k))
    assert np.max(np.abs(got / want - 1)) < 1e-6


def test_bad_method():
    with pytest.raises(ValueError, match="method='fast'"):
        numerical_df(make_element("relay"), [1.0], method="fast")


@pytest.mark.parametrize("A", [2e-3, 0.07])
def test_lugre_numerical_df_matches_radau(A):
    # LuGre's z-ODE solved by scipy's Radau (rtol 1e-9) with the Fourier integrals: a second,
    # independent method (mostly pre-slide at 2 mm, gross sliding at 0.07 m)
    from friction_plant.models import make_model
    from lc_monitor.app.bench.df import lugre_radau_df
    from lc_monitor.scenario import load_scenario

    params = dict(load_scenario("paper-lugre").friction_params)
    truth = lugre_radau_df(params, A, 0.4, rtol=1e-9)
    got = numerical_df(make_model("lugre", **params), [A], 0.4, rtol=1e-6).N[0]
    assert abs(got / truth - 1) < 1e-6


def test_route_table_records_the_engine_of_every_point():
    from friction_plant.models import make_model
    from lc_monitor.describing.numerical import ROUTES, choose_route
    from lc_monitor.paper_audit import PAPER_PARAMS

    assert set(ROUTES) == {"lugre", "paper", "step", "python"}
    lugre = make_model("lugre")
    assert choose_route(lugre) == "lugre" and choose_route(lugre, "step") == "step"
    assert choose_route(make_element("relay"), "step") == "python"
    assert set(numerical_df(lugre, [1e-3, 0.1], 1.0).route.ravel()) == {"lugre"}
    assert set(numerical_df(lugre, [1e-3, 0.1], 1.0, method="step").route.ravel()) == {"step"}
    assert set(numerical_df(make_element("relay"), [0.5, 2.0]).route.ravel()) == {"python"}
    # the paper route solves the amplitudes that saturate (A well above 2 Z_b) and declines the
    # small ones to the stepping engine, which then gives exactly what method="step" gives
    paper = make_model("paper", **PAPER_PARAMS)
    A = np.array([2e-4, 5e-4, 0.01, 0.1])
    auto = numerical_df(paper, A, 0.4, rtol=1e-7)
    step = numerical_df(paper, A, 0.4, rtol=1e-7, method="step")
    assert list(auto.route) == ["step", "step", "paper", "paper"]
    declined = auto.route == "step"
    assert np.array_equal(auto.N[declined], step.N[declined])
    # the solved rows agree with the stepping engine to its accuracy, not bit for bit
    assert np.allclose(auto.N[~declined], step.N[~declined], rtol=1e-5)
    assert not np.array_equal(auto.N[~declined], step.N[~declined])
