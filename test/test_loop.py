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
