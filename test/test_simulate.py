"""The in-process closed loop against independent truths.

- Frictionless loop: the sampled PID + mass equals the exact zero-order-hold recurrence of the
  double integrator, and stays within a derived bound of python-control's continuous closed loop,
  with first-order convergence in the control period.
- Friction scenarios: the qualitative facts (a cycle or none) and the measurement's consistency.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import n_samples, simulate

FRICTIONLESS = ["friction.model=coulomb", "friction.F_c=0.0"]


def _frictionless(period: float, duration: float = 12.0):
    s = load_scenario("paper", [*FRICTIONLESS, f"plant.control_period={period}"])
    return s, simulate(s, duration)


def _zoh_recurrence(s, n: int) -> np.ndarray:
    """Exact sampled loop: ZOH double integrator + the PID's documented difference equations."""
    m, T, r = s.mass, s.control_period, s.setpoint
    p, i, d = s.gains.p, s.gains.i, s.gains.d
    x = np.zeros(n)
    v = 0.0
    integral = 0.0
    u = 0.0  # u_0: the first sample only primes the PID (dt_0 = 0)
    for k in range(n - 1):
        if k > 0:
            integral += i * (r - x[k - 1]) * T
            u = p * (r - x[k]) + integral - d * v
        x[k + 1] = x[k] + T * v + 0.5 * T * T * u / m
        v += T * u / m
    return x


def test_frictionless_loop_equals_exact_zoh_recurrence() -> None:
    s, res = _frictionless(0.005)
    expected = _zoh_recurrence(s, len(res.t))
    np.testing.assert_allclose(res.x, expected, rtol=0, atol=1e-9)


def _continuous(s, t: np.ndarray) -> np.ndarray:
    m, p, i, d = s.mass, s.gains.p, s.gains.i, s.gains.d
    closed = control.tf([p, i], [m, d, p, i])  # X/R with derivative on measurement
    return control.forced_response(closed, T=t, U=np.full_like(t, s.setpoint)).outputs


def _error_bound(s, res) -> float:
    """Bound on max|x_sampled - x_cont| from the force error du(t) = u_held(t) - u_law(x(t)).

    The sampled loop is the continuous loop driven by du. Within a hold interval the law drifts
    by at most T*max|u'|; the left-rectangle integral differs from the exact one by at most
    i*(T/2)*TV(e) (TV the total variation of the error); and the first sample only primes the
    PID (u_0 = 0 instead of p*e_0 for one period). With g the closed-loop force-to-position
    impulse response, |dx| <= ||g||_1 * sup|du| + |p e_0| T max|g|.
    """
    m, p, i, d, T = s.mass, s.gains.p, s.gains.i, s.gains.d, s.control_period
    g = control.tf([1.0, 0.0], [m, d, p, i])
    tt = np.linspace(0.0, 40.0, 40001)
    resp = np.asarray(control.impulse_response(g, T=tt).outputs)
    l1 = float(np.sum(np.abs(resp)) * (tt[1] - tt[0]))
    udot = np.max(np.abs(np.diff(res.u[1:]))) / T
    tv_e = float(np.sum(np.abs(np.diff(res.x))))
    du = T * udot + i * 0.5 * T * tv_e
    first = abs(p * (s.setpoint - res.x[0])) * T * float(np.max(np.abs(resp)))
    return l1 * du + first


def test_frictionless_loop_tracks_the_continuous_loop_within_the_derived_bound() -> None:
    errors = []
    for period in (0.01, 0.005):
        s, res = _frictionless(period)
        cont = _continuous(s, res.t)
        err = float(np.max(np.abs(res.x - cont)))
        assert err <= _error_bound(s, res), (period, err)
        errors.append(err)
    # First order in the control period: halving T halves the deviation.
    assert 1.7 < errors[0] / errors[1] < 2.3


def test_sample_count_and_stamps_follow_the_convention() -> None:
    s = load_scenario("coulomb-pid")
    res = simulate(s, 1.0)
    assert len(res.t) == n_samples(1.0, s.control_period) == 201
    assert np.all(np.diff(res.stamp_ns) == s.control_period_ns)
    assert res.u[0] == 0.0


def test_bad_duration_is_rejected() -> None:
    s = load_scenario("coulomb-pid")
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="duration"):
            simulate(s, bad)


def test_simulation_is_deterministic() -> None:
    s = load_scenario("paper-lugre")
    a = simulate(s, 5.0)
    b = simulate(s, 5.0)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)


def _lugre_sampled_loop_with_solve_ivp(s, duration: float, rtol: float) -> np.ndarray:
    """The same sampled-PID + LuGre loop, integrated independently by scipy's LSODA."""
    from scipy.integrate import solve_ivp

    fp = s.friction_params
    s0, s1, s2 = fp["sigma0"], fp["sigma1"], fp["sigma2"]
    fc, fs, vs, delta = fp["F_c"], fp["F_s"], fp["v_s"], fp.get("delta", 2.0)
    m, T = s.mass, s.control_period
    p, i, d, r = s.gains.p, s.gains.i, s.gains.d, s.setpoint

    def rhs(_t: float, y: np.ndarray, u: float) -> list[float]:
        _x, v, z = y
        g = fc + (fs - fc) * np.exp(-abs(v / vs) ** delta)
        zdot = v - s0 * abs(v) * z / g
        return [v, (u - (s0 * z + s1 * zdot + s2 * v)) / m, zdot]

    n = n_samples(duration, T)
    y = np.array([s.x0, s.v0, 0.0])
    xs = np.empty(n)
    integral, u = 0.0, 0.0
    for k in range(n):
        xs[k] = y[0]
        if k > 0:  # the PID law as documented in lc_pid.pid (left-rectangle integral)
            integral += i * (r - xs[k - 1]) * T
            u = p * (r - y[0]) + integral - d * y[1]
        if k < n - 1:
            sol = solve_ivp(rhs, (0.0, T), y, method="LSODA", rtol=rtol, atol=rtol * 1e-2,
                            args=(u,), max_step=0.01)
            y = sol.y[:, -1]
    return xs


def test_paper_lugre_cycle_agrees_with_an_independent_solve_ivp_integration() -> None:
    from lc_monitor.measure import measure_limit_cycle

    s = load_scenario("paper-lugre")
    duration = 100.0
    ours = simulate(s, duration)
    ref_x = _lugre_sampled_loop_with_solve_ivp(s, duration, rtol=1e-7)
    a = measure_limit_cycle(ours.t, ours.x, cycles=3)
    b = measure_limit_cycle(ours.t, ref_x, cycles=3)
    assert a.amplitude is not None and b.amplitude is not None
    assert a.amplitude == pytest.approx(b.amplitude, rel=5e-3)
    assert a.period == pytest.approx(b.period, rel=5e-3)
    assert a.amplitude > 0.01  # it is a real hunting cycle, not numerical noise


@pytest.mark.parametrize(("name", "expected"), [
    ("coulomb-pid", False), ("canudas1995", True), ("paper-lugre", True),
])
def test_which_scenarios_hunt(name: str, expected: bool) -> None:
    from lc_monitor.measure import measure_limit_cycle

    s = load_scenario(name)
    res = simulate(s)
    lc = measure_limit_cycle(res.t, res.x)
    assert lc.detected is expected, lc


# ------------------------------------------------------------------------------ work budget
def test_an_absurd_run_is_refused_before_any_work_with_its_estimate() -> None:
    import math

    from lc_monitor.simulate import simulation_cost

    s = load_scenario("paper")
    # independent count: samples k = 0..N-1 of T, each ceil(T / h) substeps, 64 B per sample
    samples, substeps, nbytes = simulation_cost(s, 200.0)
    assert samples == 40001 and substeps == 40001 * math.ceil(0.005 / 1e-4)
    assert nbytes == 64 * 40001
    with pytest.raises(ValueError, match=r"2e\+11 samples, 1.19e\+04 GiB of arrays"):
        simulate(s, 1e9)
    fine = load_scenario("paper", ["plant.substep=1e-8"])
    with pytest.raises(ValueError, match=r"is 2e\+10 substeps \(limit 2e\+09\)"):
        simulate(fine, 200.0)


def test_a_diverging_loop_is_reported_not_passed_to_the_plant() -> None:
    s = load_scenario("paper", ["pid.p=1e15"])
    with pytest.raises(ValueError, match="the closed loop diverged at t = "):
        simulate(s, 10.0)


def test_progress_lines_on_a_stderr_that_is_not_a_terminal(monkeypatch, capsys) -> None:
    from lc_monitor import simulate as sim

    monkeypatch.setattr(sim, "PROGRESS_EVERY", 0.0)
    report = sim.stderr_progress()  # pytest's captured stderr is not a terminal
    assert report is not None
    simulate(load_scenario("paper"), 1.0, progress=report)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) >= 50 and all(ln.startswith("lcsim: simulating: t = ") for ln in lines)
