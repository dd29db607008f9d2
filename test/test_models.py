"""Friction models against independent truths: formulas, steady states, stiffness, passivity."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from friction_plant.models import MODEL_NAMES, make_model


def _stribeck_formula(v, F_c, F_s, v_s, delta, visc):
    return np.sign(v) * (F_c + (F_s - F_c) * np.exp(-((np.abs(v) / v_s) ** delta))) + visc * v


def _drive(model, x, dt, state=None):
    """Drive one element along positions ``x`` (velocity by finite difference); return forces."""
    s = model.initial_state(batch=1, x0=x[0]) if state is None else state
    f = np.empty(len(x) - 1)
    for i in range(1, len(x)):
        v = (x[i] - x[i - 1]) / dt
        f[i - 1] = model.step(s, x[i : i + 1], np.array([v]), dt)[0]
    return f, s


# ------------------------------------------------------------------------------- static maps
V = np.array([-2.0, -0.3, -1e-3, -2e-4, 3e-4, 1e-3, 5e-3, 0.7, 3.0])


@pytest.mark.parametrize("delta", [0.5, 1.0, 2.0, 3.0])
def test_static_maps_equal_their_formulas(delta):
    p = dict(F_c=0.8, F_s=1.3, v_s=2e-3, delta=delta, sigma=0.25)
    for name in ("stribeck", "karnopp"):
        m = make_model(name, **p, **({"Dv": 1e-4} if name == "karnopp" else {}))
        s = m.initial_state(batch=len(V))
        f = m.step(s, np.zeros(len(V)), V, 1e-3)
        np.testing.assert_allclose(f, _stribeck_formula(V, *_args(p)), rtol=1e-13)
        np.testing.assert_allclose(m.steady_state_force(V), f, rtol=1e-13)
    c = make_model("coulomb", F_c=0.8, sigma=0.25)
    f = c.step(c.initial_state(batch=len(V)), np.zeros(len(V)), V, 1e-3)
    np.testing.assert_allclose(f, 0.8 * np.sign(V) + 0.25 * V, rtol=1e-14)


def _args(p):
    return (p["F_c"], p["F_s"], p["v_s"], p["delta"], p["sigma"])


def test_static_models_at_rest_return_documented_value():
    # v == 0 (and Karnopp inside its band) returns 0: the minimum-norm element of the stick set
    for name in ("coulomb", "stribeck"):
        m = make_model(name)
        assert m.step(m.initial_state(batch=1), [0.0], [0.0], 1e-3)[0] == 0.0
    k = make_model("karnopp", Dv=1e-3)
    f = k.step(k.initial_state(batch=3), np.zeros(3), np.array([-9e-4, 0.0, 9e-4]), 1e-3)
    assert np.all(f == 0.0)


# ------------------------------------------------------------------------- steady-state forces
@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("lugre", {}),
        ("lugre", {"delta": 1.0, "sigma1": 0.0, "sigma2": 2.0}),
        ("gms", {}),
        ("gms", {"N": 7, "C": 3e3}),
        ("dahl", {"exponent": 1.0}),
        ("dahl", {"exponent": 0.5}),
        ("dahl", {"exponent": 2.5}),
        ("paper", {}),
        ("paper", {"tau": 0.0}),
    ],
)
@pytest.mark.parametrize("v", [-0.05, -2e-3, 5e-4, 1e-3, 0.2])
def test_dynamic_models_reach_the_sliding_curve(name, params, v):
    m = make_model(name, **params)
    p = m.params
    if name == "dahl":
        expected = math.copysign(p["F_c"], v)
    elif name == "paper":
        expected = float(_stribeck_formula(v, p["F_c"], p["F_s"], p["v_s"], 2.0, 0.0))
    else:
        expected = float(
            _stribeck_formula(v, p["F_c"], p["F_s"], p["v_s"], p["delta"], p["sigma2"])
        )
    # slide far enough for every internal state to settle: >= 50 relaxation lengths
    dist = 60.0 * max(p.get("F_s", p.get("F_c")) / p.get("sigma0", 1e5), p.get("Z_b", 0.0))
    dist = max(dist, abs(v) * 60.0 * max(p.get("tau", 0.0), 1.0 / p.get("C", 1e30)))
    if name == "dahl" and p["exponent"] > 1.0:
        # algebraic approach: 1 - |F|/F_c = ((ex - 1) sigma0 x / F_c)^(1/(1-ex)) < 1e-9
        ex = p["exponent"]
        dist = (1e-9 ** (1.0 - ex)) / (ex - 1.0) * p["F_c"] / p["sigma0"]
    n = 4000
    dt = dist / abs(v) / n
    s = m.initial_state(batch=1)
    x = 0.0
    f = 0.0
    for _ in range(n):
        x += v * dt
        f = m.step(s, [x], [v], dt)[0]
    assert f == pytest.approx(expected, rel=1e-7)
    np.testing.assert_allclose(m.steady_state_force(v), expected, rtol=1e-12)


# -------------------------------------------------------------------------- pre-slide stiffness
@pytest.mark.parametrize(
    ("name", "params", "stiffness"),
    [
        ("lugre", {"sigma0": 1e5}, 1e5),
        ("lugre", {"sigma0": 3e3, "F_s": 2.0, "F_c": 0.5}, 3e3),
        ("dahl", {"sigma0": 2e4}, 2e4),
        ("dahl", {"sigma0": 2e4, "exponent": 0.5}, 2e4),
        ("gms", {"sigma0": 5e4}, 5e4),
        ("paper", {"F_s": 1.0, "Z_b": 1e-3}, math.pi * 1.0 / (2 * 1e-3)),
        ("paper", {"F_s": 2.5, "Z_b": 4e-4, "F_c": 1.0}, math.pi * 2.5 / (2 * 4e-4)),
    ],
)
def test_preslide_stiffness_at_tiny_displacement(name, params, stiffness):
    m = make_model(name, **params)
    F_s = m.breakaway_force
    dx = 1e-7 * F_s / stiffness  # a tiny fraction of the pre-slide range
    s = m.initial_state(batch=1)
    m.step(s, [dx], [dx / 1.0], 1.0)  # slowly: the damping terms are negligible
    f_rest = m.step(s, [dx], [0.0], 1.0)[0]  # at rest: the elastic force only
    assert f_rest / dx == pytest.approx(stiffness, rel=1e-5)


def test_paper_stiffness_is_the_same_on_every_outer_branch():
    m = make_model("paper", tau=0.0)
    k = m.preslide_stiffness
    s = m.initial_state(batch=1)
    # slide to the right, then reverse: a new outermost branch from the sliding force
    for x in np.linspace(0.0, 5e-3, 200)[1:]:
        m.step(s, [x], [0.01], 1e-3)
    f0 = s[0, 1]
    dx = 1e-10
    f1 = m.step(s, [5e-3 - dx], [-1e-7], 1e-3)[0]
    f_end = s[0, 1]
    assert (f0 - f_end) / dx == pytest.approx(k, rel=1e-5)
    # the step's mean force: trapezoid of the branch plus the pre-slide damping sigma v
    assert f1 == pytest.approx(0.5 * (f0 + f_end) + m.params["sigma"] * -1e-7, rel=1e-13)


# ------------------------------------------------------------------------------------ passivity
def _closed_smooth_path(waypoints, dt, per_segment=60):
    """0 -> waypoints -> 0 joined by half-cosine segments: velocity continuous and zero at
    every reversal, as for a mass (an abrupt reversal at speed is not a motion a mass makes)."""
    pts = [0.0, *waypoints, 0.0]
    s = (np.arange(per_segment) + 1.0) / per_segment
    xs, vs = [np.zeros(1)], [np.zeros(1)]
    for a, b in itertools.pairwise(pts):
        xs.append(a + (b - a) * 0.5 * (1.0 - np.cos(np.pi * s)))
        vs.append((b - a) * 0.5 * np.pi * np.sin(np.pi * s) / (per_segment * dt))
    return np.concatenate(xs), np.concatenate(vs)


_PASSIVITY_SCALE = {
    "coulomb": 1e-2, "stribeck": 1e-2, "karnopp": 1e-2, "dahl": 3e-5, "lugre": 3e-5,
    "gms": 3e-5, "paper": 2e-3,
}


def _closed_polyline(waypoints, dt, per_segment=60):
    """The same waypoints joined by straight segments: abrupt reversals at full speed."""
    pts = [0.0, *waypoints, 0.0]
    segs = [np.linspace(a, b, per_segment, endpoint=False) for a, b in itertools.pairwise(pts)]
    x = np.concatenate([*segs, [0.0]])
    return x, np.concatenate([[0.0], np.diff(x) / dt])


@pytest.mark.parametrize("name", MODEL_NAMES)
@pytest.mark.parametrize("path", [_closed_smooth_path, _closed_polyline])
@settings(max_examples=15, deadline=None, derandomize=True)
@given(
    waypoints=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=6),
    dt=st.sampled_from([1e-4, 1e-3, 1e-2]),
)
def test_passivity_over_closed_displacement_cycles(name, path, waypoints, dt):
    m = make_model(name)
    x, v = path([w * _PASSIVITY_SCALE[name] for w in waypoints], dt)
    f = m.drive(m.initial_state(), x[1:], v[1:], dt)  # == stepping sample by sample (tested)
    work = float(np.sum(f * np.diff(x)))  # friction work = sum of mean force times displacement
    scale = m.breakaway_force * float(np.sum(np.abs(np.diff(x))))
    assert work >= -1e-9 * scale


# ------------------------------------------------------------------------------ batch == single
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_batch_step_equals_looped_single_steps(name):
    m = make_model(name)
    rng = np.random.default_rng(7)
    B, n = 6, 300
    scale = 5e-3 if name in ("coulomb", "stribeck", "karnopp", "paper") else 5e-5
    xs = np.cumsum(rng.normal(0.0, scale / 10, size=(n, B)), axis=0)
    dts = rng.uniform(1e-4, 2e-3, size=n)
    S = m.initial_state(batch=B)
    singles = [m.initial_state() for _ in range(B)]
    prev = np.zeros(B)
    for k in range(n):
        v = (xs[k] - prev) / dts[k]
        fb = m.step(S, xs[k], v, dts[k])
        for b in range(B):
            fs = m.step(singles[b], xs[k, b], v[b], dts[k])
            assert fs.shape == ()
            assert float(fs) == fb[b]
        prev = xs[k]
    np.testing.assert_array_equal(S, np.stack(singles))


def test_step_rejects_a_wrong_state_shape():
    m = make_model("lugre")
    with pytest.raises(ValueError, match="state"):
        m.step(np.zeros((3, 2)), np.zeros(3), np.zeros(3), 1e-3)


# ---------------------------------------------------------------------------- paper hysteresis
def _paper_cycles(m, A, cycles=3, n=4000):
    t = np.linspace(0.0, cycles, cycles * n + 1)
    x = A * np.sin(2 * np.pi * t)
    dt = t[1] - t[0]
    s = m.initial_state(batch=1)
    f = np.empty(len(t))
    f[0] = 0.0
    sliding = np.zeros(len(t), dtype=bool)
    ends = np.empty(len(t))
    ends[0] = 0.0
    for i in range(1, len(t)):
        v = 2 * np.pi * A * np.cos(2 * np.pi * t[i])
        f[i] = m.step(s, x[i : i + 1], np.array([v]), dt)[0]
        ends[i] = s[0, 1]
        sliding[i] = s[0, 2] == 1.0
    return x, f, ends, sliding, n


def test_paper_large_amplitude_loop_closes_after_one_cycle_and_saturates():
    m = make_model("paper", F_s=1.0, F_c=0.6, Z_b=1e-3, sigma=0.0, tau=0.0)
    A = 3e-3
    _, _, ends, sliding, n = _paper_cycles(m, A)
    np.testing.assert_allclose(ends[n : 2 * n + 1], ends[2 * n : 3 * n + 1], rtol=0, atol=1e-12)
    assert sliding[n : 2 * n].any()
    assert np.max(np.abs(ends)) == pytest.approx(1.0, abs=1e-12)  # F_ss <= F_s when sigma = 0


def test_paper_loop_area_equals_the_analytic_dissipation():
    # F_c = F_s, sigma = tau = 0: outer branch from -F_s spans 2 Z_b and 2 F_s, then F = F_s,
    # so one cycle dissipates 4 F_s (A - 2 Z_b + 4 Z_b / pi) (integral of the sine branch).
    F_s, Z_b, A, n = 1.3, 1e-3, 2.5e-3, 20000
    m = make_model("paper", F_s=F_s, F_c=F_s, Z_b=Z_b, sigma=0.0, tau=0.0)
    t = np.linspace(0.0, 2.0, 2 * n + 1)
    x = A * np.sin(2 * np.pi * t)
    f = m.drive(m.initial_state(), x[1:], 2 * np.pi * A * np.cos(2 * np.pi * t[1:]), t[1])
    area = float(np.sum(f[n:] * np.diff(x[n:])))
    assert area == pytest.approx(4 * F_s * (A - 2 * Z_b + 4 * Z_b / math.pi), rel=1e-7)


def test_paper_small_amplitude_never_reaches_stiction():
    m = make_model("paper")
    x, _, ends, sliding, n = _paper_cycles(m, 0.6e-3)
    assert not sliding.any()
    assert np.max(np.abs(ends)) < m.params["F_s"] * math.sin(0.6 * math.pi / 2) + 1e-12
    # virgin curve F_s sin(x / Z_b pi/2) on the first quarter cycle
    q = slice(1, n // 4)
    np.testing.assert_allclose(ends[q], np.sin(x[q] / 1e-3 * math.pi / 2), rtol=1e-12)
    # steady: the second and third cycle coincide
    np.testing.assert_allclose(ends[n : 2 * n + 1], ends[2 * n : 3 * n + 1], atol=1e-12)


def _path_forces(m, path, state=None):
    """Drive along straight segments (50 points each); return the end-of-segment forces."""
    s = m.initial_state(batch=1) if state is None else state
    out = []
    for a, b in itertools.pairwise(path):
        for xx in np.linspace(a, b, 50)[1:]:
            m.step(s, [xx], [np.sign(b - a) * 1e-6], 1e-3)
            out.append(s[0, 1])
    return np.array(out), s


def _segments(path, per=50):
    xs = np.concatenate([np.linspace(a, b, per)[1:] for a, b in itertools.pairwise(path)])
    pairs = list(itertools.pairwise(path))
    vs = np.concatenate([np.full(per - 1, np.sign(b - a) * 1e-6) for a, b in pairs])
    return xs, vs


def test_drive_equals_stepping_one_sample_at_a_time():
    m = make_model("paper")
    path = [0.0, 2e-3, 1e-3, 1.5e-3, -3e-3, 0.1e-3]
    xs, vs = _segments(path)
    s1 = m.initial_state()
    f1 = m.drive(s1, xs, vs, 1e-3)
    s2 = m.initial_state(batch=1)
    f2 = np.array([m.step(s2, xs[k : k + 1], vs[k : k + 1], 1e-3)[0] for k in range(len(xs))])
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_array_equal(s1, s2[0])


@pytest.mark.parametrize("depth", [1, 2, 3])
def test_paper_wiping_out_returns_to_the_outer_branch(depth):
    m = make_model("paper", F_s=1.0, F_c=0.6, Z_b=1e-3)
    # start from gross sliding to the left, reverse at -3 Z_b: the outer branch goes right
    base = [0.0, -3e-3]
    _, s_ref = _path_forces(m, base)
    s_nest = s_ref.copy()
    probe = -3e-3 + 1.6e-3
    # reference: straight along the outer branch to the probe point
    ref, _ = _path_forces(m, [-3e-3, probe], s_ref)
    # nested reversals: up, down, up, ... each inner loop smaller, then past the first reversal
    path = [-3e-3]
    hi, lo = -3e-3 + 1.2e-3, -3e-3 + 0.2e-3
    for _ in range(depth):
        path += [hi, lo]
        hi -= 0.3e-3
        lo += 0.2e-3
    path.append(probe)
    nest, s_nest = _path_forces(m, path, s_nest)
    assert nest[-1] == pytest.approx(ref[-1], abs=1e-9)
    info = m.describe_state(s_nest[0])
    assert len(info["stack"]) == 1  # all inner loops wiped out


def test_paper_inner_loop_on_the_virgin_curve_returns_to_it_exactly():
    m = make_model("paper", F_s=1.2, Z_b=2e-3)
    _f, s = _path_forces(m, [0.0, 1e-3, 0.3e-3, -0.2e-3, 0.6e-3, 1.6e-3])
    # past both reversals the force is back on the virgin curve F_s sin(x / Z_b pi/2)
    assert s[0, 1] == pytest.approx(1.2 * math.sin(1.6e-3 / 2e-3 * math.pi / 2), abs=1e-12)
    # the virgin point is not a reversal point: the first reversal heads for -F_s, not for 0
    _g, s2 = _path_forces(m, [0.0, 1e-3, 0.0])
    assert s2[0, 1] < -1e-3


def test_paper_no_force_drift_under_small_oscillations_about_a_bias():
    m = make_model("paper")
    s = m.initial_state()
    bias, amp = 0.3e-3, 0.05e-3
    xs, vs = _segments([0.0, bias])
    m.drive(s, xs, vs, 1e-3)
    xs, vs = _segments([bias, bias + amp, bias - amp, bias])
    f_at_bias, lo_hi = [], []
    for _ in range(300):
        f = m.drive(s, xs, vs, 1e-3)
        f_at_bias.append(s[1])
        lo_hi.append((f.min(), f.max()))
    f_at_bias = np.array(f_at_bias)
    assert np.ptp(f_at_bias[1:]) <= 1e-12
    lo_hi = np.array(lo_hi)
    assert np.ptp(lo_hi[1:, 0]) <= 1e-12 and np.ptp(lo_hi[1:, 1]) <= 1e-12
    assert len(m.describe_state(s)["stack"]) <= 4  # memory stays bounded


def test_paper_stack_overflow_forgets_innermost_points_and_stays_continuous():
    m = make_model("paper", max_depth=4)
    s = m.initial_state(batch=1)
    path = [0.0]
    for k in range(10):
        path.append(0.6e-3 - 0.05e-3 * k if k % 2 == 0 else -0.6e-3 + 0.05e-3 * k)
    f, s = _path_forces(m, path, s)
    assert int(s[0, 4]) <= 4
    assert np.max(np.abs(np.diff(f))) < 0.05  # no jumps in force


# ------------------------------------------------------------------------------- bad parameters
_BAD = {
    "coulomb": [("F_c", -1.0), ("sigma", -0.1)],
    "stribeck": [("F_c", -1.0), ("v_s", 0.0), ("delta", -2.0), ("sigma", -1.0)],
    "karnopp": [("Dv", 0.0), ("v_s", -1e-3)],
    "dahl": [("sigma0", 0.0), ("F_c", -1.0), ("exponent", 0.0)],
    "lugre": [("sigma0", -1.0), ("sigma1", -1.0), ("sigma2", -0.4), ("v_s", 0.0)],
    "gms": [("N", 0), ("N", 2.5), ("C", 0.0), ("sigma0", -5.0), ("k_0", -1.0)],
    "paper": [("Z_b", 0.0), ("Z_b", -1e-3), ("tau", -1.0), ("sigma", -1.0), ("max_depth", 2.5)],
}


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_bad_parameters_are_rejected_with_the_parameter_named(name):
    m = make_model(name)
    for key in m.params:
        for bad in (float("nan"), float("inf"), -float("inf")):
            with pytest.raises(ValueError, match=key):
                make_model(name, **{key: bad})
    for key, bad in _BAD[name]:
        with pytest.raises(ValueError, match=rf"{key}.*{bad!r}"):
            make_model(name, **{key: bad})
    if "F_c" in m.params and "F_s" in m.params:
        with pytest.raises(ValueError, match=r"F_c must be <= F_s, got F_c=2.0, F_s=1.0"):
            make_model(name, F_c=2.0, F_s=1.0)
    with pytest.raises(ValueError, match="bogus"):
        make_model(name, bogus=1.0)


def test_unknown_model_and_immutability():
    with pytest.raises(ValueError, match="'nope'"):
        make_model("nope")
    m = make_model("lugre")
    with pytest.raises(AttributeError):
        m.name = "x"  # type: ignore[misc]
    with pytest.raises(TypeError):
        m.params["F_c"] = 2.0  # type: ignore[index]
    assert make_model("lugre") == m and hash(make_model("lugre")) == hash(m)


def test_model_attributes():
    assert MODEL_NAMES == ("coulomb", "stribeck", "karnopp", "dahl", "lugre", "gms", "paper")
    assert make_model("coulomb", F_c=0.7).breakaway_force == 0.7
    assert make_model("dahl", F_c=0.7).breakaway_force == 0.7
    for name in ("stribeck", "karnopp", "lugre", "gms", "paper"):
        assert make_model(name, F_s=1.7, F_c=0.5).breakaway_force == 1.7
    assert make_model("dahl").rate_independent and make_model("coulomb").rate_independent
    assert not make_model("lugre").rate_independent
    g = make_model("gms", N=3, k_0=1.0, k_1=2.0, k_2=3.0, alpha_0=0.2, alpha_1=0.3, alpha_2=0.5)
    assert g.params["sigma0"] == 6.0 and g.n_state == 3
    with pytest.raises(ValueError, match="alpha"):
        make_model("gms", N=2, alpha_0=0.2, alpha_1=0.3)
