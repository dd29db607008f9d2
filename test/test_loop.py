"""Loop models: G_x/G_v against python-control's own feedback and a direct sampled simulation."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from lc_monitor.loop import linear_plant_loop, pid_loop, sampled_pid_loop

W = np.array([0.05, 0.39, 1.0, 2.35, 7.0])


@pytest.mark.parametrize("inp", ["position", "velocity"])
def test_continuous_pid_loop_equals_feedback_of_plant_and_pid(inp):
    m, p, i, d = 1.7, 3.0, 4.0, 6.0
    plant = ct.tf([1.0], [m, 0.0, 0.0])  # force -> x
    pid = ct.tf([d, p, i], [1.0, 0.0])  # (d s^2 + p s + i)/s acting on x
    gx = ct.feedback(plant, pid)  # X = -G_x F
    ref = gx(1j * W) * (1j * W if inp == "velocity" else 1.0)
    np.testing.assert_allclose(pid_loop(m, p, i, d, input=inp)(W), ref, rtol=1e-12)


def test_paper_loop_quadrants():
    g = pid_loop(1.0, 3.0, 4.0, 6.0)
    z = g(np.geomspace(1e-3, 1e3, 4000))
    # G_x never enters the open upper-left quadrant (where -1/N of a passive element with b1>0 is)
    assert not np.any((z.real < 0) & (z.imag > 0))
    assert g(2.35).real < 0 and g(2.35).imag < 0


def test_derivative_is_exact():
    for g in (pid_loop(1.0, 3.0, 4.0, 6.0), sampled_pid_loop(1.0, 3.0, 4.0, 6.0, 0.01),
              pid_loop(1.0, 3.0, 4.0, 6.0, derivative_filter=0.05)):
        h = 1e-6
        fd = (g(W + h) - g(W - h)) / (2 * h)
        np.testing.assert_allclose(g.derivative(W), fd, rtol=1e-6)


def test_sampled_tends_to_continuous_at_first_order():
    g = pid_loop(1.0, 3.0, 4.0, 6.0)
    e1 = np.max(np.abs(sampled_pid_loop(1.0, 3.0, 4.0, 6.0, 1e-2)(W) / g(W) - 1))
    e2 = np.max(np.abs(sampled_pid_loop(1.0, 3.0, 4.0, 6.0, 1e-3)(W) / g(W) - 1))
    assert 7 < e1 / e2 < 13


@pytest.mark.parametrize("tf_", [0.0, 0.05])
def test_sampled_loop_matches_a_simulation_with_the_real_pid(tf_):
    """Drive the sampled loop (lc_pid.Pid + exact ZOH mass) with a held sinusoidal force
    and compare the steady x_k phasor with -G(e^{jwT})."""
    from lc_pid.pid import Pid, PidGains

    m, T, w = 1.0, 0.05, 1.3
    pid = Pid(PidGains(p=3.0, i=4.0, d=6.0, derivative_filter_time_constant=tf_))
    x = v = 0.0
    n = 6000
    xs = np.empty(n)
    for k in range(n):
        xs[k] = x
        u = pid.update(0.0, x, 0.0 if k == 0 else T, measurement_rate=v)
        f = np.sin(w * k * T)
        a = (u - f) / m
        x, v = x + T * v + 0.5 * T * T * a, v + T * a
    k = np.arange(n // 2, n)
    basis = np.column_stack([np.sin(w * k * T), np.cos(w * k * T), np.ones(k.size)])
    bs, bc, _ = np.linalg.lstsq(basis, xs[k], rcond=None)[0]
    measured = bs + 1j * bc  # x_k = Im(X e^{jwkT}) for F = Im(e^{jwkT})
    g = sampled_pid_loop(m, 3.0, 4.0, 6.0, T, derivative_filter=tf_)(w)
    assert abs(measured - (-g)) < 1e-6 * abs(g)


def test_linear_plant_and_bad_values():
    g = linear_plant_loop([8.0], [1.0, 2.0, 2.0, 1.0])
    assert abs(g(np.sqrt(2.0)) - (-8.0 / 3.0)) < 1e-12
    with pytest.raises(ValueError, match="mass"):
        pid_loop(0.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="input"):
        pid_loop(1.0, 1.0, 1.0, 1.0, input="force")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="control_period"):
        sampled_pid_loop(1.0, 1.0, 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="den"):
        linear_plant_loop([1.0], [0.0])


def _evaluate_written(text: str, s: complex) -> complex:
    """Evaluate a polynomial as format_polynomial writes it, by reading the text back (an
    independent parser: implicit products, superscript powers, signs between terms)."""
    sup = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹", "0123456789")
    total = 0j
    for raw in text.replace(" - ", " + -").split(" + "):
        neg = raw.startswith("-")
        body = raw[1:] if neg else raw
        if "s" in body:
            coef, _, power = body.partition("s")
            value = (float(coef) if coef else 1.0) * s ** (int(power.translate(sup)) if power
                                                           else 1)
        else:
            value = float(body)
        total += -value if neg else value
    return total


@pytest.mark.parametrize("coef", [
    [1.0, 2.0, 2.0, 1.0], [8.0], [-1.0, 0.0, 0.5], [2.5, -3.0, 0.0, 0.0], [1.0, 0.0],
    [0.001234, 10.0, -1.0, 7.0, 0.0, 12.0, -1.0, 1.0, 2.0, 3.0, 4.0],
])
def test_format_polynomial_reads_back_as_the_same_polynomial(coef):
    from lc_monitor.loop import format_polynomial

    text = format_polynomial(coef)
    for s in (0.7 + 0.3j, -1.9 + 2.0j):
        assert _evaluate_written(text, s) == pytest.approx(np.polyval(coef, s), rel=1e-3)
    assert "[" not in text and "1s" not in text.replace("0.001s", "")  # no lists, no "1s"


def test_transfer_function_formula_of_the_loops():
    from lc_monitor.loop import format_transfer_function

    # the pid loop's own coefficients, written out: s / (m s³ + d s² + p s + i), monic
    assert pid_loop(2.0, 3.0, 4.0, 6.0).formula == "G_x(s) = 0.5s / (s³ + 3s² + 1.5s + 2)"
    assert pid_loop(1.0, 3.0, 4.0, 6.0, input="velocity").formula == \
        "G_v(s) = s² / (s³ + 6s² + 3s + 4)"
    assert linear_plant_loop([8.0], [1.0, 2.0, 2.0, 1.0]).label == "H(s) = 8 / (s³ + 2s² + 2s + 1)"
    assert format_transfer_function([1.0], [1.0]) == "1"
    with pytest.raises(ValueError, match="finite"):
        format_transfer_function([np.nan], [1.0])
