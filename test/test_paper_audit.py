"""The paper model's DF: closed form vs the numerical DF of the plant's model; printed eqs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from lc_monitor import paper_audit as P

A_BOTH = np.concatenate([np.geomspace(1e-4, 9.9e-4, 5), [1e-3], np.geomspace(1.01e-3, 1.0, 9)])


def _model(**kw):
    from friction_plant.models import make_model

    return make_model("paper", **kw)


def test_closed_form_idealised_vs_numerical():
    from lc_monitor.describing import numerical_df

    m = _model(F_s=1.0, F_c=1.0, Z_b=1e-3, sigma=0.0, tau=0.0)
    n = numerical_df(m, A_BOTH, 1.0).N
    c = P.closed_form(A_BOTH, F_s=1.0, Z_b=1e-3)
    assert np.max(np.abs(n / c - 1)) < 1e-6


@pytest.mark.parametrize("method", ["auto", "step"])
@pytest.mark.parametrize("w", [0.3927, 2.35])
def test_closed_form_full_model_vs_numerical(w, method):
    # both numerical methods: events and quadrature (auto, where it saturates) and stepping
    from lc_monitor.describing import numerical_df

    p = dict(P.PAPER_PARAMS, tau=0.0)
    n = numerical_df(_model(**p), A_BOTH, w, method=method).N
    c = P.closed_form(A_BOTH, w, F_s=p["F_s"], F_c=p["F_c"], Z_b=p["Z_b"], v_s=p["v_s"],
                      sigma=p["sigma"])
    assert np.max(np.abs(n / c - 1)) < 1e-6


def test_bessel_series_against_quadrature():
    for k, us in [(3.0, 1.2), (62.0, 0.2), (400.0, 0.07), (7000.0, 0.02)]:
        ref = quad(lambda u, k=k: np.sin(k - k * np.cos(u)) * np.cos(u), 0, us,
                   epsabs=1e-14, epsrel=1e-13, limit=200)[0]
        assert abs(P._bessel_B(k, us) - ref) < 1e-12


def test_closed_form_coulomb_limit():
    # Z_b -> 0 with F_c = F_s: N -> j 4 F_s / (pi A) (Coulomb, position input)
    A = np.array([0.05, 0.5])
    c = P.closed_form(A, F_s=2.0, Z_b=1e-9)
    np.testing.assert_allclose(c, 1j * 4 * 2.0 / (np.pi * A), rtol=1e-3)


def test_printed_eq23_is_eq21_and_eq19_over_A():
    A = np.array([0.002, 0.0787, 0.093, 0.5])
    n = P.eq23_printed(A, F_s=1.0, Z_b=1e-3)
    b1 = P.eq21_printed(A, F_s=1.0, Z_b=1e-3)
    a1 = P.eq19_printed(A, F_s=1.0, Z_b=1e-3)
    np.testing.assert_allclose(n, (b1 + 1j * a1) / A, rtol=1e-14)
    # literal transcription of the printed formula at the paper's predicted amplitude
    a, zb = 0.0787, 1e-3
    r = np.sqrt(1 - zb**2 / a**2)
    x = r - np.sqrt(32) * zb * np.sin(a * np.pi * r / (4 * zb)) / (a * np.pi)
    assert np.isclose(n[1], 4 * zb / (a**2 * np.pi) + 1j * 4 * x / (a**2 * np.pi), rtol=1e-14)


def test_printed_imaginary_part_is_one_over_A_too_large():
    A = np.array([0.0787, 0.093, 0.3])
    ratio = P.eq23_printed(A, F_s=1.0, Z_b=1e-3).imag / P.closed_form(A, F_s=1.0, Z_b=1e-3).imag
    np.testing.assert_allclose(ratio * A, 1.0, rtol=0.05)


def test_printed_formula_turns_active_near_two_Z_b():
    A = np.linspace(1.5e-3, 3e-3, 50)
    assert np.any(P.eq23_printed(A, F_s=1.0, Z_b=1e-3).imag < 0)
    assert np.all(P.closed_form(A, F_s=1.0, Z_b=1e-3).imag > 0)


def test_paper_omega_needs_an_active_element():
    n = P.required_N(2.35)
    assert n.imag < 0  # a1 < 0: the element would have to generate energy


def test_audit_rows_and_text():
    rows = P.audit_rows()
    assert len(rows) == 2
    for r in rows:
        assert r.ratio_imag_printed_to_ideal > 5
        assert abs(r.numerical_N - r.model_N) / abs(r.model_N) < 0.1  # tau = 0.002 is small
    text = P.audit_text(rows)
    assert "N/m^2" in text and "2.35" in text


def test_event_driven_rejects_what_it_cannot_solve():
    kw = dict(F_s=1.0, F_c=0.6, Z_b=1e-3, v_s=0.01, sigma=100.0)
    with pytest.raises(ValueError, match="tau"):
        P.event_driven(0.1, 0.4, tau=0.0, **kw)
    with pytest.raises(ValueError, match="A="):
        P.event_driven(5e-4, 0.4, tau=0.002, **kw)


def test_bad_inputs():
    with pytest.raises(ValueError, match="A must be"):
        P.closed_form([0.0], F_s=1.0, Z_b=1e-3)
    with pytest.raises(ValueError, match="tau"):
        P.closed_form([0.1], 1.0, tau=0.002)
    with pytest.raises(ValueError, match="omega is required"):
        P.closed_form([0.1], F_c=0.6)
    with pytest.raises(ValueError, match="A > Z_b"):
        P.eq23_printed([5e-4], F_s=1.0, Z_b=1e-3)
    with pytest.raises(ValueError, match="Z_b"):
        P.eq23_printed([0.1], F_s=1.0, Z_b=0.0)



@pytest.mark.parametrize("input", ["position", "velocity"])
def test_events_and_quadrature_match_stepping(input):
    # auto (events + quadrature where the cycle saturates, stepping below) against the stepping
    # engine over amplitudes on both sides of Z_b; harmonics 3, 5 and the mean too
    from lc_monitor.describing import numerical_df

    m = _model(**P.PAPER_PARAMS)
    A = A_BOTH * (0.4 if input == "velocity" else 1.0)
    fast = numerical_df(m, A, 0.4, input=input, rtol=1e-7)
    slow = numerical_df(m, A, 0.4, input=input, rtol=1e-10, method="step")
    assert np.max(np.abs(fast.N / slow.N - 1)) < 1e-7
    c1 = np.abs(slow.harmonics[:, :1])
    assert np.max(np.abs(fast.harmonics - slow.harmonics) / c1) < 1e-7
    assert np.max(np.abs(fast.mean - slow.mean)) < 1e-9 and fast.periodic.all()


def test_events_and_quadrature_at_a_slow_lag():
    # w tau = 0.5: the lag does not forget within a stroke, so the fixed point in the reversal
    # force carries e^-S terms; event_driven (Radau on the lag) is the truth
    from lc_monitor.describing import numerical_df

    p = dict(P.PAPER_PARAMS, tau=0.5)
    truth = P.event_driven(0.0034, 1.0, **{k: p[k] for k in ("F_s", "F_c", "Z_b", "v_s",
                                                            "sigma", "tau")})
    got = numerical_df(_model(**p), [0.0034], 1.0, rtol=1e-8).N[0]
    assert abs(got / truth - 1) < 1e-10


@pytest.mark.parametrize("method", ["auto", "step"])
@pytest.mark.parametrize("A", [0.02, 0.2])
def test_numerical_df_with_lag_matches_event_driven_solution(A, method):
    # tau > 0 has no closed form: an independent event-driven solution is the truth
    from friction_plant.models import make_model
    from lc_monitor.describing import numerical_df

    p = dict(P.PAPER_PARAMS)
    assert p["tau"] > 0
    truth = P.event_driven(A, 0.4, **{k: p[k] for k in ("F_s", "F_c", "Z_b", "v_s", "sigma",
                                                          "tau")})
    got = numerical_df(make_model("paper", **p), [A], 0.4, rtol=1e-8, method=method).N[0]
    assert abs(got / truth - 1) < 1e-8


def test_lag_split_is_exact_for_quadratic_forcing():
    import math

    from lc_monitor.describing.stepping import _lag_split

    tau, F0 = 0.002, 0.7

    def g(t: float) -> float:
        return 0.3 + 2.0 * t - 40.0 * t * t

    for dt in (0.0006, 0.003, 0.05, 5.0):
        exact = math.exp(-dt / tau) * F0 + quad(
            lambda s, dt=dt: math.exp(-(dt - s) / tau) * g(s) / tau, 0.0, dt, epsabs=1e-15,
            epsrel=1e-13, limit=200, points=[max(0.0, dt - 10 * tau)])[0]
        b, d1, d2 = _lag_split(tau, dt)
        assert 0.0 < b < dt and 0.0 <= d2 <= d1 <= dt
        F1 = g(dt - d1) + (F0 - g(dt - d1)) * math.exp(-(dt - b) / tau)
        F2 = g(dt - d2) + (F1 - g(dt - d2)) * math.exp(-b / tau)
        assert F2 == pytest.approx(exact, rel=1e-12, abs=1e-12)


def test_eq23_of_huge_amplitudes_warns_of_nothing_and_is_its_limit() -> None:
    # issue 16: numpy overflow warnings reached the user's terminal (friction.Z_b=1e300)
    import warnings

    a = np.array([0.5, 2.0, 1e150, 1e200, 1e300]) * 1.0  # below Z_b, then above it
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        n = P.eq23_printed(a, F_s=1.0, Z_b=1.0, out_of_range="nan")
    assert np.isnan(n[0])
    # the truth for A >> Z_b: N -> (4 F_s Z_b + 4 F_s A i) / (pi A^2) -> 0, magnitude ~ 4/(pi A)
    assert abs(n[2]) <= 2 * 4.0 / (np.pi * 1e150) and n[4] == 0
