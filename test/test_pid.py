"""Tests of the PID core against hand-computed sequences and exact formulas."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lc_pid.pid import STATE_FIELDS, Pid, PidGains


def _run(pid: Pid, errs: list[float], dt: float) -> list[float]:
    """Feed setpoint 0 and measurement -e (so error = e), no rate; first call primes."""
    out = [pid.update(0.0, -errs[0], 0.0)]
    out += [pid.update(0.0, -e, dt) for e in errs[1:]]
    return out


# ----------------------------------------------------------------------------- gains validation


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"p": -1.0}, "p=-1.0"),
        ({"i": math.nan}, "i=nan"),
        ({"d": math.inf}, "d=inf"),
        ({"u_clamp_min": 1.0, "u_clamp_max": 1.0}, "u_clamp_min=1.0, u_clamp_max=1.0"),
        ({"u_clamp_min": 2.0, "u_clamp_max": -2.0}, "u_clamp_min=2.0"),
        ({"u_clamp_max": math.nan}, "u_clamp_max=nan"),
        ({"antiwindup_strategy": "clamp"}, "antiwindup_strategy='clamp'"),
        ({"derivative_on": "velocity"}, "derivative_on='velocity'"),
        ({"tracking_time_constant": -0.1}, "tracking_time_constant=-0.1"),
        ({"derivative_filter_time_constant": -1.0}, "derivative_filter_time_constant=-1.0"),
        (
            {"p": 0.0, "d": 0.0, "antiwindup_strategy": "back_calculation"},
            "tracking_time_constant=0.0",
        ),
    ],
)
def test_gains_reject_bad_values_naming_them(kwargs: dict, needle: str) -> None:
    base = {"p": 1.0, "i": 1.0, "d": 1.0} | kwargs
    with pytest.raises(ValueError, match=re.escape(needle)):
        PidGains(**base)


def test_gains_frozen_and_default_tracking_constant() -> None:
    g = PidGains(p=3.0, i=4.0, d=6.0)
    with pytest.raises(AttributeError):
        g.p = 1.0  # type: ignore[misc]
    assert g.effective_tracking_time_constant == pytest.approx(math.sqrt(6.0 / 4.0))
    assert PidGains(p=3.0, i=4.0, d=0.0).effective_tracking_time_constant == 0.75
    g2 = PidGains(p=3.0, i=4.0, d=6.0, tracking_time_constant=0.2)
    assert g2.effective_tracking_time_constant == 0.2


# ----------------------------------------------------------------------------- basic law


def test_paper_law_with_measured_rate() -> None:
    """u_k = p e_k + i sum_{j<k} e_j dt - d v_k (left-rectangle integral of the held error)."""
    g = PidGains(p=3.0, i=4.0, d=6.0)
    pid = Pid(g)
    rng = np.random.default_rng(1)
    xs, vs = rng.normal(size=20), rng.normal(size=20)
    dts = rng.uniform(0.001, 0.01, size=20)
    dts[0] = 0.0
    sp = 1.0
    acc = 0.0
    for k in range(20):
        u = pid.update(sp, xs[k], dts[k], measurement_rate=vs[k])
        if k == 0:
            assert u == 0.0
            continue
        acc += (sp - xs[k - 1]) * dts[k]
        assert u == pytest.approx(3.0 * (sp - xs[k]) + 4.0 * acc - 6.0 * vs[k], rel=1e-12)


def test_integral_of_constant_error_is_exact_ramp() -> None:
    pid = Pid(PidGains(p=0.0, i=2.0, d=0.0))
    out = _run(pid, [0.5] * 11, 0.1)
    # after k steps of 0.1 s: i * e * t = 2 * 0.5 * 0.1 k
    np.testing.assert_allclose(out, [0.1 * k for k in range(11)], rtol=1e-12, atol=1e-15)


def test_clamps() -> None:
    pid = Pid(PidGains(p=10.0, i=0.0, d=0.0, u_clamp_min=-1.0, u_clamp_max=2.0))
    pid.update(0.0, 0.0, 0.0)
    assert pid.update(1.0, 0.0, 0.01) == 2.0
    assert pid.update(-1.0, 0.0, 0.01) == -1.0
    assert pid.update(0.05, 0.0, 0.01) == pytest.approx(0.5)


# ----------------------------------------------------------------------------- anti-windup


def test_no_antiwindup_hand_sequence() -> None:
    # p=1, i=1, clamp [-1, 1], dt=1, errors 2, 2, -1, -1
    # I: 0, 2, 4, 3 ; v = e + I: 2, 4, 3, 2 ; u clipped: (primed 0), 1, 1, 1
    pid = Pid(PidGains(p=1.0, i=1.0, d=0.0, u_clamp_min=-1.0, u_clamp_max=1.0))
    assert _run(pid, [2.0, 2.0, -1.0, -1.0], 1.0) == [0.0, 1.0, 1.0, 1.0]
    assert pid.integral == 3.0


def test_back_calculation_hand_sequence() -> None:
    # p=1, i=1, Tt=0.5, clamp [-1,1], dt=0.5, errors e0..e4 = 2, 2, 2, -1, -1
    # k=1: I1 = 0 + 0.5*(1*2) (first interval: previous sample is the priming one, u0=v0=0)
    #      = 1.0; v1 = 2 + 1 = 3; u1 = 1
    # k=2: I2 = 1 + 0.5*(2 + (1 - 3)/0.5) = 1 + 0.5*(2 - 4) = 0.0; v2 = 2 + 0 = 2; u2 = 1
    # k=3: I3 = 0 + 0.5*(2 + (1 - 2)/0.5) = 0 + 0.5*(2 - 2) = 0.0; v3 = -1 + 0 = -1; u3 = -1
    # k=4: I4 = 0 + 0.5*(-1 + 0) = -0.5; v4 = -1.5; u4 = -1
    pid = Pid(
        PidGains(
            p=1.0,
            i=1.0,
            d=0.0,
            u_clamp_min=-1.0,
            u_clamp_max=1.0,
            antiwindup_strategy="back_calculation",
            tracking_time_constant=0.5,
        )
    )
    out = []
    integrals = []
    for k, e in enumerate([2.0, 2.0, 2.0, -1.0, -1.0]):
        out.append(pid.update(0.0, -e, 0.0 if k == 0 else 0.5))
        integrals.append(pid.integral)
    assert out == [0.0, 1.0, 1.0, -1.0, -1.0]
    assert integrals == [0.0, 1.0, 0.0, 0.0, -0.5]
    # Without anti-windup the integral would be 0, 1, 2, 3, 2.5: windup removed.


def test_conditional_integration_hand_sequence() -> None:
    # p=1, i=1, clamp [-1,1], dt=1, errors 0.5, 0.5, 0.5, -2, -2
    # k=1: prev (primed) not clamped -> I1 = 0.5; v1 = 1.0; u1 = 1 (not clamped: v == u)
    # k=2: prev not clamped -> I2 = 1.0; v2 = 1.5; u2 = 1 (clamped)
    # k=3: prev clamped and e2*v2 > 0 -> frozen, I3 = 1.0; v3 = -2 + 1 = -1; u3 = -1
    # k=4: prev not clamped (v3 == u3) -> I4 = 1 + (-2) = -1; v4 = -3; u4 = -1
    pid = Pid(
        PidGains(
            p=1.0,
            i=1.0,
            d=0.0,
            u_clamp_min=-1.0,
            u_clamp_max=1.0,
            antiwindup_strategy="conditional_integration",
        )
    )
    out, integ = [], []
    for k, e in enumerate([0.5, 0.5, 0.5, -2.0, -2.0]):
        out.append(pid.update(0.0, -e, 0.0 if k == 0 else 1.0))
        integ.append(pid.integral)
    assert out == [0.0, 1.0, 1.0, -1.0, -1.0]
    assert integ == [0.0, 0.5, 1.0, 1.0, -1.0]


def test_conditional_integration_integrates_when_error_leaves_saturation() -> None:
    # clamped high, but error negative: integrate (error pulls out of saturation)
    pid = Pid(
        PidGains(
            p=10.0,
            i=1.0,
            d=0.0,
            u_clamp_min=-1.0,
            u_clamp_max=1.0,
            antiwindup_strategy="conditional_integration",
        )
    )
    pid.update(0.0, 0.0, 0.0)
    pid.set_state(np.array([5.0, 0.1, 0.0, 0.0, 1.0, 4.0, 0.0, 1.0]))  # e_prev = -0.1, v_prev=4
    pid.update(0.0, 0.1, 1.0)
    assert pid.integral == pytest.approx(5.0 - 0.1)


# ----------------------------------------------------------------------------- dt rules, NaN


def test_dt_zero_returns_last_command_and_keeps_state() -> None:
    pid = Pid(PidGains(p=2.0, i=1.0, d=0.5))
    pid.update(1.0, 0.0, 0.0)
    u = pid.update(1.0, 0.2, 0.01)
    s = pid.get_state()
    assert pid.update(5.0, -3.0, 0.0, measurement_rate=7.0) == u
    np.testing.assert_array_equal(pid.get_state(), s)


@pytest.mark.parametrize("dt", [-1e-9, -1.0, math.nan, math.inf])
def test_bad_dt_raises(dt: float) -> None:
    pid = Pid(PidGains(p=1.0, i=0.0, d=0.0))
    with pytest.raises(ValueError, match="dt"):
        pid.update(0.0, 0.0, dt)


@pytest.mark.parametrize("bad", ["setpoint", "measurement", "measurement_rate"])
def test_non_finite_input_never_becomes_a_command(bad: str) -> None:
    g = PidGains(p=3.0, i=4.0, d=6.0)
    pid, ref = Pid(g), Pid(g)
    for p in (pid, ref):
        p.update(1.0, 0.0, 0.0, measurement_rate=0.0)
        p.update(1.0, 0.1, 0.01, measurement_rate=0.5)
    args = {"setpoint": 1.0, "measurement": 0.2, "measurement_rate": 0.3} | {bad: math.nan}
    u_last = pid.command
    u = pid.update(args["setpoint"], args["measurement"], 0.01, args["measurement_rate"])
    assert u == u_last
    assert pid.rejected == 1 and pid.last_rejected
    # The skipped 0.01 s is integrated on the next good sample: same as one call with dt=0.02.
    u = pid.update(1.0, 0.3, 0.01, measurement_rate=0.2)
    assert not pid.last_rejected
    assert u == ref.update(1.0, 0.3, 0.02, measurement_rate=0.2)


# ----------------------------------------------------------------------------- derivative


def test_derivative_on_measurement_vs_error_on_setpoint_step() -> None:
    """A setpoint step kicks the error derivative by d*Δs/dt and not the measurement one."""
    kw = {"p": 0.0, "i": 0.0, "d": 2.0}
    pm = Pid(PidGains(**kw, derivative_on="measurement"))
    pe = Pid(PidGains(**kw, derivative_on="error"))
    for p in (pm, pe):
        p.update(0.0, 0.0, 0.0)
        p.update(0.0, 0.01, 0.1)
    # measurement moves 0.01 -> 0.03 in 0.1 s while the setpoint jumps 0 -> 1
    um, ue = pm.update(1.0, 0.03, 0.1), pe.update(1.0, 0.03, 0.1)
    assert um == pytest.approx(-2.0 * 0.02 / 0.1)
    assert ue == pytest.approx(2.0 * (1.0 - 0.02) / 0.1)
    # with the measured rate: -d v, and on error (Δs/dt - v)
    pm2 = Pid(PidGains(**kw, derivative_on="measurement"))
    pe2 = Pid(PidGains(**kw, derivative_on="error"))
    for p in (pm2, pe2):
        p.update(0.0, 0.0, 0.0, measurement_rate=0.0)
    assert pm2.update(1.0, 0.03, 0.1, measurement_rate=0.4) == pytest.approx(-0.8)
    assert pe2.update(1.0, 0.03, 0.1, measurement_rate=0.4) == pytest.approx(2.0 * (10.0 - 0.4))


def test_backward_difference_matches_rate_for_a_ramp() -> None:
    """On x = c t the differenced derivative equals the exact one, -d c."""
    pid = Pid(PidGains(p=0.0, i=0.0, d=3.0))
    pid.update(0.0, 0.0, 0.0)
    t = 0.0
    for dt in (0.01, 0.03, 0.002):
        t += dt
        assert pid.update(0.0, 0.7 * t, dt) == pytest.approx(-3.0 * 0.7, rel=1e-9)


@pytest.mark.parametrize("dt", [0.001, 0.02, 0.5])
def test_filter_step_response_is_exact_first_order(dt: float) -> None:
    """Rate steps to r at k=1: F_k = -r (1 - exp(-t_k/Tf)) exactly (ZOH discretisation)."""
    tf, r, d = 0.05, 2.0, 1.5
    pid = Pid(PidGains(p=0.0, i=0.0, d=d, derivative_filter_time_constant=tf))
    pid.update(0.0, 0.0, 0.0, measurement_rate=0.0)
    for k in range(1, 40):
        u = pid.update(0.0, 0.0, dt, measurement_rate=r)
        assert u == pytest.approx(-d * r * (1.0 - math.exp(-k * dt / tf)), rel=1e-12, abs=1e-15)


def test_filter_converges_to_unfiltered_for_small_tf() -> None:
    g0 = PidGains(p=1.0, i=1.0, d=1.0)
    g1 = PidGains(p=1.0, i=1.0, d=1.0, derivative_filter_time_constant=1e-9)
    a, b = Pid(g0), Pid(g1)
    rng = np.random.default_rng(3)
    a.update(0.0, 0.0, 0.0)
    b.update(0.0, 0.0, 0.0)
    for x in rng.normal(size=10):
        assert a.update(1.0, x, 0.01) == pytest.approx(b.update(1.0, x, 0.01), rel=1e-9)


# ----------------------------------------------------------------------------- state, gains


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=1, max_value=30), st.integers(min_value=0, max_value=2**31))
def test_get_set_state_restarts_exactly(n_split: int, seed: int) -> None:
    g = PidGains(
        p=3.0,
        i=4.0,
        d=6.0,
        u_clamp_min=-1.0,
        u_clamp_max=1.5,
        antiwindup_strategy="back_calculation",
        derivative_filter_time_constant=0.02,
    )
    rng = np.random.default_rng(seed)
    n = 40
    xs, vs, dts = rng.normal(size=n), rng.normal(size=n), rng.uniform(0.0, 0.02, size=n)
    xs[n_split // 2] = math.nan  # a rejected sample inside the run
    a = Pid(g)
    out_a = [a.update(1.0, xs[k], dts[k], measurement_rate=vs[k]) for k in range(n)]
    b = Pid(g)
    for k in range(n_split):
        b.update(1.0, xs[k], dts[k], measurement_rate=vs[k])
    s = b.get_state()
    assert s.shape == (len(STATE_FIELDS),)
    c = Pid(g)
    c.set_state(s)
    out_c = [c.update(1.0, xs[k], dts[k], measurement_rate=vs[k]) for k in range(n_split, n)]
    assert out_c == out_a[n_split:]


def test_set_state_validates() -> None:
    pid = Pid(PidGains(p=1.0, i=1.0, d=1.0))
    with pytest.raises(ValueError, match="s must hold"):
        pid.set_state(np.zeros(3))
    with pytest.raises(ValueError, match="s must hold"):
        pid.set_state(np.full(len(STATE_FIELDS), math.nan))


def test_set_gains_changing_i_is_bumpless() -> None:
    pid = Pid(PidGains(p=1.0, i=2.0, d=0.0))
    pid.update(1.0, 0.0, 0.0)
    pid.update(1.0, 0.5, 0.1)
    pid.set_gains(PidGains(p=1.0, i=20.0, d=0.0))
    i_before = pid.integral
    # next command: p e + old integral + new i * e_prev * dt
    assert pid.update(1.0, 0.5, 0.1) == pytest.approx(0.5 + i_before + 20.0 * 0.5 * 0.1)
    with pytest.raises(ValueError, match="gains"):
        pid.set_gains({"p": 1.0})  # type: ignore[arg-type]


def test_reset_clears_state() -> None:
    pid = Pid(PidGains(p=1.0, i=1.0, d=1.0))
    pid.update(1.0, 0.0, 0.0)
    pid.update(1.0, 0.2, 0.1)
    pid.reset()
    np.testing.assert_array_equal(pid.get_state(), np.zeros(len(STATE_FIELDS)))


def test_first_call_with_positive_dt_has_no_kick_and_no_integral() -> None:
    """Without an earlier sample nothing is differenced or integrated on the first call."""
    pid = Pid(PidGains(p=2.0, i=5.0, d=3.0))
    assert pid.update(1.0, 0.25, 0.1) == pytest.approx(2.0 * 0.75)
    assert pid.integral == 0.0
    # from the second call on: integral of the held first error, backward difference
    u = pid.update(1.0, 0.35, 0.1)
    assert u == pytest.approx(2.0 * 0.65 + 5.0 * 0.75 * 0.1 - 3.0 * (0.35 - 0.25) / 0.1)


def test_joint_pid_dt_from_integer_stamps_joint_by_name_and_reset_on_backwards_stamp() -> None:
    from lc_pid.pid import JointPid

    gains = PidGains(p=3.0, i=4.0, d=0.5)
    jp = JointPid(Pid(gains), "j2", setpoint=1.0)
    ref = Pid(gains)
    ns = [0, 5_000_000, 10_000_000, 17_000_000]  # a late sample: dt from the stamps, not k
    xs = [0.1, 0.2, 0.35, 0.4]
    prev = None
    for n, x in zip(ns, xs, strict=True):
        dt = 0.0 if prev is None else (n - prev) * 1e-9
        prev = n
        want = ref.update(1.0, x, dt, measurement_rate=-x)
        assert jp.update(n, ("j1", "j2"), (9.0, x), (9.0, -x)) == want
    assert jp.notices == []
    assert jp.update(20_000_000, ("j1",), (0.0,), (0.0,)) is None  # not our joint
    assert jp.update(20_000_000, ("j2",), (0.0,), ()) is None       # no velocity for it
    assert len(jp.notices) == 2
    jp.notices.clear()
    # the plant restarted: stamps go back; the controller restarts primed at dt = 0
    assert jp.update(0, ("j2",), (0.3,), (0.0,)) == 0.0
    assert jp.notices == ["joint_states stamp went backwards: controller reset"]
    assert jp.pid.integral == 0.0
    ref2 = Pid(gains)
    ref2.update(1.0, 0.3, 0.0, measurement_rate=0.0)
    # another joint and setpoint from the next sample on
    jp.joint, jp.setpoint = "j1", 2.0
    want = ref2.update(2.0, 0.5, 0.005, measurement_rate=0.1)
    assert jp.update(5_000_000, ("j1", "j2"), (0.5, 0.3), (0.1, 0.0)) == want


def test_joint_pid_holds_the_command_for_bad_inputs_and_never_integrates_them() -> None:
    from lc_pid.pid import JointPid

    gains = PidGains(p=3.0, i=4.0, d=0.5)
    jp = JointPid(Pid(gains), "j", setpoint=1.0)
    ref = Pid(gains)
    assert jp.update(0, ("j",), (0.1,), (0.0,)) == ref.update(1.0, 0.1, 0.0, measurement_rate=0.0)
    u1 = jp.update(5_000_000, ("j",), (0.2,), (0.1,))
    assert u1 == ref.update(1.0, 0.2, 0.005, measurement_rate=0.1)
    state = jp.pid.get_state().tolist()
    for x, v in ((math.nan, 0.0), (0.0, math.inf), (1e308, 0.0), (0.0, -1e300)):
        assert jp.update(10_000_000, ("j",), (x,), (v,)) == u1  # held
    assert len(jp.notices) == 4 and all("command held" in t for t in jp.notices)
    assert jp.pid.integral == state[0]
    assert jp.update(10_000_000, ("j",), (0.3,), (0.1, 0.2)) is None  # mismatched arrays
    assert jp.update(10_000_000, (), (), ()) is None                  # empty
    # a duplicate stamp: dt = 0, the last command, no state change
    assert jp.update(10_000_000, ("j",), (0.9,), (0.0,)) == u1
    # the good sample after the bad ones integrates their time too (dt carried over)
    assert jp.update(15_000_000, ("j",), (0.3,), (0.1,)) == ref.update(
        1.0, 0.3, 0.010, measurement_rate=0.1)
    assert not jp.set_setpoint(math.nan) and not jp.set_setpoint(1e300) and jp.setpoint == 1.0
    assert jp.set_setpoint(2.0) and jp.setpoint == 2.0


def test_joint_pid_a_stray_old_stamp_is_undone_when_the_old_timeline_goes_on() -> None:
    from lc_pid.pid import JointPid

    gains = PidGains(p=3.0, i=4.0, d=0.5)
    jp, ref = JointPid(Pid(gains), "j", setpoint=1.0), Pid(gains)
    for k in range(4):
        want = ref.update(1.0, 0.1 * k, 0.0 if k == 0 else 0.005, measurement_rate=0.0)
        assert jp.update(k * 5_000_000, ("j",), (0.1 * k,), (0.0,)) == want
    jp.update(0, ("j",), (7.0,), (0.0,))  # a stray zero stamp: reset (it might be a restart)
    # the old timeline goes on: state restored, dt from the old last stamp (no 20 ms kick)
    want = ref.update(1.0, 0.4, 0.005, measurement_rate=0.0)
    assert jp.update(20_000_000, ("j",), (0.4,), (0.0,)) == want
    assert jp.pid.get_state().tolist() == ref.get_state().tolist()
    assert any("restored" in t for t in jp.notices)


def test_pid_overflowing_command_keeps_the_state_and_returns_the_last_command() -> None:
    pid = Pid(PidGains(p=1e308, i=1e308, d=0.0))
    assert pid.update(0.0, 0.0, 0.0) == 0.0
    assert pid.update(0.0, 0.5, 0.005) == -0.5e308
    state = pid.get_state().tolist()
    assert pid.update(0.0, -3.0, 0.005) == -0.5e308  # 3e308 overflows: held
    assert pid.last_rejected and pid.rejected == 1
    assert pid.get_state().tolist() == state


def test_joints_pid_each_joint_is_bit_for_bit_its_lone_loop() -> None:
    from lc_pid.pid import JointPid, JointsPid

    gains = {"a": PidGains(p=3.0, i=4.0, d=0.5), "b": PidGains(p=10.0, i=0.0, d=2.0),
             "c": PidGains(p=1.0, i=9.0, d=0.0, u_clamp_min=-0.5, u_clamp_max=0.5)}
    setpoints = {"a": 1.0, "b": -0.3, "c": 0.2}
    arm = JointsPid([JointPid(Pid(gains[j]), j, setpoints[j]) for j in gains])
    lone = {j: JointPid(Pid(gains[j]), j, setpoints[j]) for j in gains}
    names = ("c", "x", "a", "b")  # another order, and a joint nobody controls
    rng = np.random.default_rng(3)
    ns = 0
    for k in range(200):
        ns += int(rng.integers(4_000_000, 6_000_000))
        if k == 120:
            ns -= 50_000_000  # a stamp that goes back: every loop resets alike
        pos, vel = tuple(rng.normal(size=4)), tuple(rng.normal(size=4))
        if k == 50:
            pos = (math.nan, *pos[1:])  # a bad value for joint c: only c holds its command
        got = arm.update(ns, names, pos, vel)
        assert got == [lone[j].update(ns, names, pos, vel) for j in gains]
        for j in gains:
            assert arm.loops[list(gains).index(j)].pid.get_state().tolist() == \
                lone[j].pid.get_state().tolist()
    texts = list(arm.notices)
    assert sum("went backwards" in t for t in texts) == 1  # once, not once per joint
    assert any("of joint 'c'" in t and "command held" in t for t in texts)


def test_joints_pid_a_sample_without_every_joint_is_ignored_by_every_loop() -> None:
    from lc_pid.pid import JointPid, JointsPid

    g = PidGains(p=2.0, i=1.0, d=0.0)
    arm = JointsPid([JointPid(Pid(g), "a", 1.0), JointPid(Pid(g), "b", 1.0)])
    assert arm.update(0, ("a", "b"), (0.0, 0.0), (0.0, 0.0)) == [0.0, 0.0]
    before = [loop.pid.get_state().tolist() for loop in arm.loops]
    assert arm.update(5_000_000, ("a",), (0.5,), (0.0,)) is None
    assert arm.update(5_000_000, ("a", "b"), (0.5, 0.5), (0.0,)) is None
    assert [loop.pid.get_state().tolist() for loop in arm.loops] == before
    assert arm.notices == ["joint_states without joint 'b': ignored",
                           "joint_states with 2 names, 2 positions and 1 velocities: ignored"]
    with pytest.raises(ValueError, match="distinct"):
        JointsPid([JointPid(Pid(g), "a"), JointPid(Pid(g), "a")])
